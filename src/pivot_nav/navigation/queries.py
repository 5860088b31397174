"""Queries in flight: submitted to the assessor, polled on the navigator's clock, never waited for.

Each query is a region of the robot-frame scan shown to the VLM (paper III-B); its handle is
polled at every tick. An answer becomes the region's class (tau = fuse(scores), classify); an
error, an invalid answer or a deadline passed makes it no-go, never clear. Queries in flight when
a human takes over are abandoned: their answers, when they come, are logged and ignored.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pivot_nav.cloud import PointCloud
from pivot_nav.navigation.records import SEVERITY, AssessClass, AssessmentRecord, NavigationError
from pivot_nav.transforms import to_frame2d

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig
    from pivot_nav.navigation.memory import SemanticMemory
    from pivot_nav.semantic import AsyncAssessor, PendingAnswer

__all__ = ["InFlight", "QueryDesk"]


@dataclass
class InFlight:
    """A submitted query: its region, handle and deadline."""

    record: AssessmentRecord
    handle: PendingAnswer
    deadline_s: float


class QueryDesk:
    """Submits queries and takes their answers in.

    Args:
        assessor: an asynchronous assessor (``pivot_nav.semantic.as_async`` makes one).
        cfg: the configuration (semantic weights and thresholds, navigation deadline).
        views_dir: where the five views of each query are saved (``navigation.save_views``).
    """

    def __init__(self, assessor: AsyncAssessor, cfg: PivotConfig, *, views_dir: Path | None = None) -> None:
        self.assessor = assessor
        self.cfg = cfg
        self.views_dir = views_dir
        w = cfg.semantic.weights
        self.weights = (float(w[0]), float(w[1]), float(w[2]))
        self.inflight: dict[str, InFlight] = {}
        self.abandoned: dict[str, InFlight] = {}
        self.submitted = 0

    @classmethod
    def for_assessor(
        cls, assessor: Any, cfg: PivotConfig, *, views_dir: str | Path | None = None
    ) -> QueryDesk:
        """A desk for any assessor: a blocking one runs on a pool of ``navigation.max_inflight``
        threads (``pivot_nav.semantic.as_async``), an asynchronous one is used as it is."""
        from pivot_nav.semantic import as_async

        vdir = Path(views_dir) if views_dir is not None else None
        return cls(as_async(assessor, max_workers=cfg.navigation.max_inflight), cfg, views_dir=vdir)

    def submit(self, rec: AssessmentRecord, cloud_r: PointCloud, now_s: float) -> float:
        """Send the query of the pending region ``rec`` (robot-frame scan ``cloud_r``); returns
        the wall time spent rendering views here (ms, only when views are saved)."""
        from pivot_nav.semantic import Query

        roi_r = to_frame2d(rec.polygon, rec.robot_pose)
        query = Query(
            cloud=cloud_r, roi_polygon=roi_r, roi_mask=None, pose=rec.robot_pose, region_id=rec.region_id
        )
        views_ms = 0.0
        if self.cfg.navigation.save_views and self.views_dir is not None:
            from pivot_nav.semantic import render_views

            t0 = time.perf_counter()
            rec.views_dir = str(self.views_dir / rec.region_id)
            render_views(query, self.cfg.semantic).save(rec.views_dir)
            views_ms = (time.perf_counter() - t0) * 1e3
        handle = self.assessor.submit(query, now_s=now_s)
        self.inflight[rec.region_id] = InFlight(rec, handle, now_s + self.cfg.navigation.query_deadline_s)
        self.submitted += 1
        return views_ms

    def ready(self, now_s: float) -> bool:
        """Whether an answer (or a deadline) is due at ``now_s``."""
        return any(f.handle.ready(now_s) or now_s >= f.deadline_s for f in self.inflight.values())

    def poll(self, now_s: float) -> list[AssessmentRecord]:
        """Take in every answer that is ready and every deadline passed; returns those records."""
        done = []
        for rid, f in list(self.inflight.items()):
            if f.handle.ready(now_s):
                self._resolve(f.record, f.handle, now_s)
            elif now_s >= f.deadline_s:
                f.handle.cancel()
                self._fail(
                    f.record, f"deadline: no answer within {self.cfg.navigation.query_deadline_s:g} s", now_s
                )
            else:
                continue
            del self.inflight[rid]
            done.append(f.record)
        return done

    def abandon(self, memory: SemanticMemory | None = None) -> list[str]:
        """Give up on every query in flight (a human took over); returns their region ids.

        Their pending regions are forgotten from ``memory`` when given; their answers, when
        they come, are only logged (:meth:`late`).
        """
        ids = list(self.inflight)
        self.abandoned.update(self.inflight)
        self.inflight.clear()
        if memory is not None:
            for rid in ids:
                memory.remove(rid)
        return ids

    def late(self, now_s: float) -> list[tuple[str, float]]:
        """Abandoned queries whose answers have come in since: (region id, latency), to log and ignore."""
        out = []
        for rid, f in list(self.abandoned.items()):
            if f.handle.ready(now_s) or now_s >= f.deadline_s:
                out.append((rid, now_s - f.record.t_s))
                del self.abandoned[rid]
        return out

    def close(self) -> None:
        """Cancel whatever is in flight."""
        for f in [*self.inflight.values(), *self.abandoned.values()]:
            f.handle.cancel()
        self.inflight.clear()
        self.abandoned.clear()

    # ------------------------------------------------------------------ answers
    def _resolve(self, rec: AssessmentRecord, handle: Any, now_s: float) -> None:
        from pivot_nav.semantic import classify, fuse

        try:
            answer = handle.result()
            scores = (float(answer.power), float(answer.vibration), float(answer.slip))
            if not all(np.isfinite(v) and 0.0 <= v <= 1.0 for v in scores):
                raise NavigationError(f"assessor returned scores outside [0, 1]: {scores}")
            tau = float(fuse(answer, weights=self.weights))
            if not (np.isfinite(tau) and 0.0 <= tau <= 1.0):
                raise NavigationError(f"fused score tau={tau} is outside [0, 1]")
            cls = str(classify(tau, self.cfg.semantic))
            if cls not in SEVERITY or cls == AssessClass.PENDING:
                raise NavigationError(f"classify returned {cls!r}; accepted: clear, caution, no-go")
        except Exception as exc:  # any assessor failure is a no-go, never a clear (III-D, safety)
            self._fail(rec, f"{type(exc).__name__}: {exc}", now_s)
            return
        rec.cls, rec.tau, rec.scores = cls, tau, scores
        rec.model, rec.reasoning = str(answer.model), str(answer.reasoning)
        rec.evidence = getattr(answer, "evidence", None)  # opaque: passed through, never read
        rec.simulated = bool(self.assessor.simulated)
        rec.answered_s, rec.latency_s = now_s, now_s - rec.t_s

    def _fail(self, rec: AssessmentRecord, error: str, now_s: float) -> None:
        rec.cls, rec.tau, rec.scores, rec.failed, rec.error = AssessClass.NO_GO.value, 1.0, None, True, error
        rec.simulated = bool(self.assessor.simulated)
        rec.answered_s, rec.latency_s = now_s, now_s - rec.t_s
