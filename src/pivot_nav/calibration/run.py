"""``calibrate(bags, assessor, cfg)``: VLM predictions along recorded drives, then the grounding.

Per bag (one task each, here or on Dask)::

    signals = read_signals(bag)                 # one clock per bag, decoded chunk by chunk
    measured = measure(signals)                  # windows and raw metrics
    plans = plan_windows(measured, scan_times)   # scan lookahead_m before each window, swept strip
    for batch of queries from stream_queries(...):   # one scan decoded at a time
        answers = assess_batch(assessor, batch)      # concurrent, cached, rate limited
    measured.predictions = answers

then :func:`pivot_nav.grounding.fit` over every bag's windows: scalers, R, weights, tau.
An interrupted run continues where it stopped: answers already in the answer cache are not
asked again (the request hash covers the views, prompt and model).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pivot_nav.calibration.drive import plan_windows, scan_times, stream_queries
from pivot_nav.calibration.errors import CalibrateError
from pivot_nav.config import PivotConfig
from pivot_nav.errors import PivotError
from pivot_nav.grounding.clock import BagClock
from pivot_nav.grounding.fanout import BagFailure, BagOutcome, map_bags
from pivot_nav.grounding.pipeline import GroundingResult, Measured, fit, measure, read_signals

__all__ = ["BagCalibration", "CalibrationRun", "PredictionRow", "calibrate", "calibrate_bag"]

ProgressFn = Callable[[int, int], None]
AssessorSource = Any
"""An assessor (``assess(query)``) or a picklable ``factory(bag_path) -> assessor``."""


@dataclass
class PredictionRow:
    """One window's answer (scores NaN and ``error`` set when the query failed)."""

    bag: str
    d: float
    power: float
    vibration: float
    slip: float
    query_id: str
    latency_s: float
    cached: bool
    error: str = ""
    simulated: bool = False


@dataclass
class BagCalibration:
    """What one bag produced: its measured windows (with predictions) and the query counts."""

    bag: str
    measured: Measured
    rows: list[PredictionRow]
    queries: int
    asked: int
    cached: int
    failed: int
    request_bytes: int = 0
    notes: list[str] = field(default_factory=list)


def _resolve(assessor: AssessorSource, bag: Path) -> Any:
    if assessor is None or hasattr(assessor, "assess"):
        return assessor
    return assessor(bag)


