"""Sensitivity study: closed-loop trials over a grid of configuration values (``pivot study``).

Each ``--vary key=v1,v2,...`` is one axis of the grid; every grid point runs every method on every
world seed (``trials`` times), all as plain-dict jobs of :func:`~pivot_nav.sim.experiment.run_job`
on one pool of worker processes. A geometry-only run does not depend on settings of the simulated
VLM (``sim.vlm.*``), so when every varied key is one of those, geometry runs once per seed and
trial and stands for every grid point. The simulated VLM's rates (stopper misses, false stops,
confusions) decide answers only through ``u < rate`` with ``u`` drawn whatever the rate, so a
PIVOT run whose every such decision comes out the same under another grid point's rates is that
point's run too: it is reused, not run again (``runs.csv`` says from where; ``--no-reuse`` runs
every point). ``study.csv`` has one row per grid point, method and
segment (mean and std over the runs), ``runs.csv`` one per run and segment (with the run's
stopper draws: at miss rate r each draw below r is a stopper overlooked), and ``study.png``
plots autonomy, interventions (TP and FP), collisions and time against each varied parameter
(averaged over the other axes), one line per method, with a band of ± 1 std over the runs
(the other axes pooled) for autonomy and time. ``tradeoff.png`` plots false stops per run against
missed stoppers (queries about a stopper answered clear or caution, :func:`stopper_answers`) and
collisions per run, one point per value of each varied key: for ``semantic.caution_max_tau`` the
trade-off a no-go threshold chooses.
"""

from __future__ import annotations

import csv
import itertools
import json
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.sim.evaluation import TrialMetrics, summarize
from pivot_nav.sim.experiment import (
    ExperimentError,
    _validate,
    build_scenario,
    run_job,
    trial_pool,
    vlm_label,
)
from pivot_nav.sim.trial import METHODS, TrialResult
from pivot_nav.sim.vlm import RATE_FIELDS, draws_agree

__all__ = [
    "STUDY_CSV_COLUMNS",
    "GridPoint",
    "StudyResult",
    "parse_vary",
    "plot_study",
    "plot_tradeoff",
    "pooled_spread",
    "run_study",
    "stopper_answers",
    "write_study",
]

STUDY_CSV_COLUMNS = (
    "method",
    "segment",
    "runs",
    "autonomy_mean",
    "autonomy_std",
    "interventions",
    "tp",
    "fp",
    "collisions",
    "time_min_mean",
    "time_min_std",
    "vlm_queries",
    "vlm",
    "stopper_queries",
    "missed_stoppers",
)
"""Columns of ``study.csv`` after one column per varied key."""

_VLM_PREFIX = "sim.vlm."
_RUN_COLUMNS = (
    "seed",
    "trial",
    "env_seed",
    "method",
    "vlm",
    "segment",
    "autonomy",
    "interventions",
    "tp",
    "fp",
    "collisions",
    "time_min",
    "vlm_queries",
    "hidden_stopper_queries",
    "completed",
    "same_as",
    "stopper_draws",
    "stopper_queries",
    "missed_stoppers",
)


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


@dataclass
class StudyResult:
    """What a study ran and found."""

    keys: list[str]
    points: list[GridPoint]
    methods: list[str]
    seeds: list[int]
    trials: int
    runs: dict[tuple[int, str], list[tuple[dict[str, Any], TrialResult]]] = field(default_factory=dict)
    wall_s: float = 0.0
    vlm: str = "simulated"
    segment_names: list[str] = field(default_factory=list)
    computed: int = 0
    reused: int = 0
    stoppers: dict[int, dict[str, tuple[int, int]]] = field(default_factory=dict)
    """Per job id: segment (and ``"complete"``) -> (queries about a stopper, those answered clear
    or caution), from :func:`stopper_answers`; absent for a study rebuilt without its worlds."""

    def stopper_counts(self, job: dict[str, Any], segment: str) -> tuple[int, int]:
        """(queries about a stopper, missed: answered clear or caution) of one run on ``segment``."""
        return self.stoppers.get(int(job["id"]), {}).get(segment, (0, 0))

    def rows(self) -> list[dict[str, Any]]:
        """The ``study.csv`` rows: one per grid point, method and segment."""
        out: list[dict[str, Any]] = []
        for pi, point in enumerate(self.points):
            for method in self.methods:
                runs = self.runs.get((pi, method), [])
                if not runs:
                    continue
                metrics: list[TrialMetrics] = [t.metrics for _, t in runs]
                for name in [*self.segment_names, "complete"]:
                    counts = np.asarray([self.stopper_counts(job, name) for job, _ in runs], dtype=np.float64)
                    s = summarize([m.segments[name] for m in metrics])
                    row: dict[str, Any] = point.as_dict()
                    row.update(
                        method=method,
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
                        vlm=self.vlm if method == "pivot" else "none",
                        stopper_queries=float(counts[:, 0].mean()),
                        missed_stoppers=float(counts[:, 1].mean()),
                    )
                    out.append(row)
        return out


