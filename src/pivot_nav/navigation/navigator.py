"""The two-level navigator of PIVOT (paper section III-A, III-D, figure fig:system-diagram).

One state machine, one call per new scan::

    NOMINAL       scan -> geometric costmap (+ remembered semantic revisions) -> C-BIT* update
                  -> tracker command; no VLM call while the planner succeeds.
    SEMANTIC      on NoPath the robot stops; each blocking region not assessed yet becomes the
                  ROI of one assessor query; tau = fuse(scores) revises the costmap inside the ROI
                  (clear: lethal off, cost = tau-derived; caution: lethal off, high cost, lower
                  speed; no-go: stays lethal); C-BIT* plans again on the revised map.
    INTERVENTION  the replan failed too, or the assessor failed (timeout, error, invalid answer:
                  no-go, never clear): a human is asked; ``resume()`` after the takeover (or a
                  new waypoint) returns to NOMINAL.

Assessments are kept in the odometry frame as sets of cells, so a region already assessed is
not asked again while it is in view: every new geometric costmap (from a new scan) gets the
remembered revisions whose regions fall inside it, and a new blocking region that overlaps a
remembered one reuses (and extends) that assessment. The geometry-only baseline is the same
navigator with ``NavigationConfig.semantic = False``. Every transition, query and intervention
is logged as a :class:`NavEvent`.
"""

from __future__ import annotations

import enum
import itertools
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.errors import PivotError
from pivot_nav.transforms import pose_to_matrix, to_frame2d

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig

__all__ = [
    "AssessmentRecord",
    "InterventionRequest",
    "NavEvent",
    "NavState",
    "NavStep",
    "NavigationError",
    "Navigator",
    "PlannerLike",
    "TrackerLike",
    "group_regions",
    "revise_costmap",
    "robot_frame_cloud",
]

Pose2 = tuple[float, float, float]
CostmapFn = Callable[[PointCloud, Any], Costmap]

SEVERITY = {"clear": 0, "caution": 1, "no-go": 2}


class NavigationError(PivotError, ValueError):
    """The navigator was given inconsistent inputs (pose shape, missing assessor, bad state)."""


class NavState(enum.StrEnum):
    """States of the two-level navigator."""

    NOMINAL = "nominal"
    SEMANTIC = "semantic"
    INTERVENTION = "intervention"
    DONE = "done"


# ----------------------------------------------------------------------------- collaborators
@runtime_checkable
class NoPathLike(Protocol):
    """What the navigator reads from the planner's ``NoPath``."""

    blocking_mask: NDArray[np.bool_]
    regions: list[NDArray[np.float64]]
    reason: str


class PlannerLike(Protocol):
    """The planner interface the navigator drives (``pivot_nav.planning.CBitStar``)."""

    def plan(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Any:
        """Plan from scratch; returns ``Plan`` or ``NoPath``."""

    def update(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Any:
        """Replan keeping the tree; returns ``Plan`` or ``NoPath``."""


class TrackerLike(Protocol):
    """The path tracker interface (``pivot_nav.navigation.tracker.Tracker``)."""

    def command(self, pose: Any, plan: Any, *, speed_limit: float | None = None) -> Any:
        """Velocity command ``(v, omega, done)`` following ``plan``."""


class PathLike(Protocol):
    """The taught-path interface (``pivot_nav.planning.TaughtPath``)."""

    @property
    def length(self) -> float:
        """Path length (m)."""

    def project(self, x: float, y: float, *, last_p: float | None = None) -> tuple[float, float]:
        """(p, q) of a point."""

    def to_pq(self, xy: Any, *, p_hint: float | None = None, window: float | None = None) -> Any:
        """(N, 2) curvilinear coordinates of points."""


@dataclass
class _Blocking:
    """A NoPath-shaped result the navigator builds from the corridor's lethal cells."""

    blocking_mask: NDArray[np.bool_]
    regions: list[NDArray[np.float64]]
    reason: str


# ----------------------------------------------------------------------------- records
@dataclass
class AssessmentRecord:
    """One remembered semantic assessment of a region, in the odometry frame.

    Attributes:
        region_id: stable name ("r1", "r2", ...).
        cls: "clear", "caution" or "no-go".
        tau: fused traversability score in [0, 1] (1.0 when the assessor failed).
        cells_xy: (K, 2) odom centres of the region's cells (dilated by the ROI margin).
        resolution: cell size of ``cells_xy`` (m).
        polygon: (M, 2) odom polygon of the ROI as first queried.
        scores: (power, vibration, slip) or None when the assessor failed.
        failed: the assessor failed; treated as no-go.
        error: the failure's type and message.
        latency_s: how long the robot waited for the answer (s).
        t_s: time of the query (s).
        model: model name of the answer; simulated: answer from a simulated assessor.
        reasoning: the assessor's reasoning text.
        views_dir: where the five views were saved, when they were.
    """

    region_id: str
    cls: str
    tau: float
    cells_xy: NDArray[np.float64]
    resolution: float
    polygon: NDArray[np.float64]
    scores: tuple[float, float, float] | None = None
    failed: bool = False
    error: str | None = None
    latency_s: float = 0.0
    t_s: float = 0.0
    model: str = ""
    simulated: bool = False
    reasoning: str = ""
    views_dir: str | None = None
    robot_pose: Pose2 = (0.0, 0.0, 0.0)
    reused: int = 0

    @property
    def centroid(self) -> tuple[float, float]:
        """Mean of the ROI polygon's vertices (odom, m)."""
        c = self.polygon.mean(axis=0)
        return (float(c[0]), float(c[1]))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no cell list)."""
        return {
            "region_id": self.region_id,
            "class": self.cls,
            "tau": self.tau,
            "scores": None
            if self.scores is None
            else {"power": self.scores[0], "vibration": self.scores[1], "slip": self.scores[2]},
            "failed": self.failed,
            "error": self.error,
            "latency_s": self.latency_s,
            "t_s": self.t_s,
            "model": self.model,
            "simulated": self.simulated,
            "reasoning": self.reasoning,
            "centroid": list(self.centroid),
            "polygon": self.polygon.tolist(),
            "robot_pose": list(self.robot_pose),
            "views_dir": self.views_dir,
            "reused": self.reused,
        }


@dataclass(frozen=True)
class InterventionRequest:
    """The navigator asks a human to take over.

    Attributes:
        t_s: time of the request (s).
        pose: robot pose (x, y, yaw) in odom.
        p_m: robot progress along the taught path (m).
        reason: "no-path" (geometry-only), "no-go", "assessor-failed" or "semantic-replan-failed".
        regions: blocking polygons (odom), nearest first.
        block_end_m: largest progress along the taught path covered by the blocking regions (m);
            the operator drives past it.
        region_ids: remembered assessments involved (empty for geometry-only).
    """

    t_s: float
    pose: Pose2
    p_m: float
    reason: str
    regions: list[NDArray[np.float64]]
    block_end_m: float
    region_ids: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "t_s": self.t_s,
            "pose": list(self.pose),
            "p_m": self.p_m,
            "reason": self.reason,
            "regions": [np.asarray(r).tolist() for r in self.regions],
            "block_end_m": self.block_end_m,
            "region_ids": list(self.region_ids),
        }


@dataclass(frozen=True)
class NavEvent:
    """One entry of the navigator's log: a transition, a query, an intervention or a resume."""

    t_s: float
    kind: str
    data: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"t_s": self.t_s, "kind": self.kind, **self.data}