def calibrate_bag(
    bag: str | Path,
    assessor: AssessorSource,
    cfg: PivotConfig,
    *,
    dry_run: bool = False,
    progress: ProgressFn | None = None,
) -> BagCalibration:
    """Predictions for every window of one bag (see the module docstring).

    With ``dry_run`` the views are rendered and the requests counted (and looked up in the
    answer cache), nothing is sent and no assessor is needed.

    Raises:
        SignalError, InsufficientDataError, ScanError, BagError: the bag cannot be grounded.
    """
    from pivot_nav.semantic import assess_batch, prepare_request
    from pivot_nav.semantic.cache import AnswerCache

    path = Path(bag)
    name = path.name
    g, c, sem = cfg.grounding, cfg.calibration, cfg.semantic
    m = measure(read_signals(path, g), g, name=name)
    clock = BagClock.from_dict(m.sources.get("_clock", {"time_source": g.time_source, "offset_s": 0.0}))
    width = c.strip_width_m if c.strip_width_m is not None else cfg.robot.width
    plans, notes = plan_windows(m, scan_times(path, clock, topic=c.scan_topic), c, g, width=width)
    m.notes.extend(notes)
    lidar = c.lidar_xyz if c.lidar_xyz is not None else (0.0, 0.0, cfg.robot.lidar_height)
    live = None if dry_run else _resolve(assessor, path)
    if live is None and not dry_run:
        raise CalibrateError("a live calibration needs an assessor (or use dry_run)")
    cache = AnswerCache.from_config(sem) if dry_run else None
    prepare = getattr(live, "prepare", None)
    pred = np.full((len(m.windows), 3), np.nan)
    rows: list[PredictionRow] = []
    counts = {"asked": 0, "cached": 0, "failed": 0, "bytes": 0}
    total = len(plans)
    done = 0
    if progress is not None:
        progress(0, total)

    def run_batch(batch: list[tuple[Any, Any]]) -> None:
        nonlocal done
        if dry_run:
            for p, q in batch:
                req = prepare_request(q, sem)
                counts["bytes"] += req.payload_bytes(sem.api)
                hit = cache.get(req.key) if cache is not None else None
                counts["cached" if hit is not None else "asked"] += 1
                rows.append(PredictionRow(name, p.d, np.nan, np.nan, np.nan, req.key, 0.0, hit is not None))
            done += len(batch)
            if progress is not None:
                progress(done, total)
            return
        items: list[Any] = []
        for _p, q in batch:
            try:
                items.append(prepare(q) if prepare is not None else q)
            except PivotError as exc:
                items.append(exc)
        todo = [i for i, it in enumerate(items) if not isinstance(it, PivotError)]
        assert live is not None
        # A simulated assessor draws its noise from one generator: asked in window order, one at a
        # time, its answers are reproducible (it answers at once; concurrency would only shuffle them).
        conc = 1 if getattr(live, "simulated", False) else sem.concurrency
        answers = assess_batch(live, [items[i] for i in todo], cfg=sem, concurrency=conc)
        results: list[Any] = list(items)
        for i, a in zip(todo, answers, strict=True):
            results[i] = a
        for (p, _q), a in zip(batch, results, strict=True):
            if isinstance(a, PivotError):
                counts["failed"] += 1
                rows.append(
                    PredictionRow(
                        name, p.d, np.nan, np.nan, np.nan, "", 0.0, False, f"{type(a).__name__}: {a}"
                    )
                )
                continue
            pred[p.k] = (a.power, a.vibration, a.slip)
            counts["cached" if a.cached else "asked"] += 1
            qid = a.request_hash or a.request_id or ""
            sim = bool(getattr(a, "simulated", False))
            rows.append(
                PredictionRow(
                    name, p.d, a.power, a.vibration, a.slip, qid, a.latency_s, a.cached, simulated=sim
                )
            )
        done += len(batch)
        if progress is not None:
            progress(done, total)

    batch: list[tuple[Any, Any]] = []
    for item in stream_queries(path, plans, topic=c.scan_topic, lidar_xyz=lidar, name=name):
        batch.append(item)
        if len(batch) >= c.batch_size:
            run_batch(batch)
            batch = []
    if batch:
        run_batch(batch)
    if counts["failed"]:
        m.notes.append(f"{counts['failed']} window(s) without a valid answer (their predictions are missing)")
    if not dry_run:
        m.predictions = pred
    return BagCalibration(
        bag=str(path),
        measured=m,
        rows=rows,
        queries=total,
        asked=counts["asked"],
        cached=counts["cached"],
        failed=counts["failed"],
        request_bytes=counts["bytes"],
        notes=notes,
    )


class _BagTask:
    """The per-bag task shipped to Dask workers (picklable)."""

    def __init__(self, assessor: AssessorSource, cfg: PivotConfig, dry_run: bool) -> None:
        self.assessor = assessor
        self.cfg = cfg
        self.dry_run = dry_run

    def __call__(self, bag: Path) -> BagCalibration:
        return calibrate_bag(bag, self.assessor, self.cfg, dry_run=self.dry_run)


