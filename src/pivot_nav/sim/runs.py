"""The run layer of ``pivot sim`` and ``pivot study``: typed trial jobs, run here or on Dask.

A :class:`TrialJob` names one closed-loop trial completely: the scene (a route segment, ``all``,
or another name of :func:`~pivot_nav.sim.scenario.make_scene`) and its world seed, the method,
the trial index k (environment seed ``world_seed + 1000 k``: sensor noise, robot response, the
simulated VLM's draws), config overrides on top of the study's base config, the assessor, an
injected fault and trial options. The process that runs a job builds its world from the scene
name and seed (deterministic; the last worlds are kept per process), so a job travels as a few
hundred bytes.

:func:`run_jobs` runs jobs in this process (``workers=1``), on a local Dask cluster of
``workers`` processes on 127.0.0.1, or on an existing cluster (``scheduler="tcp://HOST:PORT"``),
and returns one :class:`RunRecord` per job, in job order: the job's
:class:`~pivot_nav.sim.trial.TrialResult`, or the error it raised (a run that raises is a record
with its error; the other runs go on).

A worker that dies takes no run with it: the scheduler gives its task to another worker (up to
``distributed.scheduler.allowed-failures`` times); an error of the machine rather than of the run
(``OSError``, ``MemoryError``) is retried :data:`RETRIES` times. With a :class:`RunStore` every
finished run is written as it arrives, one file each, atomically; ``run_jobs`` with a store
runs only the jobs it has no file for (a study resumed after an interruption).

With ``reuse``, a finished run stands in for a job that differs from it only in the simulated
VLM's rates (``sim.vlm.stopper_miss_rate``, ``false_stop_rate``, ``confusion_rate``) when every
rate decision of the run comes out the same under the job's rates
(:func:`~pivot_nav.sim.vlm.draws_agree`): the trial is deterministic, so running the job would
give the same run.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import shutil
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pivot_nav.errors import PivotError
from pivot_nav.jsonable import json_default
from pivot_nav.sim.kinds import Fault, Method

__all__ = [
    "RETRIES",
    "RunRecord",
    "RunStore",
    "StudyError",
    "TrialJob",
    "check_workers",
    "execute",
    "run_jobs",
    "scene_of",
]

RETRIES = 2
"""Dask retries of a run that failed on an error of the machine (``OSError``, ``MemoryError``)."""

_MACHINE_ERRORS = (OSError, MemoryError)
_RATE_KEYS = frozenset({"sim.vlm.stopper_miss_rate", "sim.vlm.false_stop_rate", "sim.vlm.confusion_rate"})

ProgressFn = Callable[[float, int], None]
"""``progress(runs done, runs in all)``; in this process ``done`` grows within a run too."""


class StudyError(PivotError, ValueError):
    """A study or one of its jobs was asked for with invalid methods, scene, seeds, trials or workers."""


@dataclass(frozen=True)
class TrialJob:
    """One closed-loop trial, named completely (picklable, JSON-able).

    Attributes:
        world_seed: the world's seed.
        segment: the scene: a route segment, ``all``, or any name of
            :func:`~pivot_nav.sim.scenario.make_scene`.
        method: geometry or pivot.
        trial: the trial index k on this world (environment seed ``world_seed + 1000 k``).
        overrides: ``section.field=value`` overrides on top of the study's base config.
        assessor: PIVOT's assessor backend (sim, openai, replay).
        fault: a fault injected into PIVOT's assessor.
        options: :class:`~pivot_nav.sim.trial.TrialOptions` fields, as ``(name, value)`` pairs.
        bag: write the trial's bag here (None: no bag).
        views_dir: save the views of each query under here (None: not saved).
    """

    world_seed: int
    segment: str
    method: Method
    trial: int = 0
    overrides: tuple[str, ...] = ()
    assessor: str = "sim"
    fault: Fault | None = None
    options: tuple[tuple[str, Any], ...] = ()
    bag: str | None = None
    views_dir: str | None = None

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "method", Method(self.method))
            object.__setattr__(self, "fault", None if self.fault is None else Fault(self.fault))
        except ValueError as exc:
            raise StudyError(f"{exc}; methods: {', '.join(Method)}; faults: {', '.join(Fault)}") from None
        object.__setattr__(self, "overrides", tuple(str(o) for o in self.overrides))
        object.__setattr__(self, "options", tuple((str(k), v) for k, v in self.options))

    @property
    def env_seed(self) -> int:
        """The environment seed of the trial: ``world_seed + 1000 trial``."""
        return int(self.world_seed) + 1000 * int(self.trial)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (``TrialJob(**d)`` is the job again)."""
        return asdict(self)

    def key(self) -> str:
        """What the run is, as 16 hex digits: every field but where its bag and views go."""
        d = {k: v for k, v in self.to_dict().items() if k not in ("bag", "views_dir")}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def label(self) -> str:
        """A short readable name: ``s<world seed>-<method>-<trial>``."""
        return f"s{self.world_seed}-{self.method}-{self.trial}"