@dataclass
class NavStep:
    """What one navigator tick decided.

    Attributes:
        state: state after the tick.
        v, omega: velocity command (m/s, rad/s); zero unless a plan is followed.
        plan: the plan followed (None when there is none).
        costmap: the (revised) costmap the planner saw last.
        geometric: the geometric costmap of the scan, before revisions.
        intervention: set when a human is asked.
        queries: assessments made in this tick (not reused ones).
        wait_s: time the robot stood still waiting for the assessor (s).
        timings_ms: wall time of each stage: costmap, plan, views, assessor.
        done: the route end is reached.
        speed_limit: speed limit applied (m/s), None when nominal.
        reused_plan: the previous plan was still valid and followed without a planner call.
    """

    state: NavState
    v: float
    omega: float
    plan: Any
    costmap: Costmap | None
    geometric: Costmap | None
    intervention: InterventionRequest | None = None
    queries: list[AssessmentRecord] = field(default_factory=list)
    wait_s: float = 0.0
    timings_ms: dict[str, float] = field(default_factory=dict)
    done: bool = False
    speed_limit: float | None = None
    reused_plan: bool = False


# ----------------------------------------------------------------------------- helpers
def robot_frame_cloud(scan: PointCloud, sensor_pose: Any, pose: Pose2, *, lidar_height: float) -> PointCloud:
    """Express a scan (sensor frame) in the gravity-aligned robot frame at ``pose``.

    Robot frame: x forward, y left, z up, origin on the ground under the robot, so that
    ``to_frame2d`` of odom points gives the robot-frame (x, y) exactly (as ``Query.roi_world``
    assumes). ``sensor_pose`` is the LiDAR pose in odom (6-vector or 4x4).
    """
    T = np.asarray(sensor_pose, dtype=np.float64)
    T = T if T.shape == (4, 4) else pose_to_matrix(T)
    x, y, yaw = (float(v) for v in pose)
    ground_z = float(T[2, 3]) - lidar_height
    c, s = np.cos(yaw), np.sin(yaw)
    Rz_inv = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    R = Rz_inv @ T[:3, :3]
    t = Rz_inv @ (T[:3, 3] - np.array([x, y, ground_z]))
    return scan.transformed(R, t, frame_id="base_link")


