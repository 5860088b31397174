"""Studies of the closed loop: every method on every world at every point of a grid of settings.

``pivot sim`` and ``pivot study`` are one thing: a :class:`StudySpec` (the grid's axes, world
seeds, methods, trials, the scene, the assessor) becomes :class:`~pivot_nav.sim.runs.TrialJob` s,
:func:`~pivot_nav.sim.runs.run_jobs` runs them (here, on a local Dask cluster or on an existing
one) and :mod:`~pivot_nav.sim.report` writes what they found; ``pivot sim`` is the study with no
axes (one grid point).

Each ``--vary key=v1,v2,...`` is one axis of the grid; every grid point runs every method on
every world seed (``trials`` times; trial k on world s uses environment seed ``s + 1000 k``). A
geometry-only run does not depend on settings of the simulated VLM (``sim.vlm.*``), so when
every varied key is one of those, geometry runs once per seed and trial and stands for every
grid point. The simulated VLM's rates (stopper misses, false stops, confusions) decide answers
only through ``u < rate`` with ``u`` drawn whatever the rate, so a PIVOT run whose every such
decision comes out the same under another grid point's rates is that point's run too: it is
reused, not run again (``runs.csv`` says from where; ``reuse=False`` runs every point).
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from pivot_nav.sim.evaluation import TrialMetrics, results_document, summarize
from pivot_nav.sim.kinds import Fault, Method
from pivot_nav.sim.runs import RunRecord, RunStore, StudyError, TrialJob, check_workers, run_jobs

__all__ = [
    "GridPoint",
    "StudyResult",
    "StudySpec",
    "parse_seeds",
    "parse_vary",
    "plan_jobs",
    "run_study",
    "vlm_label",
]

_VLM_PREFIX = "sim.vlm."


@dataclass(frozen=True)
class GridPoint:
    """One point of the grid: the value of each varied key (in ``--vary`` order)."""

    values: tuple[tuple[str, Any], ...]

    def overrides(self) -> list[str]:
        """The ``section.field=value`` overrides of this point."""
        return [f"{k}={json.dumps(v)}" for k, v in self.values]

    def as_dict(self) -> dict[str, Any]:
        """``{key: value}``."""
        return dict(self.values)


@dataclass(frozen=True)
class StudySpec:
    """What a study runs (``plan.json`` of its run directory holds it, for ``--resume``).

    Attributes:
        vary: the grid's axes, ``(key, values)``; none: one grid point (``pivot sim``).
        seeds: world seeds, one world each.
        methods: geometry and/or pivot.
        trials: trials per method, world and grid point.
        segment: the scene (a route segment, ``all``, or another name of
            :func:`~pivot_nav.sim.scenario.make_scene`).
        assessor: PIVOT's assessor backend (sim, openai, replay).
        fault: a fault injected into PIVOT's assessor.
        options: :class:`~pivot_nav.sim.trial.TrialOptions` fields for every trial.
        reuse: let a finished run stand in for a grid point it provably equals.
        bags: write one bag per run under the run directory's ``bags/``.
    """

    vary: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    seeds: tuple[int, ...] = (0,)
    methods: tuple[Method, ...] = (Method.GEOMETRY, Method.PIVOT)
    trials: int = 1
    segment: str = "all"
    assessor: str = "sim"
    fault: Fault | None = None
    options: tuple[tuple[str, Any], ...] = ()
    reuse: bool = True
    bags: bool = False

    def __post_init__(self) -> None:
        from pivot_nav.sim.scenario import SCENES

        try:
            methods = tuple(Method(m) for m in self.methods)
            fault = None if self.fault is None else Fault(self.fault)
        except ValueError as exc:
            raise StudyError(f"{exc}; methods: {', '.join(Method)}; faults: {', '.join(Fault)}") from None
        object.__setattr__(self, "methods", methods)
        object.__setattr__(self, "fault", fault)
        object.__setattr__(self, "vary", tuple((str(k), tuple(v)) for k, v in self.vary))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        object.__setattr__(self, "options", tuple((str(k), v) for k, v in self.options))
        if not methods:
            raise StudyError(f"a study needs at least one method; accepted: {', '.join(Method)}")
        if self.trials < 1:
            raise StudyError(f"trials must be >= 1, got {self.trials}")
        if not self.seeds:
            raise StudyError("a study needs at least one world seed")
        if self.segment not in SCENES:
            raise StudyError(f"unknown segment {self.segment!r}; accepted: {', '.join(SCENES)}")

    @property
    def keys(self) -> list[str]:
        """The varied keys, in ``--vary`` order."""
        return [k for k, _ in self.vary]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (the inverse of :meth:`from_dict`)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StudySpec:
        """The spec of :meth:`to_dict` (read back from JSON).

        Raises:
            StudyError: a field that is not a spec's, or an invalid value.
        """
        unknown = set(data) - {f.name for f in fields(cls)}
        if unknown:
            raise StudyError(f"not a study plan: unknown field(s) {sorted(unknown)}")
        return cls(**data)

    def check(self, cfg: Any) -> None:
        """Check that every grid point is a valid setting of ``cfg``.

        Raises:
            ConfigError: a varied key that is not in the config, or a value it rejects.
        """
        from pivot_nav.config import apply_overrides

        for p in self.points():
            apply_overrides(cfg, p.overrides())

    def points(self) -> list[GridPoint]:
        """The grid's points, the last axis varying fastest (one empty point without axes)."""
        keys = self.keys
        return [
            GridPoint(tuple(zip(keys, combo, strict=True)))
            for combo in itertools.product(*(v for _, v in self.vary))
        ]