@dataclass
class RunRecord:
    """What became of one job: its trial's result, or the error it raised.

    Attributes:
        job: the job.
        result: the trial (None when it failed).
        error: ``"ErrorType: message"`` of a run that failed.
        stoppers: per segment (and ``"complete"``): (queries about a stopper, those answered
            clear or caution), :func:`~pivot_nav.sim.evaluation.stopper_answers`.
        source: ``"ran"`` (run now), ``"file"`` (a finished run read from the store) or
            ``"same"`` (another job's run standing in, see ``same_as``).
        same_as: the index of the job whose run stands in for this one.
    """

    job: TrialJob
    result: Any = None
    error: str | None = None
    stoppers: dict[str, tuple[int, int]] = field(default_factory=dict)
    source: str = "ran"
    same_as: int | None = None

    @property
    def ok(self) -> bool:
        """The run finished (it has a result)."""
        return self.result is not None

    def stopper_counts(self, segment: str) -> tuple[int, int]:
        """(queries about a stopper, missed: answered clear or caution) on ``segment``."""
        counts = self.stoppers.get(segment, (0, 0))
        return int(counts[0]), int(counts[1])


# ----------------------------------------------------------------------------- on a worker
_SCENES: dict[str, Any] = {}
_SCENE_CACHE_SIZE = 2
"""Worlds kept per process (a full route is about 200 MB; jobs come world by world)."""


def scene_of(segment: str, seed: int, cfg: Any) -> Any:
    """The scene ``segment`` of world ``seed`` under ``cfg``, kept for the next job of this process.

    A scene is shaped by ``cfg.sim`` less the simulated VLM's settings (``sim.vlm``), so jobs
    that differ only in other sections, or in the VLM, share one world.

    Raises:
        ScenarioError: unknown scene name.
    """
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.scenario import make_scene

    shaping = PivotConfig(sim=cfg.sim.model_copy(deep=True))
    shaping.sim.vlm = type(cfg.sim.vlm)()
    key = f"{segment}|{int(seed)}|{shaping.model_dump_json()}"
    if key not in _SCENES:
        while len(_SCENES) >= _SCENE_CACHE_SIZE:
            _SCENES.pop(next(iter(_SCENES)))
        _SCENES[key] = make_scene(segment, int(seed), cfg)
    return _SCENES[key]


def _set_threads(threads: int | None) -> None:
    if threads is None:
        return
    import numba

    numba.set_num_threads(max(1, min(int(threads), int(numba.config.NUMBA_NUM_THREADS))))  # type: ignore[attr-defined]