def _cells_of(costmap: Costmap, xy: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    i, j = costmap.world_to_cell(xy)
    inside = costmap.in_bounds(i, j)
    return i[inside], j[inside]


def _mask_of(costmap: Costmap, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
    mask = np.zeros(costmap.shape, dtype=bool)
    i, j = _cells_of(costmap, xy)
    mask[i, j] = True
    return mask


def _disk(radius_cells: float) -> NDArray[np.bool_]:
    r = int(np.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.asarray((xx**2 + yy**2) <= radius_cells**2 + 1e-9)


def revise_costmap(
    geometric: Costmap,
    records: Sequence[AssessmentRecord],
    *,
    clear_cost_scale: float = 1.0,
    caution_cost: float = 0.85,
) -> tuple[Costmap, NDArray[np.bool_]]:
    """Apply remembered assessments to a geometric costmap (semantic costmap of III-D).

    Inside each region: clear -> lethal off, cost ``clear_cost_scale * tau`` (never above the
    geometric cost of a non-lethal cell); caution -> lethal off, cost ``max(tau, caution_cost)``
    (never below the geometric cost); no-go -> the geometric lethal cells stay lethal even where
    a milder overlapping assessment would lift them. Unknown cells stay unknown.

    Returns:
        (revised costmap, caution mask of the grid).
    """
    out = geometric.copy()
    caution = np.zeros(geometric.shape, dtype=bool)
    ordered = sorted(records, key=lambda r: SEVERITY.get(r.cls, 2))
    nogo = np.zeros(geometric.shape, dtype=bool)
    touched = False
    for rec in ordered:
        mask = _mask_of(geometric, rec.cells_xy)
        if not mask.any():
            continue
        touched = True
        if rec.cls == "clear":
            c = np.float32(np.clip(clear_cost_scale * rec.tau, 0.0, 1.0))
            lethal_cells = mask & geometric.lethal
            soft = mask & ~geometric.lethal
            out.cost[lethal_cells] = c
            out.cost[soft] = np.minimum(out.cost[soft], c)
            out.lethal[mask] = False
            out.inscribed[mask] = False
            caution[mask] = False
        elif rec.cls == "caution":
            c = np.float32(np.clip(max(rec.tau, caution_cost), 0.0, 1.0))
            lethal_cells = mask & geometric.lethal
            soft = mask & ~geometric.lethal
            out.cost[lethal_cells] = c
            out.cost[soft] = np.maximum(out.cost[soft], c)
            out.lethal[mask] = False
            out.inscribed[mask] = False
            caution[mask] = True
        else:
            nogo |= mask
    if nogo.any():
        back = nogo & geometric.lethal
        out.lethal[back] = True
        out.cost[back] = np.float32(1.0)
        caution[nogo] = False
    if touched:
        out.meta["semantic_regions"] = len(records)
    return out, caution


# ----------------------------------------------------------------------------- navigator
class Navigator:
    """The two-level PIVOT navigator (geometry-only when ``cfg.navigation.semantic`` is False).

    Args:
        path: the taught path (``TaughtPath``).
        cfg: the configuration tree (geometry, planner, semantic, navigation, robot sections).
        assessor: the semantic assessor (``Assessor`` protocol); required when semantic is on.
        planner: a C-BIT* planner; default ``CBitStar(path, cfg.planner, robot=cfg.robot)``.
        tracker: the path tracker; default ``Tracker(cfg.robot, cfg.navigation)``.
        costmapper: ``f(scan, sensor_pose) -> Costmap``; default ``assess_geometry`` with
            ``cfg.geometry``.
        semantic: overrides ``cfg.navigation.semantic``.
        views_dir: directory for the five views of each query (with ``cfg.navigation.save_views``).
        on_event: called with every :class:`NavEvent` as it is logged (e.g. a bag recorder).
    """

    def __init__(
        self,
        path: PathLike,
        cfg: PivotConfig,
        *,
        assessor: Any | None = None,
        planner: PlannerLike | None = None,
        tracker: TrackerLike | None = None,
        costmapper: CostmapFn | None = None,
        semantic: bool | None = None,
        views_dir: str | Path | None = None,
        on_event: Callable[[NavEvent], None] | None = None,
    ) -> None:
        self.path = path
        self.cfg = cfg
        self.nav = cfg.navigation
        self.semantic = self.nav.semantic if semantic is None else bool(semantic)
        if self.semantic and assessor is None:
            raise NavigationError(
                "the semantic level needs an assessor: pass assessor=make_assessor(name, cfg.semantic) "
                "or switch it off with navigation.semantic=false"
            )
        self.assessor = assessor
        if planner is None:
            from pivot_nav.planning import CBitStar

            planner = CBitStar(path, cfg.planner, robot=cfg.robot)  # type: ignore[arg-type]
        if tracker is None:
            from pivot_nav.navigation.tracker import Tracker

            tracker = Tracker(cfg.robot, cfg.navigation)
        if costmapper is None:
            from pivot_nav.terrain import assess_geometry

            geometry, robot = cfg.geometry, cfg.robot

            def costmapper(scan: PointCloud, sensor_pose: Any) -> Costmap:
                return assess_geometry(scan, sensor_pose, geometry, robot=robot)

        self.planner: PlannerLike = planner
        self.tracker: TrackerLike = tracker
        self.costmapper: CostmapFn = costmapper
        self.views_dir = Path(views_dir) if views_dir is not None else None
        self.on_event = on_event
        self.state = NavState.NOMINAL
        self.memory: list[AssessmentRecord] = []
        self.events: list[NavEvent] = []
        self.plan: Any = None
        self.speed_limit: float | None = None
        self.caution_mask: NDArray[np.bool_] | None = None
        self.costmap: Costmap | None = None
        self.p_m = 0.0
        self.queries = 0
        self.planner_calls = 0
        self.t_s = 0.0
        self.plan_reuses = 0
        self._fresh = True
        self._planned_at_p = -np.inf
        pc = getattr(cfg, "planner", None)
        infl = getattr(pc, "inflation_radius", None)
        self._inflation = float(infl) if infl is not None else float(cfg.robot.inscribed_radius)
        self._unknown_lethal = bool(getattr(pc, "unknown_is_lethal", False))
        self._budget = float(getattr(pc, "budget_ms", np.inf))
        self._offsets: dict[float, tuple[NDArray[np.int64], NDArray[np.int64]]] = {}
        self._ids = itertools.count(1)
        w = cfg.semantic.weights
        self._weights: tuple[float, float, float] = (float(w[0]), float(w[1]), float(w[2]))

    # ------------------------------------------------------------------ logging
    def _log(self, t_s: float, kind: str, /, **data: Any) -> None:
        ev = NavEvent(t_s=float(t_s), kind=kind, data=data)
        self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)

    def _goto(self, state: NavState, t_s: float, why: str) -> None:
        if state is not self.state:
            self._log(t_s, "transition", src=self.state.value, dst=state.value, why=why)
            self.state = state

    def events_jsonl(self) -> str:
        """The event log, one JSON object per line."""
        return "".join(json.dumps(e.to_dict(), default=_json_default) + "\n" for e in self.events)

    # ------------------------------------------------------------------ public API
    def progress(self, pose: Pose2) -> float:
        """Progress along the taught path (m) of a pose, kept monotone-friendly via ``last_p``."""
        p, _ = self.path.project(float(pose[0]), float(pose[1]), last_p=self.p_m)
        self.p_m = float(p)
        return self.p_m

    def resume(self, pose: Pose2, t_s: float, *, why: str = "takeover ended") -> None:
        """Return to NOMINAL after an operator takeover or a new waypoint (planner tree reset)."""
        if self.state is NavState.DONE:
            return
        self.progress(pose)
        self.plan = None
        self._fresh = True
        self._log(t_s, "resume", pose=list(map(float, pose)), p_m=self.p_m, why=why)
        self._goto(NavState.NOMINAL, t_s, why)

    def request_intervention(
        self, pose: Pose2, t_s: float, *, reason: str, ahead_m: float = 2.0
    ) -> InterventionRequest:
        """Ask for a human outside a planning failure (e.g. the robot is stuck); logged like any other."""
        pose = _pose2(pose)
        p = self.progress(pose)
        self.plan = None
        self._goto(NavState.INTERVENTION, t_s, reason)
        req = InterventionRequest(
            t_s=float(t_s), pose=pose, p_m=p, reason=reason, regions=[], block_end_m=p + float(ahead_m)
        )
        self._log(t_s, "intervention", **req.to_dict())
        return req

    def control(self, pose: Pose2) -> tuple[float, float]:
        """Velocity command following the current plan between scans (zero without one)."""
        if self.plan is None or self.state is not NavState.NOMINAL:
            return (0.0, 0.0)
        cmd = self.tracker.command(pose, self.plan, speed_limit=self.speed_limit)
        return (float(cmd.v), float(cmd.omega))

    def tick(self, scan: PointCloud, pose: Pose2, sensor_pose: Any, t_s: float) -> NavStep:
        """One navigator cycle on a new scan.

        Args:
            scan: LiDAR scan in its sensor frame.
            pose: robot pose (x, y, yaw) in odom (the navigator's estimate).
            sensor_pose: LiDAR pose in odom (6-vector or 4x4) for the costmap.
            t_s: current time (s), for the log.

        Returns:
            the :class:`NavStep`; when ``intervention`` is set the caller hands control to a
            human and calls :meth:`resume` afterwards.

        Raises:
            NavigationError: called while an intervention is pending.
        """
        pose = _pose2(pose)
        if self.state is NavState.INTERVENTION:
            raise NavigationError("an intervention is pending: call resume() after the takeover")
        self.t_s = float(t_s)
        timings = {"costmap": 0.0, "plan": 0.0, "views": 0.0, "assessor": 0.0}
        p = self.progress(pose)
        if self.state is NavState.DONE or p >= self.path.length - self.nav.goal_tolerance_m:
            self._goto(NavState.DONE, t_s, "route end reached")
            self.plan = None
            return NavStep(NavState.DONE, 0.0, 0.0, None, self.costmap, None, timings_ms=timings, done=True)
        t0 = time.perf_counter()
        geometric = self.costmapper(scan, sensor_pose)
        timings["costmap"] = (time.perf_counter() - t0) * 1e3
        self._forget_out_of_view(geometric)
        costmap = self._revised(geometric)
        step = NavStep(self.state, 0.0, 0.0, None, costmap, geometric, timings_ms=timings)
        t0 = time.perf_counter()
        reuse = self._reusable(pose, p, costmap)
        timings["plan"] += (time.perf_counter() - t0) * 1e3
        if reuse == "reuse":
            self.plan_reuses += 1
            step.reused_plan = True
            return self._follow(step, pose, self.plan, t_s)
        # A plan that is still valid is only extended: a short budget does.
        budget = min(self.nav.extend_budget_ms, self._budget) if reuse == "extend" else None
        result = self._run_planner(pose, costmap, fresh=self._fresh, timings=timings, budget=budget)
        self._fresh = False
        if not isinstance(result, NoPathLike):
            return self._follow(step, pose, result, t_s)
        self.plan = None
        if not self.semantic:
            self._goto(NavState.INTERVENTION, t_s, "no path (geometry-only)")
            return self._intervene(step, pose, p, result, "no-path", (), t_s)
        return self._semantic(step, scan, pose, sensor_pose, geometric, result, t_s)

    # ------------------------------------------------------------------ internals
    def _run_planner(
        self,
        pose: Pose2,
        costmap: Costmap,
        *,
        fresh: bool,
        timings: dict[str, float],
        budget: float | None = None,
    ) -> Any:
        t0 = time.perf_counter()
        self.planner_calls += 1
        self._planned_at_p = self.p_m
        if fresh:
            result = self.planner.plan(pose, costmap, budget_ms=budget)
        else:
            result = self.planner.update(pose, costmap, budget_ms=budget)
        if isinstance(result, NoPathLike) and not _has_blocking(result):
            # Nothing cuts the corridor: the search ran out of time, so search again, longer.
            # (The planner reports blocking cells with every corridor cut; this is defensive.)
            self._log(self.t_s, "planner-retry", reason=str(result.reason))
            result = self.planner.plan(pose, costmap, budget_ms=self.nav.retry_budget_ms)
            if isinstance(result, NoPathLike) and not _has_blocking(result):
                # Still no path and no cut reported: the lethal cells of the corridor ahead
                # (with the footprint they close the gaps between them) are the blocking region.
                result = self._corridor_blocking(pose, costmap, result)
        timings["plan"] += (time.perf_counter() - t0) * 1e3
        return result

    def _reusable(self, pose: Pose2, p: float, costmap: Costmap) -> str:
        """Whether the current plan can be followed on ``costmap`` without asking the planner.

        "reuse" when reuse is on, the robot is on the plan (within ``reuse_offset_m``), the
        robot has advanced less than ``replan_every_m`` since the last planner call, the plan
        still reaches ``reuse_ahead_m`` ahead (or the route end) and no lethal cell of the new
        costmap lies within the planner's footprint inflation of its remaining points;
        "extend" when only the distance or the reach fails (the plan is still safe to follow,
        the planner just extends it); "plan" otherwise.
        """
        plan = self.plan
        nav = self.nav
        if not nav.reuse_plan or plan is None or self._fresh or self.state is not NavState.NOMINAL:
            return "plan"
        xy = np.asarray(plan.xy, dtype=np.float64).reshape(-1, 2)
        pq = np.asarray(getattr(plan, "pq", np.zeros((0, 2))), dtype=np.float64).reshape(-1, 2)
        if xy.shape[0] < 2 or pq.shape[0] != xy.shape[0]:
            return "plan"
        d = np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1])
        k = int(np.argmin(d))
        if d[k] > nav.reuse_offset_m or self._plan_blocked(costmap, xy[k:]):
            return "plan"
        end_needed = min(p + nav.reuse_ahead_m, self.path.length - nav.goal_tolerance_m)
        if p - self._planned_at_p >= nav.replan_every_m or float(pq[-1, 0]) < end_needed:
            return "extend"
        return "reuse"

    def _plan_blocked(self, costmap: Costmap, xy: NDArray[np.float64]) -> bool:
        """Any point of ``xy`` within the footprint inflation of a lethal (or lethal-unknown) cell."""
        res = float(costmap.resolution)
        if res not in self._offsets:
            disk = _disk(self._inflation / res)
            r = disk.shape[0] // 2
            di, dj = np.nonzero(disk)
            self._offsets[res] = (di - r, dj - r)
        di, dj = self._offsets[res]
        i, j = costmap.world_to_cell(xy)
        inside = costmap.in_bounds(i, j)
        if not inside.all() and self._unknown_lethal:
            return True  # outside the map counts as unknown, as for the planner
        i, j = i[inside], j[inside]
        ii = i[:, None] + di[None, :]
        jj = j[:, None] + dj[None, :]
        h, w = costmap.shape
        ok = (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w)
        blocked = costmap.lethal | costmap.unknown if self._unknown_lethal else costmap.lethal
        return bool(blocked[ii[ok], jj[ok]].any())

    def _rois(self, pose: Pose2, geometric: Costmap, result: Any) -> list[NDArray[np.float64]]:
        """Regions of interest of a NoPath: its fragments with the corridor's lethal cells near them.

        The planner reports the cells that cut the corridor; the obstacle they belong to (a
        grass patch seen deeper as the robot comes closer) is the lethal cells of the corridor
        within ``roi_cluster_m`` of them, so the whole visible patch is one ROI and one query.
        """
        own = list(result.regions)
        extra = self._corridor_blocking(pose, geometric, None)
        more = list(extra.regions) if extra is not None else []
        groups = group_regions([*own, *more], gap_m=self.nav.roi_cluster_m, pad=0.0, members=True)
        rois = [poly for poly, idx in groups if any(k < len(own) for k in idx)]
        return [self._on_path(pose, geometric, poly, result) for poly in rois]

    def _on_path(self, pose: Pose2, costmap: Costmap, poly: NDArray[np.float64], result: Any) -> Any:
        """The part of a region where the robot is expected to traverse next (paper III-B).

        The ROI shown to the VLM is cut to the lethal cells within ``roi_strip_m`` of the taught
        path, so the walls of a narrow passage do not stand in for the hedge growing in it.
        A region with no cell on the path is kept whole.
        """
        mask = self._region_cells(costmap, poly, np.asarray(result.blocking_mask, dtype=bool))
        mask &= costmap.lethal & ~costmap.inscribed
        i, j = np.nonzero(mask)
        if i.size == 0:
            return poly
        xy = costmap.cell_to_world(i, j)
        p0 = self.progress(pose)
        pq = np.asarray(self.path.to_pq(xy, p_hint=p0, window=self.cfg.planner.window_length + 5.0))
        on = np.abs(pq.reshape(-1, 2)[:, 1]) <= self.nav.roi_strip_m
        if not on.any():
            return poly
        h = 0.5 * costmap.resolution
        corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        pts = (xy[on][:, None, :] + corners[None, :, :]).reshape(-1, 2)
        return _hull(pts)

    def _corridor_blocking(self, pose: Pose2, costmap: Costmap, result: Any) -> Any:
        """The corridor's lethal cells as a NoPath-shaped result (``result`` when there are none)."""
        lethal = costmap.lethal & ~costmap.inscribed
        i, j = np.nonzero(lethal)
        if i.size == 0:
            return result
        xy = costmap.cell_to_world(i, j)
        p0 = self.progress(pose)
        pq = np.asarray(self.path.to_pq(xy, p_hint=p0, window=self.cfg.planner.window_length + 5.0))
        pq = pq.reshape(-1, 2)
        # Cells within the footprint inflation of the corridor close it too: beside it and just
        # beyond the window end (they can block the whole end segment).
        margin = self._inflation
        keep = (
            (pq[:, 0] >= p0)
            & (pq[:, 0] <= p0 + self.cfg.planner.window_length + margin)
            & (np.abs(pq[:, 1]) <= self.cfg.planner.q_max + margin)
        )
        if not keep.any():
            return result
        mask = np.zeros(costmap.shape, dtype=bool)
        mask[i[keep], j[keep]] = True
        h = 0.5 * costmap.resolution
        corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        cells = xy[keep]
        order = np.argsort(pq[keep, 0])
        regions = [c + corners for c in cells[order]]
        reason = "corridor lethal cells" if result is None else f"{result.reason}; corridor lethal cells"
        return _Blocking(blocking_mask=mask, regions=regions, reason=reason)

    def _revised(self, geometric: Costmap) -> Costmap:
        if not self.memory:
            self.caution_mask = None
            return geometric
        out, caution = revise_costmap(
            geometric,
            self.memory,
            clear_cost_scale=self.nav.clear_cost_scale,
            caution_cost=self.nav.caution_cost,
        )
        self.caution_mask = caution if caution.any() else None
        return out

    def _forget_out_of_view(self, costmap: Costmap) -> None:
        # "Not asked again while in view": an assessment lives as long as its region is on the map.
        keep = []
        for rec in self.memory:
            i, _ = _cells_of(costmap, rec.cells_xy)
            if i.size:
                keep.append(rec)
        self.memory = keep

    def _follow(self, step: NavStep, pose: Pose2, plan: Any, t_s: float) -> NavStep:
        self.plan = plan
        self.costmap = step.costmap
        self.speed_limit = self._caution_limit(step.costmap, plan)
        self._goto(NavState.NOMINAL, t_s, "plan found")
        cmd = self.tracker.command(pose, plan, speed_limit=self.speed_limit)
        step.state = self.state
        step.plan = plan
        step.v, step.omega = float(cmd.v), float(cmd.omega)
        step.speed_limit = self.speed_limit
        return step

    def _caution_limit(self, costmap: Costmap | None, plan: Any) -> float | None:
        if self.caution_mask is None or costmap is None:
            return None
        xy = np.asarray(plan.xy, dtype=np.float64).reshape(-1, 2)
        if xy.shape[0] == 0:
            return None
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        near = xy[s <= self.nav.caution_lookahead_m + self.nav.lookahead_m]
        i, j = _cells_of(costmap, near)
        if i.size and bool(self.caution_mask[i, j].any()):
            return float(self.nav.caution_speed)
        return None

    def _region_cells(
        self, costmap: Costmap, polygon: NDArray[np.float64], blocking: NDArray[np.bool_]
    ) -> Any:
        mask = costmap.polygon_mask(polygon)
        if blocking.shape == costmap.shape:
            # Blocking cells inside the polygon's bounding box belong to it even if the hull is thin.
            X, Y = costmap.cell_centers()
            lo, hi = polygon.min(axis=0) - costmap.resolution, polygon.max(axis=0) + costmap.resolution
            box = (lo[0] <= X) & (hi[0] >= X) & (lo[1] <= Y) & (hi[1] >= Y)
            mask |= blocking & box
        if not mask.any():
            i, j = costmap.world_to_cell(polygon)
            ok = costmap.in_bounds(i, j)
            mask[i[ok], j[ok]] = True
        return mask

    def _match(self, costmap: Costmap, region_mask: NDArray[np.bool_]) -> AssessmentRecord | None:
        n = int(region_mask.sum())
        best, best_frac = None, 0.0
        for rec in self.memory:
            frac = float((region_mask & _mask_of(costmap, rec.cells_xy)).sum()) / max(n, 1)
            if frac > best_frac:
                best, best_frac = rec, frac
        return best if best is not None and best_frac >= self.nav.reuse_overlap else None

    def _dilated_xy(self, costmap: Costmap, mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        r = self.nav.roi_margin_m / costmap.resolution
        grown = ndimage.binary_dilation(mask, structure=_disk(r)) if r >= 1.0 else mask
        i, j = np.nonzero(grown)
        return costmap.cell_to_world(i, j)

    def _semantic(
        self,
        step: NavStep,
        scan: PointCloud,
        pose: Pose2,
        sensor_pose: Any,
        geometric: Costmap,
        result: Any,
        t_s: float,
    ) -> NavStep:
        self._goto(NavState.SEMANTIC, t_s, f"no path: {result.reason}")
        involved: list[str] = []
        queries_left = self.nav.max_queries_per_event
        failed_any = False
        cloud_r: PointCloud | None = None
        budget = self.nav.replan_budget_ms
        for _ in range(self.nav.max_queries_per_event + 3):
            changed = False
            for poly in self._rois(pose, geometric, result):
                mask = self._region_cells(geometric, poly, np.asarray(result.blocking_mask, dtype=bool))
                rec = self._match(geometric, mask)
                if rec is not None:
                    # Reuse: extend the remembered region by what is newly seen of it.
                    new_xy = self._dilated_xy(geometric, mask & ~_mask_of(geometric, rec.cells_xy))
                    if new_xy.size:
                        rec.cells_xy = np.unique(np.concatenate([rec.cells_xy, new_xy]), axis=0)
                        changed = changed or rec.cls != "no-go"
                    rec.reused += 1
                    if rec.region_id not in involved:
                        involved.append(rec.region_id)
                    self._log(t_s, "reuse", region_id=rec.region_id, cls=rec.cls, tau=rec.tau)
                    continue
                if queries_left <= 0:
                    continue
                queries_left -= 1
                if cloud_r is None:
                    cloud_r = robot_frame_cloud(
                        scan, sensor_pose, pose, lidar_height=self.cfg.robot.lidar_height
                    )
                rec = self._query(cloud_r, pose, poly, geometric, mask, t_s, step)
                failed_any = failed_any or rec.failed
                involved.append(rec.region_id)
                changed = changed or rec.cls != "no-go"
            if not changed:
                break
            costmap = self._revised(geometric)
            step.costmap = costmap
            result = self._run_planner(pose, costmap, fresh=True, timings=step.timings_ms, budget=budget)
            if not isinstance(result, NoPathLike):
                self._log(t_s, "replan", ok=True, regions=list(involved))
                return self._follow(step, pose, result, t_s)
            self._log(t_s, "replan", ok=False, regions=list(involved), reason=result.reason)
        reasons = {r.region_id: r for r in self.memory if r.region_id in involved}
        if failed_any or any(r.failed for r in reasons.values()):
            why = "assessor-failed"
        elif any(r.cls == "no-go" for r in reasons.values()):
            why = "no-go"
        else:
            why = "semantic-replan-failed"
        self._goto(NavState.INTERVENTION, t_s, why)
        return self._intervene(step, pose, self.p_m, result, why, tuple(involved), t_s)

    def _query(
        self,
        cloud_r: PointCloud,
        pose: Pose2,
        poly_world: NDArray[np.float64],
        geometric: Costmap,
        mask: NDArray[np.bool_],
        t_s: float,
        step: NavStep,
    ) -> AssessmentRecord:
        from pivot_nav.semantic import AssessorTimeout, Query, classify, fuse

        region_id = f"r{next(self._ids)}"
        roi_r = to_frame2d(poly_world, pose)
        query = Query(cloud=cloud_r, roi_polygon=roi_r, roi_mask=None, pose=pose, region_id=region_id)
        views_dir = None
        if self.nav.save_views and self.views_dir is not None:
            from pivot_nav.semantic import render_views

            t0 = time.perf_counter()
            views = render_views(query, self.cfg.semantic)
            views_dir = self.views_dir / region_id
            views.save(views_dir)
            step.timings_ms["views"] += (time.perf_counter() - t0) * 1e3
        self.queries += 1
        t0 = time.perf_counter()
        scores: tuple[float, float, float] | None = None
        error: str | None = None
        assessor = self.assessor
        if assessor is None:
            raise NavigationError("semantic query without an assessor")
        model, simulated, reasoning = "", bool(assessor.simulated), ""
        try:
            answer = assessor.assess(query)
            wall = time.perf_counter() - t0
            scores = (float(answer.power), float(answer.vibration), float(answer.slip))
            if not all(np.isfinite(v) and 0.0 <= v <= 1.0 for v in scores):
                raise NavigationError(f"assessor returned scores outside [0, 1]: {scores}")
            tau = float(fuse(answer, weights=self._weights))
            if not (np.isfinite(tau) and 0.0 <= tau <= 1.0):
                raise NavigationError(f"fused score tau={tau} is outside [0, 1]")
            cls = str(classify(tau, self.cfg.semantic))
            if cls not in SEVERITY:
                raise NavigationError(f"classify returned {cls!r}; accepted: {sorted(SEVERITY)}")
            latency = float(answer.latency_s) if simulated else max(float(answer.latency_s), wall)
            model, reasoning = str(answer.model), str(answer.reasoning)
            failed = False
        except Exception as exc:  # any assessor failure is a no-go, never a clear (III-D, safety)
            wall = time.perf_counter() - t0
            error = f"{type(exc).__name__}: {exc}"
            tau, cls, failed = 1.0, "no-go", True
            # A simulated timeout returns at once; the robot really would have waited timeout_s.
            timeout = isinstance(exc, AssessorTimeout | TimeoutError)
            latency = float(self.cfg.semantic.timeout_s) if (timeout and simulated) else wall
            scores = None
        step.timings_ms["assessor"] += wall * 1e3
        step.wait_s += latency
        rec = AssessmentRecord(
            region_id=region_id,
            cls=cls,
            tau=tau,
            cells_xy=self._dilated_xy(geometric, mask),
            resolution=geometric.resolution,
            polygon=np.asarray(poly_world, dtype=np.float64),
            scores=scores,
            failed=failed,
            error=error,
            latency_s=latency,
            t_s=t_s,
            model=model,
            simulated=simulated,
            reasoning=reasoning,
            views_dir=None if views_dir is None else str(views_dir),
            robot_pose=pose,
        )
        self.memory.append(rec)
        step.queries.append(rec)
        self._log(t_s, "query", **rec.to_dict())
        return rec

    def _intervene(
        self,
        step: NavStep,
        pose: Pose2,
        p: float,
        result: Any,
        reason: str,
        region_ids: tuple[str, ...],
        t_s: float,
    ) -> NavStep:
        regions = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in result.regions]
        # The regions assessed no-go (or whose assessment failed) are what stops the robot: the
        # whole ROI, not only the planner's fragments of it (which may be a corner of it).
        regions += [
            np.asarray(rec.polygon, dtype=np.float64).reshape(-1, 2)
            for rec in self.memory
            if rec.region_id in region_ids and (rec.cls == "no-go" or rec.failed)
        ]
        block_end = p
        pts = [r for r in regions if r.shape[0]]
        if pts:
            pq = np.asarray(self.path.to_pq(np.concatenate(pts), p_hint=p), dtype=np.float64).reshape(-1, 2)
            block_end = max(p, float(pq[:, 0].max()))
        else:
            blocking = np.asarray(result.blocking_mask, dtype=bool)
            if step.costmap is not None and blocking.shape == step.costmap.shape and blocking.any():
                i, j = np.nonzero(blocking)
                pq = np.asarray(self.path.to_pq(step.costmap.cell_to_world(i, j), p_hint=p), dtype=np.float64)
                block_end = max(p, float(pq.reshape(-1, 2)[:, 0].max()))
        req = InterventionRequest(
            t_s=t_s,
            pose=pose,
            p_m=p,
            reason=reason,
            regions=regions,
            block_end_m=block_end,
            region_ids=region_ids,
        )
        self._log(t_s, "intervention", **req.to_dict())
        step.intervention = req
        step.state = self.state
        return step