def plan_jobs(
    spec: StudySpec, *, bag_dir: Path | None = None
) -> tuple[list[GridPoint], list[TrialJob], list[list[int]]]:
    """The grid points, the jobs, and for each job the grid points it stands for.

    World by world (consecutive jobs share a worker's cached world), then grid point, trial and
    method. With ``bag_dir`` each job writes its bag there (``s<seed>-<method>-<trial>``,
    prefixed ``p<point>-`` on a grid of several points).
    """
    points = spec.points()
    shared_geometry = bool(spec.keys) and all(k.startswith(_VLM_PREFIX) for k in spec.keys)
    jobs: list[TrialJob] = []
    owners: list[list[int]] = []
    for s in spec.seeds:
        for pi, point in enumerate(points):
            for k in range(spec.trials):
                for method in spec.methods:
                    shared = method == Method.GEOMETRY and shared_geometry
                    if shared and pi > 0:
                        continue
                    job = TrialJob(
                        world_seed=s, segment=spec.segment, method=method, trial=k,
                        overrides=tuple(point.overrides()), assessor=spec.assessor,
                        fault=spec.fault if method == Method.PIVOT else None, options=spec.options,
                    )  # fmt: skip
                    if bag_dir is not None:
                        prefix = f"p{pi}-" if len(points) > 1 and not shared else ""
                        job = replace(job, bag=str(Path(bag_dir) / f"{prefix}{job.label()}"))
                    jobs.append(job)
                    owners.append(list(range(len(points))) if shared else [pi])
    return points, jobs, owners