def execute(
    job: TrialJob,
    cfg_json: str,
    threads: int | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> RunRecord:
    """Run one job here (the task a Dask worker runs): its record, with the error if it raised.

    Args:
        job: the job.
        cfg_json: the study's base config (``PivotConfig.model_dump_json()``).
        threads: numba threads for the ray marcher (None: numba's default).
        progress: called with (route progress m, route length m) during the trial.

    Raises:
        OSError, MemoryError: errors of the machine rather than of the run (retried by Dask).
    """
    from pivot_nav.config import PivotConfig, apply_overrides
    from pivot_nav.sim.evaluation import stopper_answers
    from pivot_nav.sim.trial import TrialOptions, run_trial

    _set_threads(threads)
    try:
        cfg = apply_overrides(PivotConfig.model_validate_json(cfg_json), list(job.overrides))
        scene = scene_of(job.segment, job.world_seed, cfg)
        opts = TrialOptions.from_config(cfg.sim.trial, **dict(job.options))
        if job.bag is not None:
            bag = Path(job.bag)
            if bag.is_dir():  # what a worker that died in this run left behind
                shutil.rmtree(bag)
            opts.bag = bag
        if job.views_dir is not None:
            opts.views_dir = Path(job.views_dir)
        opts.progress = progress
        result = run_trial(
            scene, str(job.method), job.env_seed, cfg=cfg, options=opts,
            assessor_name=job.assessor, fault=None if job.fault is None else str(job.fault),
        )  # fmt: skip
        return RunRecord(job, result, stoppers=stopper_answers(scene, result.queries))
    except _MACHINE_ERRORS:
        raise
    except Exception as exc:  # the run's own failure: a row with its error, the study goes on
        return RunRecord(job, error=f"{type(exc).__name__}: {exc}")


# ----------------------------------------------------------------------------- the store
def _result_from_dict(d: dict[str, Any]) -> Any:
    from pivot_nav.sim.evaluation import InterventionRecord, SegmentMetrics, Track, TrialMetrics
    from pivot_nav.sim.trial import TrialResult

    m = dict(d["metrics"])
    m["segments"] = {k: SegmentMetrics(**v) for k, v in m["segments"].items()}
    track: dict[str, Any] = {k: None if v is None else np.asarray(v) for k, v in d["track"].items()}
    return TrialResult(
        **{
            **d,
            "metrics": TrialMetrics(**m),
            "track": Track(**track),
            "interventions": [InterventionRecord(**iv) for iv in d["interventions"]],
            "tick_ms": tuple(d["tick_ms"]),
            "vlm_draws": None if d["vlm_draws"] is None else [(str(n), float(u)) for n, u in d["vlm_draws"]],
        }
    )


def _record_doc(rec: RunRecord, config_sha: str) -> dict[str, Any]:
    return {
        "job": rec.job.to_dict(),
        "key": rec.job.key(),
        "config_sha": config_sha,
        "result": asdict(rec.result),
        "stoppers": {k: list(v) for k, v in rec.stoppers.items()},
    }


def _record_from_doc(doc: dict[str, Any], source: str) -> RunRecord:
    stoppers = {k: (int(v[0]), int(v[1])) for k, v in doc["stoppers"].items()}
    job = TrialJob(**doc["job"])
    return RunRecord(job, _result_from_dict(doc["result"]), stoppers=stoppers, source=source)


def _normalised(rec: RunRecord) -> RunRecord:
    """The record as it reads back from its file (lists for tuples and arrays in the queries)."""
    if not rec.ok:
        return rec
    doc = json.loads(json.dumps(_record_doc(rec, ""), default=json_default))
    out = _record_from_doc(doc, rec.source)
    out.job = rec.job
    return out


class RunStore:
    """One file per finished run (``<label>-<key>.json.gz`` under ``root``), written atomically.

    A file holds the job, the trial's result and its stopper counts, and the digest of the base
    config it ran under; a file for another job or config, or one that does not read, is not a
    finished run (it runs again). Failed runs get no file.
    """

    def __init__(self, root: str | Path, cfg: Any) -> None:
        self.root = Path(root)
        self.config_sha = hashlib.sha256(cfg.model_dump_json().encode()).hexdigest()[:16]

    def path(self, job: TrialJob) -> Path:
        """Where the run of ``job`` is (or will be) written."""
        return self.root / f"{job.label()}-{job.key()}.json.gz"

    def load(self, job: TrialJob) -> RunRecord | None:
        """The finished run of ``job`` (None: none, or not this job's under this config)."""
        path = self.path(job)
        try:
            with gzip.open(path, "rt", encoding="utf-8") as fh:
                doc = json.load(fh)
            if doc.get("key") != job.key() or doc.get("config_sha") != self.config_sha:
                return None
            rec = _record_from_doc(doc, "file")
        except (OSError, EOFError, ValueError, KeyError, TypeError):
            return None
        rec.job = job
        return rec

    def save(self, rec: RunRecord) -> Path:
        """Write a finished run (a temporary file renamed into place)."""
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.path(rec.job)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            with gzip.open(tmp, "wt", encoding="utf-8") as fh:
                json.dump(_record_doc(rec, self.config_sha), fh, default=json_default)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path


# ----------------------------------------------------------------------------- dispatch
class _Dispatcher:
    """Hands out the jobs to run, stands finished runs in for the jobs they provably equal.

    Jobs of one group differ at most in the simulated VLM's rates. When a group's next job comes
    up and a finished run of the group took every rate decision the same way under the job's
    rates, that run is the job's. Groups run in job order, one job in flight per group while
    other groups have work; an idle worker takes a busy group's next job rather than wait.
    PIVOT jobs go first (the longest): the last worker finishes sooner.
    """

    def __init__(
        self,
        jobs: Sequence[TrialJob],
        records: list[RunRecord | None],
        rates: list[dict[str, float]],
        reuse: bool,
        store: RunStore | None,
        progress: ProgressFn | None,
    ) -> None:
        self.jobs, self.records, self.rates, self.reuse = jobs, records, rates, reuse
        self.store, self.progress = store, progress
        self.groups = [_group(j) for j in jobs]
        self.queue: dict[tuple[Any, ...], deque[int]] = {}
        self.busy: dict[tuple[Any, ...], int] = {}
        self.ran: dict[tuple[Any, ...], list[int]] = {}
        for i in sorted(range(len(jobs)), key=lambda i: jobs[i].method != Method.PIVOT):
            g = self.groups[i]
            self.busy.setdefault(g, 0)
            if records[i] is None:
                self.queue.setdefault(g, deque()).append(i)
            else:
                self.ran.setdefault(g, []).append(i)
        self.done_count = sum(r is not None for r in records)
        self.report(0.0)

    def report(self, partial: float) -> None:
        if self.progress is not None:
            self.progress(self.done_count + partial, len(self.jobs))

    def _stand_in(self, i: int) -> bool:
        from pivot_nav.sim.vlm import draws_agree

        if not self.reuse:
            return False
        for j in self.ran.get(self.groups[i], []):
            src = self.records[j]
            draws = None if src is None or not src.ok else src.result.vlm_draws
            if draws is not None and draws_agree(draws, self.rates[j], self.rates[i]):
                assert src is not None
                self.records[i] = RunRecord(
                    self.jobs[i], src.result, stoppers=src.stoppers, source="same", same_as=j
                )
                self.done_count += 1
                self.report(0.0)
                return True
        return False

    def next(self) -> int | None:
        """The next job to run (None: nothing left to hand out), standing in runs on the way."""
        for g, q in self.queue.items():
            while q and self.busy[g] == 0 and self._stand_in(q[0]):
                q.popleft()
        for idle_only in (True, False):
            for g, q in self.queue.items():
                if q and (self.busy[g] == 0 or not idle_only):
                    self.busy[g] += 1
                    return q.popleft()
        return None

    def done(self, i: int, rec: RunRecord) -> None:
        """Record job ``i``'s run (and write it to the store when it finished)."""
        g = self.groups[i]
        self.busy[g] -= 1
        self.ran.setdefault(g, []).append(i)
        rec = _normalised(rec)
        self.records[i] = rec
        if rec.ok and self.store is not None:
            self.store.save(rec)
        self.done_count += 1
        self.report(0.0)


def _group(job: TrialJob) -> tuple[Any, ...]:
    d = {k: v for k, v in job.to_dict().items() if k not in ("bag", "views_dir")}
    d["overrides"] = [o for o in job.overrides if o.partition("=")[0].strip() not in _RATE_KEYS]
    return tuple(sorted((k, json.dumps(v, sort_keys=True)) for k, v in d.items()))


def _rates(cfg: Any, jobs: Sequence[TrialJob]) -> tuple[list[dict[str, float]], bool]:
    """Each job's simulated-VLM rates, and whether every job is deterministic (reuse allowed)."""
    from pivot_nav.config import apply_overrides
    from pivot_nav.sim.vlm import RATE_FIELDS

    cfgs: dict[tuple[str, ...], Any] = {}
    for j in jobs:
        if j.overrides not in cfgs:
            cfgs[j.overrides] = apply_overrides(cfg, list(j.overrides)) if j.overrides else cfg
    rates = [{f: float(getattr(cfgs[j.overrides].sim.vlm, f)) for f in RATE_FIELDS} for j in jobs]
    # With the planner's budget on the wall clock (budget_edges_per_ms unset) a rerun can differ.
    deterministic = all(c.planner.budget_edges_per_ms is not None for c in cfgs.values())
    return rates, deterministic


def check_workers(workers: int, scheduler: str | None) -> None:
    """Check how jobs are to run.

    Raises:
        StudyError: ``workers`` below 1, or several workers and a scheduler.
    """
    if workers < 1:
        raise StudyError(f"workers must be >= 1, got {workers}")
    if workers > 1 and scheduler is not None:
        raise StudyError("give --workers N (a local cluster) or --scheduler (an existing one), not both")


def run_jobs(
    jobs: Sequence[TrialJob],
    cfg: Any,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: ProgressFn | None = None,
    store: RunStore | None = None,
    reuse: bool = True,
) -> list[RunRecord]:
    """Run every job (or read its finished run from ``store``); one record per job, in job order.

    Args:
        jobs: the jobs.
        cfg: the base ``PivotConfig`` (each job's overrides apply on top).
        workers: 1: one after the other in this process; N > 1: a local Dask cluster of N
            single-threaded worker processes (each gets 1/N of the cores for numba).
        scheduler: an existing Dask cluster's scheduler, ``tcp://HOST:PORT`` (every worker needs
            the same pivot-nav; a worker's numba threads are its ``NUMBA_NUM_THREADS``).
        progress: called as runs finish (see :data:`ProgressFn`).
        store: where finished runs are read from and written to (None: nowhere).
        reuse: let a finished run stand in for a job it provably equals (see the module doc);
            off when a planner budget is on the wall clock (runs are then not deterministic).

    Raises:
        StudyError: ``workers`` below 1, or several workers and a scheduler.
        ConfigError: Dask is not installed, or no scheduler answers at ``scheduler``.
    """
    check_workers(workers, scheduler)
    jobs = list(jobs)
    records: list[RunRecord | None] = [None] * len(jobs)
    if store is not None:
        records = [store.load(j) for j in jobs]
    rates, deterministic = _rates(cfg, jobs)
    disp = _Dispatcher(jobs, records, rates, reuse and deterministic, store, progress)
    cfg_json = cfg.model_dump_json()
    if workers == 1 and scheduler is None:
        while (i := disp.next()) is not None:
            disp.done(i, _here(jobs[i], cfg_json, disp))
    else:
        _on_dask(jobs, cfg_json, disp, workers, scheduler)
    out = [r for r in disp.records if r is not None]
    assert len(out) == len(jobs)
    return out


def _here(job: TrialJob, cfg_json: str, disp: _Dispatcher) -> RunRecord:
    last = [-1e9]

    def report(p: float, length: float) -> None:
        if p - last[0] >= 5.0 or p >= length - 1.0:
            last[0] = p
            disp.report(min(p / max(length, 1e-9), 0.99))

    try:
        return execute(job, cfg_json, None, report if disp.progress is not None else None)
    except _MACHINE_ERRORS as exc:
        return RunRecord(job, error=f"{type(exc).__name__}: {exc}")


def _on_dask(
    jobs: Sequence[TrialJob], cfg_json: str, disp: _Dispatcher, workers: int, scheduler: str | None
) -> None:
    from dask.distributed import as_completed

    from pivot_nav.grounding.fanout import dask_client

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    threads = None if scheduler is not None else max(1, cores // workers)
    with dask_client(workers, scheduler) as client:
        running: dict[Any, int] = {}
        finished = as_completed()

        def fill() -> None:
            capacity = max(1, sum(client.nthreads().values()))
            while len(running) < capacity and (i := disp.next()) is not None:
                fut = client.submit(execute, jobs[i], cfg_json, threads, pure=False, retries=RETRIES)
                running[fut] = i
                finished.add(fut)

        fill()
        for fut in finished:
            i = running.pop(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # a machine error after its retries, or a task lost with its workers
                rec = RunRecord(jobs[i], error=f"{type(exc).__name__}: {exc}")
            disp.done(i, rec)
            fill()
