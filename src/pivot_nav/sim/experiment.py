"""Repeated closed-loop trials of geometry-only vs PIVOT, in parallel, and their outputs.

``run_experiment`` runs ``trials`` trials of each method on the same scenario (trial k uses seed
``seed + k`` for the environment; the route world is built from ``seed``), across worker
processes (spawn-safe: each job is a plain dict handled by a top-level function). ``write_outputs``
writes ``results.json`` (the shape of :func:`~pivot_nav.sim.evaluation.results_document`),
``table.md``, ``route_map.png`` and ``trials.json`` into a run directory.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_nav.errors import PivotError
from pivot_nav.sim.evaluation import SEGMENT_NAMES, format_table_markdown, results_document
from pivot_nav.sim.trial import FAULTS, METHODS, TrialOptions, TrialResult, run_trial

__all__ = [
    "ExperimentError",
    "ExperimentResult",
    "build_scenario",
    "run_experiment",
    "run_job",
    "write_outputs",
]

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


_SCENARIOS: dict[str, Any] = {}


def build_scenario(*, seed: int, segment: str, cfg_json: str, test_kind: str | None = None) -> Any:
    """The scenario of an experiment, cached per process (the route world is costly to build)."""
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.scenario import make_route, make_test_scenario

    key = f"{seed}|{segment}|{test_kind}|{cfg_json}"
    if key not in _SCENARIOS:
        cfg = PivotConfig.model_validate_json(cfg_json)
        if test_kind is not None:
            _SCENARIOS[key] = make_test_scenario(test_kind, seed)
        else:
            _SCENARIOS[key] = make_route(seed, segment=segment, cfg=cfg)
    return _SCENARIOS[key]


def run_job(job: dict[str, Any], queue: Any = None) -> TrialResult:
    """Run one trial described by a plain dict (top-level so worker processes can import it)."""
    from pivot_nav.config import PivotConfig

    cfg = PivotConfig.model_validate_json(job["cfg"])
    scenario = build_scenario(
        seed=job["scenario_seed"], segment=job["segment"], cfg_json=job["cfg"], test_kind=job.get("test_kind")
    )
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
        trials: trials per method.
        seed: route seed; trial k uses environment seed ``seed + k``.
        segment: "all" or one segment name.
        assessor: PIVOT's assessor backend ("sim", "openai", "replay").
        fault: inject "vlm-timeout" or "vlm-garbage" into PIVOT's assessor.
        workers: parallel worker processes (1: in this process).
        bag_dir: write one bag per trial here (``<method>-<k>``); None: no bags.
        views_dir: save the views of each query under here.
        options: :class:`~pivot_nav.sim.trial.TrialOptions` fields for every trial.
        progress: called with (job index, route progress m, route length m).
        test_kind: use ``make_test_scenario(test_kind, seed)`` instead of the route.

    Raises:
        ExperimentError: invalid arguments.
    """
    _validate(methods, trials, segment, workers, fault)
    cfg_json = cfg.model_dump_json()
    jobs: list[dict[str, Any]] = []
    for k in range(trials):
        for method in methods:
            job: dict[str, Any] = {
                "id": len(jobs),
                "method": method,
                "seed": int(seed) + k,
                "scenario_seed": int(seed),
                "segment": segment,
                "cfg": cfg_json,
                "assessor": assessor,
                "fault": fault if method == "pivot" else None,
                "options": dict(options or {}),
                "test_kind": test_kind,
            }
            if bag_dir is not None:
                job["bag"] = str(Path(bag_dir) / f"{method}-{k}")
            if views_dir is not None:
                job["views_dir"] = str(Path(views_dir) / f"{method}-{k}")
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
        s.name
        for s in build_scenario(seed=seed, segment=segment, cfg_json=cfg_json, test_kind=test_kind).segments
    ]
    doc = results_document([r.metrics for r in results], wall_s=wall, segment_names=names)
    return ExperimentResult(trials=results, results=doc, wall_s=wall, jobs=jobs)


class _InlineQueue:
    def __init__(self, fn: ProgressFn) -> None:
        self.fn = fn

    def put(self, item: tuple[int, float, float]) -> None:
        self.fn(*item)


def _run_parallel(jobs: list[dict[str, Any]], workers: int, progress: ProgressFn | None) -> list[TrialResult]:
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager:
        q = manager.Queue() if progress is not None else None
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool:
            futures = {pool.submit(run_job, job, q): job["id"] for job in jobs}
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
    """Write results.json, table.md, trials.json and the route map into ``run_dir``."""
    from pivot_nav.sim.routemap import render_route_map

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "results": run_dir / "results.json",
        "table": run_dir / "table.md",
        "trials": run_dir / "trials.json",
        "map": run_dir / map_name,
    }
    paths["results"].write_text(json.dumps(exp.results, indent=2) + "\n", encoding="utf-8")
    paths["table"].write_text(format_table_markdown(exp.results), encoding="utf-8")
    paths["trials"].write_text(
        json.dumps([t.summary() for t in exp.trials], indent=2, default=_default) + "\n", encoding="utf-8"
    )
    first: dict[str, TrialResult] = {}
    for t in exp.trials:
        first.setdefault(t.method, t)
    render_route_map(
        scenario.world,
        list(first.values()),
        paths["map"],
        taught_path=scenario.taught_path,
        segments=getattr(scenario, "segments", ()),
    )
    return paths


def _default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