@dataclass
class StudyResult:
    """What a study ran and found: one record per job, in job order.

    ``owners[i]`` are the grid points job ``i`` stands for (every point for a geometry run
    shared across a grid of simulated-VLM settings).
    """

    spec: StudySpec
    points: list[GridPoint]
    records: list[RunRecord] = field(default_factory=list)
    owners: list[list[int]] = field(default_factory=list)
    wall_s: float = 0.0
    vlm: str = "simulated"
    cfg: Any = None

    @property
    def keys(self) -> list[str]:
        """The varied keys."""
        return self.spec.keys

    @property
    def methods(self) -> list[Method]:
        """The methods run."""
        return list(self.spec.methods)

    @property
    def seeds(self) -> list[int]:
        """The world seeds."""
        return list(self.spec.seeds)

    @property
    def trials(self) -> int:
        """Trials per method, world and grid point."""
        return self.spec.trials

    @property
    def runs(self) -> dict[tuple[int, str], list[RunRecord]]:
        """Per (grid point, method): the records of its runs (finished or not), in job order."""
        out: dict[tuple[int, str], list[RunRecord]] = {}
        for rec, own in zip(self.records, self.owners, strict=True):
            for pi in own:
                out.setdefault((pi, str(rec.job.method)), []).append(rec)
        return out

    def count(self, source: str) -> int:
        """Finished runs by where they came from: ``ran``, ``file`` (resumed) or ``same`` (reused)."""
        return sum(1 for r in self.records if r.ok and r.source == source)

    @property
    def failed(self) -> list[RunRecord]:
        """The runs that raised."""
        return [r for r in self.records if not r.ok]

    @property
    def segment_names(self) -> list[str]:
        """The scene's segments (without ``complete``), from the first finished run."""
        for r in self.records:
            if r.ok:
                return [n for n in r.result.metrics.segments if n != "complete"]
        return []

    def finished(self, point: int = 0) -> list[RunRecord]:
        """The finished runs at grid point ``point``, in job order."""
        return [r for r, own in zip(self.records, self.owners, strict=True) if point in own and r.ok]

    def results(self, point: int = 0) -> dict[str, Any]:
        """The ``results.json`` object of grid point ``point`` (mean and std over its runs).

        Raises:
            StudyError: no run of that point finished.
        """
        from pivot_nav.sim.report import compute_summary

        runs = self.finished(point)
        if not runs:
            raise StudyError(f"no run finished ({len(self.failed)} failed, see runs.csv)")
        doc = results_document(
            [r.result.metrics for r in runs], wall_s=self.wall_s, segment_names=self.segment_names,
            vlm=self.vlm, seeds=self.seeds,
        )  # fmt: skip
        doc["trials_per_seed"] = self.trials
        doc["compute"] = compute_summary([r.result for r in runs])
        doc["runs"] = {"ran": self.count("ran"), "resumed": self.count("file"), "reused": self.count("same")}
        doc["failed"] = [{"run": r.job.label(), "error": r.error} for r in self.failed]
        return doc

    def rows(self) -> list[dict[str, Any]]:
        """The ``study.csv`` rows: one per grid point, method and segment (finished runs)."""
        out: list[dict[str, Any]] = []
        runs_by = self.runs
        for pi, point in enumerate(self.points):
            for method in self.methods:
                runs = [r for r in runs_by.get((pi, str(method)), []) if r.ok]
                if not runs:
                    continue
                metrics: list[TrialMetrics] = [r.result.metrics for r in runs]
                for name in [*self.segment_names, "complete"]:
                    counts = np.asarray([r.stopper_counts(name) for r in runs], dtype=np.float64)
                    s = summarize([m.segments[name] for m in metrics])
                    row: dict[str, Any] = point.as_dict()
                    row.update(
                        method=str(method),
                        segment=name,
                        runs=len(runs),
                        autonomy_mean=s.autonomy_mean,
                        autonomy_std=s.autonomy_std,
                        interventions=s.interventions,
                        tp=s.tp,
                        fp=s.fp,
                        collisions=s.collisions,
                        time_min_mean=s.time_min_mean,
                        time_min_std=s.time_min_std,
                        vlm_queries=float(np.mean([m.vlm_queries for m in metrics])),
                        vlm=self.vlm if method == Method.PIVOT else "none",
                        stopper_queries=float(counts[:, 0].mean()),
                        missed_stoppers=float(counts[:, 1].mean()),
                    )
                    out.append(row)
        return out


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``["sim.vlm.latency_s=2,4,8", ...]`` -> ``[("sim.vlm.latency_s", [2, 4, 8]), ...]``.

    Values are parsed as YAML scalars (numbers, booleans, strings); each key may appear once.

    Raises:
        StudyError: an item without ``=`` or values, a key that is not section.field, a key
            given twice, or no item.
    """
    import yaml

    out: list[tuple[str, list[Any]]] = []
    for item in items:
        key, sep, raw = str(item).partition("=")
        key = key.strip()
        values = [v.strip() for v in raw.split(",")] if sep else []
        if not sep or len(key.split(".")) < 2 or not values or not all(values):
            raise StudyError(
                f"--vary {item!r} must look like section.field=v1,v2,... "
                "(e.g. sim.vlm.stopper_miss_rate=0,0.05,0.1,0.2)"
            )
        if any(k == key for k, _ in out):
            raise StudyError(f"--vary names {key!r} twice; give each key once with all its values")
        out.append((key, [yaml.safe_load(v) for v in values]))
    if not out:
        raise StudyError("a study needs at least one --vary section.field=v1,v2,...")
    return out


def parse_seeds(text: str) -> list[int]:
    """World seeds from ``"3"``, ``"0-9"`` or ``"0,2,5-7"`` (ranges inclusive, order kept, no repeats).

    Raises:
        StudyError: not a seed list.
    """
    out: list[int] = []
    try:
        for part in str(text).split(","):
            part = part.strip()
            if not part:
                raise ValueError("empty item")
            if "-" in part[1:]:
                k = part.index("-", 1)
                a, b = int(part[:k]), int(part[k + 1 :])
                if b < a:
                    raise ValueError(f"range {part} runs backwards")
                items = list(range(a, b + 1))
            else:
                items = [int(part)]
            out += [x for x in items if x not in out]
    except ValueError as exc:
        raise StudyError(
            f"invalid seeds {text!r} ({exc}); accepted: a seed, a range A-B or a comma list, "
            "e.g. 0-9 or 0,3,5-7"
        ) from None
    return out


def vlm_label(cfg: Any, assessor: str, methods: Sequence[str]) -> str:
    """Which VLM answered: ``"simulated"``, the model name (openai, replay), or none (geometry only)."""
    if Method.PIVOT not in methods:
        return "none (geometry only)"
    if assessor == "sim":
        return "simulated"
    model = str(getattr(getattr(cfg, "semantic", None), "model", "") or assessor)
    return model if assessor == "openai" else f"{model} ({assessor})"


def run_study(
    cfg: Any,
    spec: StudySpec,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[float, int], None] | None = None,
    store: RunStore | None = None,
    bag_dir: Path | None = None,
) -> StudyResult:
    """Run every method on every seed at every grid point of ``spec``.

    Args:
        cfg: ``PivotConfig`` every grid point starts from.
        spec: what to run.
        workers: 1: in this process; N > 1: a local Dask cluster of N worker processes.
        scheduler: an existing Dask cluster, ``tcp://HOST:PORT``.
        progress: called with (runs done, runs in all).
        store: where finished runs are written, and read from when the study resumes.
        bag_dir: where the bags go when ``spec.bags`` (default: none are written).

    Raises:
        StudyError: invalid workers, or several workers and a scheduler.
        ConfigError: a varied key or value the config rejects; Dask missing or unreachable.
    """
    check_workers(workers, scheduler)
    spec.check(cfg)  # every value must be a valid setting before anything runs
    points, jobs, owners = plan_jobs(spec, bag_dir=bag_dir if spec.bags else None)
    t0 = time.perf_counter()
    records = run_jobs(
        jobs, cfg, workers=workers, scheduler=scheduler, progress=progress, store=store, reuse=spec.reuse
    )
    return StudyResult(
        spec=spec,
        points=points,
        records=records,
        owners=owners,
        wall_s=time.perf_counter() - t0,
        vlm=vlm_label(cfg, spec.assessor, spec.methods),
        cfg=cfg,
    )
