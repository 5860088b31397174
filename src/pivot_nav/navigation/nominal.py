"""The nominal level: the planner driven on each new costmap, and the navigator's collaborators.

A plan that stays valid on the new costmap (the robot on it, no lethal cell within the
footprint inflation of what is left of it, still reaching far enough) is followed without a
planner call; one that is valid but short or old is extended with a short budget; otherwise
C-BIT* plans. A NoPath without a cut (the search ran out of time) is retried once, longer.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.navigation.records import NavStep, Pose2
from pivot_nav.navigation.revision import FootprintCheck
from pivot_nav.navigation.roi import Blocked, PathLike, RoiGeometry, has_blocking
from pivot_nav.planning import NoPath, Plan

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig

__all__ = ["CostmapFn", "NominalLevel", "PlannerLike", "TrackerLike", "default_costmapper", "default_tracker"]

CostmapFn = Callable[[PointCloud, Any], Costmap]


class PlannerLike(Protocol):
    """The planner interface the navigator drives (``pivot_nav.planning.CBitStar``)."""

    def plan(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Plan | NoPath:
        """Plan from scratch."""
        ...

    def update(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Plan | NoPath:
        """Replan keeping the tree."""
        ...

    def corridor_cut(self, robot_pose: Any, costmap: Costmap, *, ahead_m: float) -> NoPath | None:
        """The blocking rule over the corridor ``ahead_m`` ahead, without a search."""
        ...

    def reset(self) -> None:
        """Forget the tree and the last projection (the next call plans from scratch)."""
        ...


class TrackerLike(Protocol):
    """The path tracker interface (``pivot_nav.navigation.tracker.Tracker``)."""

    def command(self, pose: Any, plan: Plan, *, speed_limit: float | None = None) -> Any:
        """Velocity command ``(v, omega, done)`` following ``plan``."""
        ...


class NominalLevel:
    """Drives the planner: reuse, extend or plan, with the retry and the corridor fallback.

    Args:
        planner: the planner (default C-BIT* on ``path``).
        path, cfg: the taught path and the configuration.
        geometry: the navigator's ROI rules (for the corridor fallback).
        footprint: the footprint check of a kept plan.
        log_retry: called with the reason when a NoPath without a cut is retried.
    """

    def __init__(
        self,
        planner: PlannerLike | None,
        path: PathLike,
        cfg: PivotConfig,
        *,
        geometry: RoiGeometry,
        footprint: FootprintCheck,
        log_retry: Callable[[str], None],
    ) -> None:
        if planner is None:
            from pivot_nav.planning import CBitStar

            planner = CBitStar(path, cfg.planner, robot=cfg.robot)  # type: ignore[arg-type]
        self.planner: PlannerLike = planner
        self.path, self.cfg, self.nav = path, cfg, cfg.navigation
        self.geometry, self.footprint, self._log_retry = geometry, footprint, log_retry
        self.plan: Plan | None = None
        self.calls = self.reuses = 0
        self.sources: Counter[str] = Counter()
        self.fresh = True
        self._planned_at_p = -np.inf

    def reset(self) -> None:
        """Forget the plan and the planner's tree and projection; the next call plans from scratch."""
        self.plan, self.fresh = None, True
        self.planner.reset()

    def next(self, pose: Pose2, p: float, step: NavStep, *, keep: bool) -> Plan | NoPath | Blocked:
        """The plan to follow on ``step.costmap``: kept (``keep``: it was followed), extended, or new."""
        assert step.costmap is not None
        t0 = time.perf_counter()
        reuse = self._reusable(pose, p, step.costmap) if keep else "plan"
        step.timings_ms["plan"] += (time.perf_counter() - t0) * 1e3
        if reuse == "reuse" and self.plan is not None:
            self.reuses += 1
            step.reused_plan = True
            return self.plan
        budget = min(self.nav.extend_budget_ms, self.cfg.planner.budget_ms) if reuse == "extend" else None
        # Out of NOMINAL (an answer came in, a takeover ended) the map changed under the tree: plan anew.
        result = self.run(pose, p, step, fresh=self.fresh or not keep, budget=budget)
        self.fresh = False
        return result

    def run(
        self, pose: Pose2, p: float, step: NavStep, *, fresh: bool, budget: float | None = None
    ) -> Plan | NoPath | Blocked:
        """One planner call on ``step.costmap`` (``fresh``: from scratch), with the retry and fallback."""
        assert step.costmap is not None
        costmap = step.costmap
        t0 = time.perf_counter()
        self.calls += 1
        self._planned_at_p = p
        result: Plan | NoPath | Blocked
        result = (self.planner.plan if fresh else self.planner.update)(pose, costmap, budget_ms=budget)
        if isinstance(result, NoPath) and not has_blocking(result):
            # Nothing cuts the corridor: the search ran out of time, so search again, longer.
            self._log_retry(str(result.reason))
            result = self.planner.plan(pose, costmap, budget_ms=self.nav.retry_budget_ms)
            if isinstance(result, NoPath) and not has_blocking(result):
                # Still no cut reported: the corridor's lethal cells (their inflation closes the
                # gaps between them) are the blocking region.
                result = self.geometry.corridor_blocking(p, costmap) or result
        step.timings_ms["plan"] += (time.perf_counter() - t0) * 1e3
        if isinstance(result, Plan):
            self.sources[str(getattr(result, "source", "bitstar"))] += 1
        return result

    def _reusable(self, pose: Pose2, p: float, costmap: Costmap) -> str:
        """ "reuse" the plan (on it, valid, reaching ``reuse_ahead_m``, planned recently), "extend"
        it (valid but short or old: a short planner budget) or "plan"."""
        plan, nav = self.plan, self.nav
        if not nav.reuse_plan or plan is None or self.fresh:
            return "plan"
        xy = np.asarray(plan.xy, dtype=np.float64).reshape(-1, 2)
        pq = np.asarray(plan.pq, dtype=np.float64).reshape(-1, 2)
        if xy.shape[0] < 2 or pq.shape[0] != xy.shape[0]:
            return "plan"
        d = np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1])
        k = int(np.argmin(d))
        if d[k] > nav.reuse_offset_m or self.footprint.blocked(costmap, xy[k:]):
            return "plan"
        end_needed = min(p + nav.reuse_ahead_m, self.path.length - nav.goal_tolerance_m)
        if p - self._planned_at_p >= nav.replan_every_m or float(pq[-1, 0]) < end_needed:
            return "extend"
        return "reuse"


def default_tracker(cfg: PivotConfig) -> TrackerLike:
    """Pure pursuit with the robot's limits."""
    from pivot_nav.navigation.tracker import Tracker

    return Tracker(cfg.robot, cfg.navigation, cfg.navigation.tracker)


def default_costmapper(cfg: PivotConfig) -> CostmapFn:
    """The rolling local map (``terrain.LocalMap``: scans fused over odometry, the near field
    of ``navigation.near_memory_m`` kept); with ``geometry.accumulate_s = 0`` one scan at a time
    (``assess_geometry``; the navigator then keeps its near-field memory of lethal cells)."""
    from pivot_nav.terrain import LocalMap, assess_geometry

    geometry, robot = cfg.geometry, cfg.robot
    if geometry.accumulate_s > 0:
        return LocalMap(geometry, robot=robot, near_m=float(cfg.navigation.near_memory_m))

    def costmapper(scan: PointCloud, sensor_pose: Any) -> Costmap:
        return assess_geometry(scan, sensor_pose, geometry, robot=robot)

    return costmapper
