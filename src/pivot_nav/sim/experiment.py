"""Repeated closed-loop trials of geometry-only vs PIVOT over many worlds, in parallel, and their outputs.

``run_experiment`` builds one world per seed (``seeds``) and runs ``trials`` trials of each method
on each (trial k on world s uses environment seed ``s + 1000 k``: sensor noise, robot response and
the simulated VLM's draws), across worker processes (spawn-safe: each job is a plain dict handled
by a top-level function). ``write_outputs`` writes ``results.json`` (the shape of
:func:`~pivot_nav.sim.evaluation.results_document`: mean and std over every run), ``table.md``,
``runs.csv`` (one row per run and segment), ``route_map.png`` and ``trials.json`` into a run
directory; each names the VLM that answered.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pivot_nav.errors import PivotError
from pivot_nav.sim.evaluation import SEGMENT_NAMES, format_table_markdown, results_document
from pivot_nav.sim.trial import FAULTS, METHODS, TrialOptions, TrialResult, run_trial

__all__ = [
    "RUNS_CSV_COLUMNS",
    "ExperimentError",
    "ExperimentResult",
    "build_scenario",
    "parse_seeds",
    "run_experiment",
    "run_job",
    "trial_pool",
    "vlm_label",
    "write_outputs",
    "write_runs_csv",
]

RUNS_CSV_COLUMNS = (
    "seed",
    "trial",
    "env_seed",
    "method",
    "vlm",
    "segment",
    "distance_m",
    "d_auto_m",
    "autonomy",
    "interventions",
    "tp",
    "fp",
    "collisions",
    "mdbi_m",
    "time_min",
    "vlm_queries",
    "hidden_stopper_queries",
    "completed",
)
"""Columns of ``runs.csv``: one row per run (world seed, trial, method) and segment."""

ProgressFn = Callable[[int, float, float], None]


class ExperimentError(PivotError, ValueError):
    """An experiment was asked for with invalid methods, segment, trial count or workers."""


@dataclass
class ExperimentResult:
    """The trials of an experiment and their ``results.json`` document."""

    trials: list[TrialResult]
    results: dict[str, Any]
    wall_s: float
    jobs: list[dict[str, Any]]
    vlm: str = "simulated"
    seeds: tuple[int, ...] = (0,)


_SCENARIOS: dict[str, Any] = {}
_SCENARIO_CACHE_SIZE = 2
"""Route worlds kept per process (tens of MB each; a study's jobs come world by world)."""


def build_scenario(
    *, seed: int, segment: str, cfg_json: str, test_kind: str | None = None, share_dir: str | None = None
) -> Any:
    """The scenario of an experiment, cached per process (the route world is costly to build).

    The simulated VLM's settings (``sim.vlm``) do not shape the world, so grid points that vary
    only them share one cached world; at most ``_SCENARIO_CACHE_SIZE`` worlds are kept. With
    ``share_dir`` (a private temporary directory of one parallel run) a world built by one
    worker process is written there and read by the others (0.2 s instead of 4 s for a route);
    a world that cannot be written or read there is simply built.
    """
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.scenario import make_route, make_test_scenario

    cfg = PivotConfig.model_validate_json(cfg_json)
    shaping = cfg.model_copy(deep=True)
    shaping.sim.vlm = type(cfg.sim.vlm)()
    key = f"{seed}|{segment}|{test_kind}|{shaping.model_dump_json()}"
    if key not in _SCENARIOS:
        while len(_SCENARIOS) >= _SCENARIO_CACHE_SIZE:
            _SCENARIOS.pop(next(iter(_SCENARIOS)))
        shared = _read_shared(share_dir, key)
        if shared is not None:
            _SCENARIOS[key] = shared
        elif test_kind is not None:
            _SCENARIOS[key] = make_test_scenario(test_kind, seed, cfg=cfg)
        else:
            _SCENARIOS[key] = make_route(seed, segment=segment, cfg=cfg)
            _write_shared(share_dir, key, _SCENARIOS[key])
    return _SCENARIOS[key]


def _shared_path(share_dir: str, key: str) -> Path:
    import hashlib

    return Path(share_dir) / f"world-{hashlib.sha256(key.encode()).hexdigest()[:24]}.pkl"


def _read_shared(share_dir: str | None, key: str) -> Any:
    """The world another worker wrote for ``key`` (None when there is none or it is unreadable)."""
    import pickle

    if share_dir is None:
        return None
    try:
        with _shared_path(share_dir, key).open("rb") as f:
            return pickle.load(f)  # written by this run's own workers into its private directory
    except (OSError, EOFError, pickle.UnpicklingError):
        return None


def _write_shared(share_dir: str | None, key: str, scenario: Any) -> None:
    """Offer a built world to the other workers (atomically; a full disk only costs a rebuild)."""
    import pickle

    if share_dir is None:
        return
    path = _shared_path(share_dir, key)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    try:
        with tmp.open("wb") as f:
            pickle.dump(scenario, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)


def run_job(job: dict[str, Any], queue: Any = None) -> TrialResult:
    """Run one trial described by a plain dict (top-level so worker processes can import it)."""
    from pivot_nav.config import PivotConfig

    cfg = PivotConfig.model_validate_json(job["cfg"])
    scenario = build_scenario(
        seed=job["scenario_seed"], segment=job["segment"], cfg_json=job["cfg"],
        test_kind=job.get("test_kind"), share_dir=job.get("share_dir"),
    )  # fmt: skip
    opts = TrialOptions.from_config(cfg.sim.trial, **job.get("options", {}))
    if job.get("bag"):
        opts.bag = Path(job["bag"])
    if job.get("views_dir"):
        opts.views_dir = Path(job["views_dir"])
    if queue is not None:
        jid = job["id"]
        last = [-1e9]

        def report(p: float, length: float) -> None:
            if p - last[0] >= 5.0 or p >= length - 1.0:
                last[0] = p
                queue.put((jid, p, length))

        opts.progress = report
    return run_trial(
        scenario,
        job["method"],
        job["seed"],
        cfg=cfg,
        options=opts,
        assessor_name=job.get("assessor", "sim"),
        fault=job.get("fault"),
    )


def parse_seeds(text: str) -> list[int]:
    """World seeds from ``"3"``, ``"0-9"`` or ``"0,2,5-7"`` (ranges inclusive, order kept, no repeats).

    Raises:
        ExperimentError: not a seed list.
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
        raise ExperimentError(
            f"invalid seeds {text!r} ({exc}); accepted: a seed, a range A-B or a comma list, "
            "e.g. 0-9 or 0,3,5-7"
        ) from None
    return out


def vlm_label(cfg: Any, assessor: str, methods: Sequence[str]) -> str:
    """Which VLM answered: ``"simulated"``, the model name (openai, replay), or none (geometry only)."""
    if "pivot" not in methods:
        return "none (geometry only)"
    if assessor == "sim":
        return "simulated"
    model = str(getattr(getattr(cfg, "semantic", None), "model", "") or assessor)
    return model if assessor == "openai" else f"{model} ({assessor})"


def _validate(methods: Sequence[str], trials: int, segment: str, workers: int, fault: str | None) -> None:
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise ExperimentError(f"unknown method(s) {bad or list(methods)}; accepted: {', '.join(METHODS)}")
    if trials < 1:
        raise ExperimentError(f"trials must be >= 1, got {trials}")
    if segment not in ("all", *SEGMENT_NAMES):
        raise ExperimentError(f"unknown segment {segment!r}; accepted: all, {', '.join(SEGMENT_NAMES)}")
    if workers < 1:
        raise ExperimentError(f"workers must be >= 1, got {workers}")
    if fault is not None and fault not in FAULTS:
        raise ExperimentError(f"unknown fault {fault!r}; accepted: {', '.join(FAULTS)}")


def run_experiment(
    cfg: Any,
    *,
    methods: Sequence[str] = METHODS,
    trials: int = 5,
    seed: int = 0,
    seeds: Sequence[int] | None = None,
    segment: str = "all",
    assessor: str = "sim",
    fault: str | None = None,
    workers: int = 1,
    bag_dir: Path | None = None,
    views_dir: Path | None = None,
    options: dict[str, Any] | None = None,
    progress: ProgressFn | None = None,
    test_kind: str | None = None,
) -> ExperimentResult:
    """Run ``trials`` trials of each method and summarise them.

    Args:
        cfg: ``PivotConfig``.
        methods: "geometry" and/or "pivot".
        trials: trials per method and world.
        seed: the world seed when ``seeds`` is None.
        seeds: world seeds (one world each); trial k on world s uses environment seed
            ``s + 1000 k``.
        segment: "all" or one segment name.
        assessor: PIVOT's assessor backend ("sim", "openai", "replay").
        fault: inject "vlm-timeout" or "vlm-garbage" into PIVOT's assessor.
        workers: parallel worker processes (1: in this process).
        bag_dir: write one bag per trial here (``<method>-<k>``, ``s<seed>-<method>-<k>`` with
            several seeds); None: no bags.
        views_dir: save the views of each query under here.
        options: :class:`~pivot_nav.sim.trial.TrialOptions` fields for every trial.
        progress: called with (job index, route progress m, route length m).
        test_kind: use ``make_test_scenario(test_kind, seed)`` instead of the route.

    Raises:
        ExperimentError: invalid arguments.
    """
    _validate(methods, trials, segment, workers, fault)
    worlds = [int(seed)] if seeds is None else [int(x) for x in seeds]
    if not worlds:
        raise ExperimentError("seeds must name at least one world seed")
    cfg_json = cfg.model_dump_json()
    jobs: list[dict[str, Any]] = []
    for s in worlds:
        for k in range(trials):
            for method in methods:
                job: dict[str, Any] = {
                    "id": len(jobs),
                    "method": method,
                    "seed": s + 1000 * k,
                    "trial": k,
                    "scenario_seed": s,
                    "segment": segment,
                    "cfg": cfg_json,
                    "assessor": assessor,
                    "fault": fault if method == "pivot" else None,
                    "options": dict(options or {}),
                    "test_kind": test_kind,
                }
                tag = f"{method}-{k}" if len(worlds) == 1 else f"s{s}-{method}-{k}"
                if bag_dir is not None:
                    job["bag"] = str(Path(bag_dir) / tag)
                if views_dir is not None:
                    job["views_dir"] = str(Path(views_dir) / tag)
                jobs.append(job)
    t0 = time.perf_counter()
    if workers == 1 or len(jobs) == 1:
        results = []
        for job in jobs:
            queue = _InlineQueue(progress) if progress is not None else None
            results.append(run_job(job, queue))
    else:
        results = _run_parallel(jobs, workers, progress)
    wall = time.perf_counter() - t0
    names = [
        sg.name
        for sg in build_scenario(
            seed=worlds[0], segment=segment, cfg_json=cfg_json, test_kind=test_kind
        ).segments
    ]
    vlm = vlm_label(cfg, assessor, methods)
    doc = results_document(
        [r.metrics for r in results], wall_s=wall, segment_names=names, vlm=vlm, seeds=worlds
    )
    doc["trials_per_seed"] = int(trials)
    doc["compute"] = compute_summary(results)
    return ExperimentResult(trials=results, results=doc, wall_s=wall, jobs=jobs, vlm=vlm, seeds=tuple(worlds))


def _worker_init(threads: int) -> None:
    import numba

    numba.set_num_threads(min(threads, int(numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]


def compute_summary(trials: Sequence[TrialResult]) -> dict[str, dict[str, Any]]:
    """Where the wall time of each method's trials went: per trial (mean) and per navigator tick.

    ``per_tick_ms`` divides each stage's total (scan rendering, costmap, planning, views,
    assessor, and the simulator's stepping between ticks, ``sim``) by the ticks of the trial,
    averaged over the trials.
    """
    out: dict[str, dict[str, Any]] = {}
    for method in sorted({t.method for t in trials}):
        ts = [t for t in trials if t.method == method]
        stages = list(ts[0].timings) if ts else []
        per_tick = {
            k: float(np.mean([t.timings[k]["total_ms"] / max(t.ticks, 1) for t in ts])) for k in stages
        }
        out[method] = {
            "trials": len(ts),
            "wall_s_mean": float(np.mean([t.wall_s for t in ts])),
            "cpu_s_mean": float(np.mean([t.cpu_s for t in ts])),
            "ticks_mean": float(np.mean([t.ticks for t in ts])),
            "scans_mean": float(np.mean([t.scans for t in ts])),
            "per_tick_ms": {k: round(v, 2) for k, v in per_tick.items()},
        }
    return out


def format_compute(compute: dict[str, dict[str, Any]]) -> list[str]:
    """One console line per method: wall and CPU per trial, ticks, and the per-tick breakdown."""
    lines = []
    for method, c in compute.items():
        tick = ", ".join(f"{k} {v:.1f}" for k, v in c["per_tick_ms"].items() if v > 0)
        lines.append(
            f"{method}: {c['wall_s_mean']:.1f} s wall, {c['cpu_s_mean']:.1f} s CPU per trial, "
            f"{c['ticks_mean']:.0f} ticks ({c['scans_mean']:.0f} scans); per tick (ms): {tick}"
        )
    return lines


class _InlineQueue:
    def __init__(self, fn: ProgressFn) -> None:
        self.fn = fn

    def put(self, item: tuple[int, float, float]) -> None:
        self.fn(*item)


def share_worlds(jobs: list[dict[str, Any]], stack: contextlib.ExitStack) -> list[dict[str, Any]]:
    """The jobs of a parallel run, told to share the worlds their workers build.

    When some world serves several jobs, a private temporary directory (removed when ``stack``
    closes) is named in each job as ``share_dir`` (see :func:`build_scenario`).
    """
    worlds = {(j["scenario_seed"], j["segment"], j.get("test_kind")) for j in jobs}
    if len(worlds) == len(jobs):
        return jobs
    share = stack.enter_context(tempfile.TemporaryDirectory(prefix="pivot-worlds-"))
    return [dict(j, share_dir=share) for j in jobs]


@contextlib.contextmanager
def trial_pool(jobs: list[dict[str, Any]], workers: int) -> Iterator[tuple[Any, list[dict[str, Any]], int]]:
    """A pool of spawned worker processes for trial ``jobs``: ``(pool, shared_jobs, n_workers)``.

    The jobs' worlds go to shared memory once (``shared_jobs`` carry their handles, see
    :func:`share_worlds`) and are freed on exit; each worker gets an equal share of the cores
    for numba's parallel ray marcher, so that workers do not oversubscribe them.
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    n = max(1, min(workers, len(jobs)))
    threads = max(1, (os.cpu_count() or 1) // n)
    with contextlib.ExitStack() as stack:
        shared = share_worlds(jobs, stack)
        pool = stack.enter_context(
            ProcessPoolExecutor(
                max_workers=n,
                mp_context=mp.get_context("spawn"),
                initializer=_worker_init,
                initargs=(threads,),
            )
        )
        yield pool, shared, n


def _run_parallel(jobs: list[dict[str, Any]], workers: int, progress: ProgressFn | None) -> list[TrialResult]:
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, wait

    with mp.get_context("spawn").Manager() as manager, trial_pool(jobs, workers) as (pool, shared, _n):
        q = manager.Queue() if progress is not None else None
        # Longest first (PIVOT trials hold for answers and ask): the last worker finishes sooner.
        order = sorted(shared, key=lambda j: j["method"] != "pivot")
        futures = {pool.submit(run_job, job, q): job["id"] for job in order}
        pending = set(futures)
        while pending:
            _done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            while q is not None and progress is not None:
                try:
                    progress(*q.get_nowait())
                except queue_mod.Empty:
                    break
        by_id = {futures[f]: f.result() for f in futures}
    return [by_id[j["id"]] for j in jobs]


def write_outputs(
    run_dir: Path, exp: ExperimentResult, scenario: Any, *, map_name: str = "route_map.png"
) -> dict[str, Path]:
    """Write results.json, table.md, runs.csv, trials.json and the route map into ``run_dir``.

    The route map shows the runs on ``scenario`` (the first world).
    """
    from pivot_nav.sim.routemap import render_route_map

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "results": run_dir / "results.json",
        "table": run_dir / "table.md",
        "runs": run_dir / "runs.csv",
        "trials": run_dir / "trials.json",
        "map": run_dir / map_name,
    }
    paths["results"].write_text(json.dumps(exp.results, indent=2) + "\n", encoding="utf-8")
    seeds = ", ".join(str(x) for x in exp.seeds)
    runs = len(exp.trials) // max(1, len({t.method for t in exp.trials}))
    caption = f"VLM: {exp.vlm}; world seeds {seeds}; {runs} run(s) per method (mean ± std over runs)"
    paths["table"].write_text(format_table_markdown(exp.results, caption=caption), encoding="utf-8")
    write_runs_csv(paths["runs"], exp)
    paths["trials"].write_text(
        json.dumps([t.summary() for t in exp.trials], indent=2, default=_default) + "\n", encoding="utf-8"
    )
    first: dict[str, TrialResult] = {}
    for t, job in zip(exp.trials, exp.jobs, strict=False):
        if int(job.get("scenario_seed", exp.seeds[0])) == int(getattr(scenario, "seed", exp.seeds[0])):
            first.setdefault(t.method, t)
    render_route_map(
        scenario.world,
        list(first.values()),
        paths["map"],
        taught_path=scenario.taught_path,
        segments=getattr(scenario, "segments", ()),
        title=(
            f"Closed-loop route (world seed {getattr(scenario, 'seed', exp.seeds[0])}): trajectories, "
            f"interventions and VLM queries — VLM: {exp.vlm}"
        ),
    )
    return paths


def write_runs_csv(path: Path, exp: ExperimentResult) -> Path:
    """``runs.csv``: one row per run (world seed, trial, method) and segment (:data:`RUNS_CSV_COLUMNS`)."""
    import csv

    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(RUNS_CSV_COLUMNS)
        for t, job in zip(exp.trials, exp.jobs, strict=True):
            for name, m in t.metrics.segments.items():
                w.writerow(
                    [
                        job.get("scenario_seed", ""),
                        job.get("trial", ""),
                        t.seed,
                        t.method,
                        exp.vlm if t.method == "pivot" else "none",
                        name,
                        f"{m.distance_m:.2f}",
                        f"{m.d_auto_m:.2f}",
                        f"{m.autonomy:.3f}",
                        m.interventions,
                        m.tp,
                        m.fp,
                        m.collisions,
                        "" if m.mdbi_m is None else f"{m.mdbi_m:.2f}",
                        f"{m.time_min:.3f}",
                        t.metrics.vlm_queries,
                        m.hidden_stopper_queries,
                        int(bool(t.completed)),
                    ]
                )
    return path


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