@dataclass
class CalibrationRun:
    """Every bag's predictions and counts, the merged grounding (None in a dry run) and the failures."""

    bags: list[BagCalibration]
    failures: list[BagFailure]
    result: GroundingResult | None
    dry_run: bool = False

    @property
    def rows(self) -> list[PredictionRow]:
        """Every window's answer, bag by bag."""
        return [r for b in self.bags for r in b.rows]

    def write_predictions(self, path: str | Path) -> Path:
        """Write ``predictions.csv``: bag, d, scores, query_id, latency_s, cached, simulated, error."""
        p = Path(path)
        with p.open("w", newline="", encoding="utf-8") as fh:
            wr = csv.writer(fh)
            wr.writerow(
                [
                    "bag",
                    "d",
                    "power",
                    "vibration",
                    "slip",
                    "query_id",
                    "latency_s",
                    "cached",
                    "simulated",
                    "error",
                ]
            )
            for r in self.rows:
                wr.writerow(
                    [
                        r.bag,
                        f"{r.d:.3f}",
                        *("" if not np.isfinite(v) else f"{v:.4f}" for v in (r.power, r.vibration, r.slip)),
                        r.query_id,
                        f"{r.latency_s:.3f}",
                        int(r.cached),
                        int(r.simulated),
                        r.error,
                    ]
                )
        return p

    def counts(self) -> dict[str, int]:
        """Windows, queries, asked, cached and failed over every counted bag."""
        return {
            "bags": len(self.bags),
            "failed_bags": len(self.failures),
            "windows": sum(len(b.measured.windows) for b in self.bags),
            "queries": sum(b.queries for b in self.bags),
            "asked": sum(b.asked for b in self.bags),
            "cached": sum(b.cached for b in self.bags),
            "failed": sum(b.failed for b in self.bags),
            "request_bytes": sum(b.request_bytes for b in self.bags),
        }


def calibrate(
    bags: Sequence[str | Path],
    assessor: AssessorSource,
    cfg: PivotConfig | None = None,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    dry_run: bool = False,
    progress: ProgressFn | None = None,
) -> CalibrationRun:
    """Calibrate from recorded drives: predictions per window, then one grounding over all bags.

    Args:
        bags: ROS 1 / ROS 2 bags, each with LiDAR scans, odometry and the signals.
        assessor: an assessor, or a picklable ``factory(bag) -> assessor`` (needed when each bag
            has its own, e.g. the simulated VLM of a simulated drive); None only with ``dry_run``.
        cfg: the whole configuration (``grounding``, ``calibration``, ``semantic``, ``robot``).
        workers, scheduler: one Dask task per bag on a local cluster of ``workers`` (> 1)
            processes or on the scheduler at ``scheduler``; ``workers=1`` and no scheduler: in
            this process.
        dry_run: render and count the queries, send nothing, fit nothing.
        progress: ``progress(done, total)`` over the queries (in-process) or the bags (Dask).

    Raises:
        CalibrateError: no bag could be used (every failure is named), or ``workers`` < 1.
        CalibrationError: too few paired windows for correlations.
        SignalError, ScanError, BagError, ...: the only bag (in this process) cannot be used.
    """
    cfg = cfg or PivotConfig()
    if not bags:
        raise CalibrateError("no bag given")
    if workers < 1:
        raise CalibrateError(f"workers must be >= 1 (1 runs here), got {workers}")
    if workers > 1 or scheduler:
        outcomes = map_bags(
            _BagTask(assessor, cfg, dry_run), bags, workers=workers, scheduler=scheduler, progress=progress
        )
    elif len(bags) == 1:  # one bag here: its error keeps its type (bad input vs failure)
        one = calibrate_bag(bags[0], assessor, cfg, dry_run=dry_run, progress=progress)
        outcomes = [BagOutcome(str(bags[0]), one, None)]
    else:
        outcomes = map_bags(
            lambda b: calibrate_bag(b, assessor, cfg, dry_run=dry_run, progress=progress), bags
        )
    done = [o.result for o in outcomes if o.result is not None]
    failures = [o.failure for o in outcomes if o.failure is not None]
    if not done:
        raise CalibrateError("no bag could be calibrated: " + "; ".join(str(f) for f in failures))
    result = None
    if not dry_run:
        result = fit([b.measured for b in done], cfg.grounding)
        result.failures = {f.bag: f"{f.error}: {f.message}" for f in failures}
    return CalibrationRun(done, failures, result, dry_run)