def group_regions(regions: Sequence[Any], *, gap_m: float, pad: float, members: bool = False) -> list[Any]:
    """Merge the planner's blocking fragments into regions of interest.

    A cut through sparse returns (vegetation) comes back as many small fragments; fragments whose
    bounding boxes are closer than ``gap_m`` form one ROI, the convex hull of their vertices
    grown by ``pad / 2``. Order: the cluster of the first (nearest) fragment first. With
    ``members`` each item is ``(polygon, indices of the fragments in it)``.
    """
    pairs = [(k, _as_roi_polygon(r, max(pad, 0.05))) for k, r in enumerate(regions)]
    index = [k for k, q in pairs if q is not None]
    polys = [q for _, q in pairs if q is not None]
    if not polys:
        return []
    lo = np.array([p.min(axis=0) for p in polys])
    hi = np.array([p.max(axis=0) for p in polys])
    n = len(polys)
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    gap = np.maximum(0.0, np.maximum(lo[:, None, :] - hi[None, :, :], lo[None, :, :] - hi[:, None, :]))
    close = np.hypot(gap[..., 0], gap[..., 1]) <= gap_m
    for a, b in zip(*np.nonzero(np.triu(close, 1)), strict=True):
        ra, rb = find(int(a)), find(int(b))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for k in range(n):
        groups.setdefault(find(k), []).append(k)
    out = []
    h = 0.5 * pad
    corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    for group in groups.values():
        pts = np.concatenate([polys[k] for k in group])
        pts = (pts[:, None, :] + corners[None, :, :]).reshape(-1, 2)
        hull = _hull(pts)
        out.append((hull, [index[k] for k in group]) if members else hull)
    return out


def _hull(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(pts)
    except QhullError:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return np.asarray(pts[hull.vertices], dtype=np.float64)


def _as_roi_polygon(poly: Any, resolution: float) -> NDArray[np.float64] | None:
    """A query-ready polygon (>= 3 vertices with area); a degenerate one becomes its padded box."""
    pts = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] == 0:
        return None
    if pts.shape[0] >= 3:
        x, y = pts[:, 0], pts[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
        if area > 1e-9:
            return pts
    lo = pts.min(axis=0) - 0.5 * resolution
    hi = pts.max(axis=0) + 0.5 * resolution
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def _has_blocking(result: Any) -> bool:
    return bool(len(result.regions)) or bool(np.asarray(result.blocking_mask).any())


def _pose2(pose: Any) -> Pose2:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape[0] < 3 or not np.isfinite(p[:3]).all():
        raise NavigationError(f"pose must be finite (x, y, yaw), got {pose!r}")
    return (float(p[0]), float(p[1]), float(p[2]))


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, enum.Enum):
        return o.value
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