def parse_vary(items: Sequence[str]) -> list[tuple[str, list[Any]]]:
    """``["sim.vlm.latency_s=2,4,8", ...]`` -> ``[("sim.vlm.latency_s", [2, 4, 8]), ...]``.

    Values are parsed as YAML scalars (numbers, booleans, strings); each key may appear once.

    Raises:
        ExperimentError: an item without ``=`` or values, a key that is not section.field, or a
            key given twice.
    """
    import yaml

    out: list[tuple[str, list[Any]]] = []
    for item in items:
        key, sep, raw = str(item).partition("=")
        key = key.strip()
        values = [v.strip() for v in raw.split(",")] if sep else []
        if not sep or len(key.split(".")) < 2 or not values or not all(values):
            raise ExperimentError(
                f"--vary {item!r} must look like section.field=v1,v2,... "
                "(e.g. sim.vlm.stopper_miss_rate=0,0.05,0.1,0.2)"
            )
        if any(k == key for k, _ in out):
            raise ExperimentError(f"--vary names {key!r} twice; give each key once with all its values")
        out.append((key, [yaml.safe_load(v) for v in values]))
    if not out:
        raise ExperimentError("a study needs at least one --vary section.field=v1,v2,...")
    return out


def run_study(
    cfg: Any,
    vary: Sequence[tuple[str, Sequence[Any]]],
    *,
    seeds: Sequence[int],
    methods: Sequence[str] = METHODS,
    trials: int = 1,
    segment: str = "all",
    workers: int = 1,
    assessor: str = "sim",
    options: dict[str, Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
    test_kind: str | None = None,
    reuse: bool = True,
) -> StudyResult:
    """Run every method on every seed at every grid point of ``vary``.

    Args:
        cfg: ``PivotConfig`` every grid point starts from.
        vary: (key, values) axes of the grid.
        seeds: world seeds (one world each).
        methods: "geometry" and/or "pivot".
        trials: trials per method, world and grid point (trial k: environment seed s + 1000 k).
        segment: "all" or one route segment.
        workers: worker processes (1: in this process).
        assessor: PIVOT's assessor backend.
        options: :class:`~pivot_nav.sim.trial.TrialOptions` fields for every trial.
        progress: called with (jobs done, jobs total).
        test_kind: run on ``make_test_scenario(test_kind, seed)`` instead of the route.
        reuse: let a finished run stand in for a job that differs from it only in the simulated
            VLM's rates (``sim.vlm.stopper_miss_rate``, ``false_stop_rate``, ``confusion_rate``)
            when every rate decision of that run comes out the same under the job's rates (common
            random numbers: it is the same run). ``runs.csv`` names the grid point it came from.
            Off whenever the planner's budget is on the wall clock (``planner.budget_edges_per_ms``
            unset): such runs are not deterministic.

    Raises:
        ExperimentError: invalid arguments, or a varied value the config rejects.
        ConfigError: a varied key that is not in the config.
    """
    from pivot_nav.config import apply_overrides

    _validate(list(methods), trials, segment, workers, None)
    if not seeds:
        raise ExperimentError("a study needs at least one world seed")
    keys = [k for k, _ in vary]
    points = [
        GridPoint(tuple(zip(keys, combo, strict=True))) for combo in itertools.product(*(v for _, v in vary))
    ]
    cfgs = [apply_overrides(cfg, p.overrides()) for p in points]
    shared_geometry = all(k.startswith(_VLM_PREFIX) for k in keys)
    jobs: list[dict[str, Any]] = []
    owners: list[list[int]] = []  # grid points each job stands for
    groups: list[tuple[Any, ...]] = []  # jobs of one group differ in the VLM's rates at most
    rates: list[dict[str, float]] = []
    cfg_jsons = [pcfg.model_dump_json() for pcfg in cfgs]
    rate_keys = {_VLM_PREFIX + f for f in RATE_FIELDS}
    # World by world: consecutive jobs share the cached world (it depends on the seed only).
    for s in seeds:
        for pi, cfg_json in enumerate(cfg_jsons):
            for k in range(trials):
                for method in methods:
                    if method == "geometry" and shared_geometry and pi > 0:
                        continue
                    jobs.append(
                        {
                            "id": len(jobs),
                            "method": method,
                            "seed": int(s) + 1000 * k,
                            "trial": k,
                            "scenario_seed": int(s),
                            "segment": segment,
                            "cfg": cfg_json,
                            "assessor": assessor,
                            "fault": None,
                            "options": dict(options or {}),
                            "test_kind": test_kind,
                        }
                    )
                    shared = method == "geometry" and shared_geometry
                    owners.append(list(range(len(points))) if shared else [pi])
                    others = tuple((key, v) for key, v in points[pi].values if key not in rate_keys)
                    groups.append((int(s), k, method, others))
                    rates.append({f: float(getattr(cfgs[pi].sim.vlm, f)) for f in RATE_FIELDS})
    # Only a deterministic run is the same run again: with the planner's budget on the wall clock
    # (budget_edges_per_ms unset) a rerun can differ, so every point runs.
    reuse = reuse and all(pcfg.planner.budget_edges_per_ms is not None for pcfg in cfgs)
    t0 = time.perf_counter()
    results, same_as = _run_all(jobs, groups, rates, workers, progress, reuse=reuse)
    out = StudyResult(
        keys=keys,
        points=points,
        methods=list(methods),
        seeds=[int(s) for s in seeds],
        trials=int(trials),
        wall_s=time.perf_counter() - t0,
        vlm=vlm_label(cfg, assessor, methods),
        computed=sum(src is None for src in same_as),
        reused=sum(src is not None for src in same_as),
    )
    for job, res, own, src in zip(jobs, results, owners, same_as, strict=True):
        job["same_as"] = None if src is None else points[owners[src][0]].overrides()
        for pi in own:
            out.runs.setdefault((pi, job["method"]), []).append((job, res))
    sc = build_scenario(
        seed=int(seeds[0]), segment=segment, cfg_json=cfgs[0].model_dump_json(), test_kind=test_kind
    )
    out.segment_names = [sg.name for sg in sc.segments]
    # The scenario shapes its world from cfg.sim only: grid points that vary other sections share one.
    from pivot_nav.config import PivotConfig

    sim_only = {
        c: PivotConfig(sim=PivotConfig.model_validate_json(c).sim).model_dump_json() for c in cfg_jsons
    }
    for job, res in zip(jobs, results, strict=True):
        scenario = build_scenario(
            seed=int(job["scenario_seed"]),
            segment=segment,
            cfg_json=sim_only[job["cfg"]],
            test_kind=test_kind,
        )
        out.stoppers[int(job["id"])] = stopper_answers(scenario, res.queries)
    return out


def stopper_answers(scenario: Any, queries: Sequence[dict[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per segment (and ``"complete"``): (queries about a stopper, those answered clear or caution).

    A query is about a stopper when a cell of one of the scenario's stoppers (its ground truth:
    door, branch, manikin, ...) lies inside the query's region; it is missed when its answer let
    the planner through (clear or caution). The simulator knows the world; nothing the robot runs
    sees this count. A stopper's segment is the one its obstacle record names.
    """
    from pivot_nav.costmap.polygon import points_in_polygon

    stoppers = [o for o in scenario.obstacles if o.kind == "stopper" and not o.traversable]
    cells = [scenario.world.cell_centers_in(o.polygon) for o in stoppers]
    out: dict[str, list[int]] = {"complete": [0, 0]}
    for q in queries:
        poly = np.asarray(q.get("polygon") or [], dtype=np.float64).reshape(-1, 2)
        if poly.shape[0] < 3:
            continue
        inside = [o for o, c in zip(stoppers, cells, strict=True) if points_in_polygon(c, poly).any()]
        hit = inside[0] if inside else None
        if hit is None:
            continue
        missed = int(q.get("class") in ("clear", "caution"))
        for name in ("complete", hit.segment) if hit.segment else ("complete",):
            counts = out.setdefault(name, [0, 0])
            counts[0] += 1
            counts[1] += missed
    return {k: (v[0], v[1]) for k, v in out.items()}


class _Scheduler:
    """Hands out a study's jobs and stands a finished run in for the jobs it provably equals.

    Jobs of one group differ at most in the simulated VLM's rates. When a group's next job comes
    up and a finished run of the group took every rate decision the same way under the job's
    rates (:func:`~pivot_nav.sim.vlm.draws_agree`), that run is the job's result: the trial is
    deterministic, so running it would give the same run. Otherwise the job runs. Groups run in
    job order, one job in flight per group while other groups have work; an idle worker takes a
    busy group's next job rather than wait.
    """

    def __init__(
        self,
        groups: list[tuple[Any, ...]],
        rates: list[dict[str, float]],
        progress: Callable[[int, int], None] | None,
        reuse: bool,
        order: Sequence[int],
    ) -> None:
        self.rates = rates
        self.group = groups
        self.queue: dict[tuple[Any, ...], deque[int]] = {}
        for i in order:
            self.queue.setdefault(groups[i], deque()).append(i)
        self.busy: dict[tuple[Any, ...], int] = dict.fromkeys(self.queue, 0)
        self.ran: dict[tuple[Any, ...], list[int]] = {g: [] for g in self.queue}
        self.results: dict[int, TrialResult] = {}
        self.same_as: dict[int, int | None] = {}
        self.progress = progress
        self.reuse = reuse
        self.total = len(groups)

    def _report(self) -> None:
        if self.progress is not None:
            self.progress(len(self.results), self.total)

    def _stand_in(self, i: int) -> bool:
        if not self.reuse:
            return False
        for j in self.ran[self.group[i]]:
            draws = self.results[j].vlm_draws
            if draws is not None and draws_agree(draws, self.rates[j], self.rates[i]):
                self.results[i], self.same_as[i] = self.results[j], j
                self._report()
                return True
        return False

    def next(self) -> int | None:
        """The next job to run (None: nothing left to hand out now), standing in runs on the way."""
        for g, q in self.queue.items():
            while q and self.busy[g] == 0 and self._stand_in(q[0]):
                q.popleft()
        for idle_only in (True, False):
            for g, q in self.queue.items():
                if q and (self.busy[g] == 0 or not idle_only):
                    self.busy[g] += 1
                    return q.popleft()
        return None

    def done(self, i: int, result: TrialResult) -> None:
        """Record job ``i``'s run."""
        g = self.group[i]
        self.busy[g] -= 1
        self.ran[g].append(i)
        self.results[i], self.same_as[i] = result, None
        self._report()


def _run_all(
    jobs: list[dict[str, Any]],
    groups: list[tuple[Any, ...]],
    rates: list[dict[str, float]],
    workers: int,
    progress: Callable[[int, int], None] | None,
    *,
    reuse: bool = True,
) -> tuple[list[TrialResult], list[int | None]]:
    """Every job's run, and for each the job whose run stands in for it (None: it ran)."""
    # PIVOT groups first (their trials are the longest): the last worker finishes sooner.
    order = sorted(range(len(jobs)), key=lambda i: jobs[i]["method"] != "pivot")
    sched = _Scheduler(groups, rates, progress, reuse, order)
    if workers == 1 or len(jobs) == 1:
        while (i := sched.next()) is not None:
            sched.done(i, run_job(jobs[i]))
    else:
        from concurrent.futures import FIRST_COMPLETED, Future, wait

        with trial_pool(jobs, workers) as (pool, shared, n_workers):
            running: dict[Future[TrialResult], int] = {}
            while True:
                while len(running) < n_workers and (i := sched.next()) is not None:
                    running[pool.submit(run_job, shared[i])] = i
                if not running:
                    break
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    sched.done(running.pop(fut), fut.result())
    return [sched.results[i] for i in range(len(jobs))], [sched.same_as[i] for i in range(len(jobs))]


def write_study(run_dir: Path, study: StudyResult) -> dict[str, Path]:
    """Write ``study.csv``, ``runs.csv``, ``study.json`` and ``study.png`` into ``run_dir``."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "csv": run_dir / "study.csv",
        "runs": run_dir / "runs.csv",
        "json": run_dir / "study.json",
        "figure": run_dir / "study.png",
        "tradeoff": run_dir / "tradeoff.png",
    }
    rows = study.rows()
    with paths["csv"].open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=[*study.keys, *STUDY_CSV_COLUMNS])
        w.writeheader()
        w.writerows(rows)
    with paths["runs"].open("w", newline="", encoding="utf-8") as fh:
        w2 = csv.writer(fh)
        w2.writerow([*study.keys, *_RUN_COLUMNS])
        for (pi, method), runs in sorted(study.runs.items()):
            for job, res in runs:
                for name, m in res.metrics.segments.items():
                    w2.writerow(
                        [
                            *(v for _, v in study.points[pi].values),
                            job["scenario_seed"],
                            job["trial"],
                            res.seed,
                            method,
                            study.vlm if method == "pivot" else "none",
                            name,
                            f"{m.autonomy:.3f}",
                            m.interventions,
                            m.tp,
                            m.fp,
                            m.collisions,
                            f"{m.time_min:.3f}",
                            res.metrics.vlm_queries,
                            m.hidden_stopper_queries,
                            int(bool(res.completed)),
                            " ".join(job.get("same_as") or []),
                            _stopper_draws(res),
                            *study.stopper_counts(job, name),
                        ]
                    )
    doc = {
        "vlm": study.vlm,
        "vary": {k: [p.as_dict()[k] for p in study.points] for k in study.keys},
        "seeds": study.seeds,
        "trials_per_seed": study.trials,
        "methods": study.methods,
        "wall_s": study.wall_s,
        "runs_computed": study.computed,
        "runs_reused": study.reused,
        "rows": rows,
    }
    paths["json"].write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    plot_study(study, paths["figure"], rows=rows)
    plot_tradeoff(study, paths["tradeoff"], rows=rows)
    return paths


def _stopper_draws(res: TrialResult) -> str:
    """The run's stopper draws, sorted (``;``-separated): at miss rate r each one below r is overlooked."""
    if not res.vlm_draws:
        return ""
    return ";".join(f"{u:.3f}" for u in sorted(u for name, u in res.vlm_draws if name == "stopper_miss_rate"))


_PANELS = (
    ("autonomy_mean", "autonomy (%), band: ± 1 std"),
    ("interventions", "interventions / run (TP solid, FP dashed)"),
    ("collisions", "collisions / run"),
    ("time_min_mean", "time (min), band: ± 1 std"),
)
_BANDS = {"autonomy_mean": ("autonomy", 100.0), "time_min_mean": ("time_min", np.inf)}
"""Panels drawn with the spread of the runs: panel metric -> (``SegmentMetrics`` attribute, the
highest value it can take; a band is clipped to [0, that])."""


def plot_study(study: StudyResult, png: Path, *, rows: list[dict[str, Any]] | None = None) -> Path:
    """The study figure: one column per varied key, rows autonomy, interventions, collisions, time.

    Values are for the complete route (or the one segment run), averaged over the other axes.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pivot_nav.sim.routemap import METHOD_COLOURS

    rows = [r for r in (rows if rows is not None else study.rows()) if r["segment"] == "complete"]
    n = len(study.keys)
    fig, axes = plt.subplots(len(_PANELS), n, figsize=(max(7.0, 4.2 * n), 10.5), squeeze=False)
    for col, key in enumerate(study.keys):
        values = sorted({r[key] for r in rows}, key=_sort_key)
        for method in study.methods:
            colour = METHOD_COLOURS.get(method, "#9467bd")
            label = {"geometry": "Geometry", "pivot": "PIVOT"}.get(method, method)
            mine = [r for r in rows if r["method"] == method]

            xs = np.arange(len(values)) if not all(isinstance(v, (int, float)) for v in values) else values
            for row_i, (metric, _) in enumerate(_PANELS):
                ax = axes[row_i][col]
                if metric == "interventions":
                    ax.plot(xs, _means(mine, key, values, "tp"), "-o", color=colour, label=f"{label} TP")
                    ax.plot(xs, _means(mine, key, values, "fp"), "--s", color=colour, label=f"{label} FP")
                else:
                    ax.plot(xs, _means(mine, key, values, metric), "-o", color=colour, label=label)
                    attr, top = _BANDS.get(metric, ("", 0.0))
                    band = pooled_spread(study, method, key, values, attr) if attr else None
                    if band is not None:
                        mean, std = band
                        low, high = np.clip(mean - std, 0.0, top), np.clip(mean + std, 0.0, top)
                        ax.fill_between(xs, low, high, color=colour, alpha=0.15, linewidth=0)
        for row_i, (_, title) in enumerate(_PANELS):
            ax = axes[row_i][col]
            ax.set_ylabel(title, fontsize=8)
            ax.grid(alpha=0.3)
            if not all(isinstance(v, (int, float)) for v in values):
                ax.set_xticks(np.arange(len(values)), [str(v) for v in values])
            if row_i == len(_PANELS) - 1:
                ax.set_xlabel(key)
            if col == 0:
                ax.legend(fontsize=7)
    seeds = ",".join(str(s) for s in study.seeds)
    fig.suptitle(f"Sensitivity study — VLM: {study.vlm}; world seeds {seeds}; {study.trials} trial(s) each")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    out = Path(png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def pooled_spread(
    study: StudyResult, method: str, key: str, values: Sequence[Any], attr: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Mean and sample std, per value of ``key``, of the complete route's ``attr`` over every run
    of ``method`` at that value (the other varied keys pooled), as the figure's bands show them.

    ``attr`` names a :class:`~pivot_nav.sim.evaluation.SegmentMetrics` field (``autonomy``,
    ``time_min``). ``None`` when a value has no runs (a study rebuilt from its CSV rows).
    """
    means, stds = [], []
    for v in values:
        samples = [
            float(getattr(res.metrics.segments["complete"], attr))
            for pi, point in enumerate(study.points)
            if point.as_dict().get(key) == v
            for _, res in study.runs.get((pi, method), [])
        ]
        if not samples:
            return None
        means.append(float(np.mean(samples)))
        stds.append(float(np.std(samples, ddof=1)) if len(samples) > 1 else 0.0)
    return np.asarray(means), np.asarray(stds)


def _means(rows: list[dict[str, Any]], key: str, values: list[Any], metric: str) -> list[float]:
    return [float(np.mean([r[metric] for r in rows if r[key] == v])) for v in values]


def _sort_key(v: Any) -> tuple[int, Any]:
    return (0, float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, str(v))


def plot_tradeoff(study: StudyResult, png: Path, *, rows: list[dict[str, Any]] | None = None) -> Path:
    """False stops against missed stoppers and collisions, one point per value of each varied key.

    One panel per varied key (the other axes averaged), complete route (or the one segment run):
    x is false stops per run (FP interventions), y missed stoppers per run (queries about a
    stopper answered clear or caution, solid) and collisions per run (dashed), each point
    labelled with its value, one colour per method. For ``--vary semantic.caution_max_tau=...``
    this is the trade-off a no-go threshold chooses.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pivot_nav.sim.routemap import METHOD_COLOURS

    rows = [r for r in (rows if rows is not None else study.rows()) if r["segment"] == "complete"]
    n = len(study.keys)
    fig, axes = plt.subplots(1, n, figsize=(max(6.5, 5.5 * n), 4.8), squeeze=False)
    for col, key in enumerate(study.keys):
        ax = axes[0][col]
        values = sorted({r[key] for r in rows}, key=_sort_key)
        top, right = 1.0, 1.0
        for method in study.methods:
            mine = [r for r in rows if r["method"] == method]
            if not mine:
                continue
            colour = METHOD_COLOURS.get(method, "#9467bd")
            label = {"geometry": "Geometry", "pivot": "PIVOT"}.get(method, method)
            fp = _means(mine, key, values, "fp")
            missed = _means(mine, key, values, "missed_stoppers")
            hits = _means(mine, key, values, "collisions")
            ax.plot(fp, missed, "-o", color=colour, label=f"{label}: missed stoppers")
            ax.plot(fp, hits, "--x", color=colour, label=f"{label}: collisions")
            if method == "pivot" or len(study.methods) == 1:
                labels: dict[tuple[float, float], list[str]] = {}
                for x, y, v in zip(fp, missed, values, strict=True):
                    labels.setdefault((x, y), []).append(f"{v:g}" if isinstance(v, float) else str(v))
                for (x, y), names in labels.items():  # values that land on one point share a label
                    ax.annotate(", ".join(names), (x, y), fontsize=7, textcoords="offset points",
                                xytext=(4, 4))  # fmt: skip
            top, right = max([top, *missed, *hits]), max([right, *fp])
        ax.set_ylim(-0.05 * top, 1.15 * top)  # counts: from zero, whatever the values
        ax.set_xlim(-0.05 * right, 1.15 * right)
        ax.set_xlabel("false stops / run (FP interventions)")
        ax.set_ylabel("missed stoppers / run (solid), collisions / run (dashed)", fontsize=8)
        ax.set_title(f"points: {key}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    seeds = ",".join(str(s) for s in study.seeds)
    title = f"Trade-off — VLM: {study.vlm}; world seeds {seeds}; {study.trials} trial(s) each"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    out = Path(png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
