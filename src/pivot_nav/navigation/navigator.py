"""The two-level navigator of PIVOT (paper sections III-A, III-D, figure 2), never blocking on the VLM.

One call per new scan; :meth:`Navigator.tick` reads as the paper's figure::

    answers in      take in the answers that arrived (their regions revise the map from now on)
    NOMINAL         scan -> geometric costmap + remembered revisions -> C-BIT* -> tracker command;
                    look ahead: a region that would cut the corridor within query_ahead_m is
                    asked about now, while driving
    SEMANTIC        on NoPath each blocking region not assessed yet becomes one query's ROI
    WAITING         the answer the robot needs is in flight: hold (zero command), tick again
    INTERVENTION    no-go, a failed/late answer (never a clear), or a replan that still fails:
                    a human is asked; ``resume()`` after the takeover returns to NOMINAL

Assessor calls are asynchronous (``pivot_nav.semantic.AsyncAssessor``) and time comes from an
injected clock (:mod:`pivot_nav.navigation.clock`), so this module does not know whether it runs
on a robot or in the simulator. The geometry-only baseline is the same navigator with
``semantic=False``. Every transition, query and intervention is logged as a :class:`NavEvent`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.jsonable import json_default
from pivot_nav.navigation.clock import Clock, HoldPacer, WallClock
from pivot_nav.navigation.memory import SemanticMemory
from pivot_nav.navigation.nominal import (
    CostmapFn,
    NominalLevel,
    PlannerLike,
    TrackerLike,
    default_costmapper,
    default_tracker,
)
from pivot_nav.navigation.queries import QueryDesk
from pivot_nav.navigation.records import (
    AssessClass,
    AssessmentRecord,
    EventKind,
    InterventionReason,
    InterventionRequest,
    NavEvent,
    NavigationError,
    NavState,
    NavStep,
    Pose2,
    as_pose2,
)
from pivot_nav.navigation.revision import (
    FootprintCheck,
    NearFieldMemory,
    caution_ahead,
    plan_prefix,
    semantic_costmap,
)
from pivot_nav.navigation.roi import Blocked, PathLike, RoiGeometry
from pivot_nav.navigation.semantic_level import Scene, SemanticLevel
from pivot_nav.planning import Plan

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig

__all__ = ["Navigator"]


_AHEAD_ROUNDS = 3
"""Looking ahead, plan-and-ask rounds in one tick: cells that block behind a region in flight are
asked about at once (each round a new region, few in practice: the regions of one scan)."""


class Navigator:
    """The two-level PIVOT navigator (geometry-only when ``semantic`` is False).

    Args:
        path: the taught path (``TaughtPath``).
        cfg: the configuration tree (geometry, planner, semantic, navigation, robot sections).
        assessor: the semantic assessor, blocking (``Assessor``, run on a thread pool) or
            asynchronous (``AsyncAssessor``); required when semantic is on.
        planner: the local planner (default: C-BIT* along ``path``).
        tracker: the path tracker (default: pure pursuit).
        costmapper: scan and sensor pose to geometric costmap (default: the local map
            ``terrain.LocalMap``, or ``assess_geometry`` with accumulation off).
        semantic: overrides ``cfg.navigation.semantic``.
        clock: where time comes from (default: the wall clock); ``tick`` reads it.
        views_dir: directory for the five views of each query (with ``navigation.save_views``).
        on_event: called with every :class:`NavEvent` as it is logged.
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
        clock: Clock | None = None,
        views_dir: str | Path | None = None,
        on_event: Callable[[NavEvent], None] | None = None,
    ) -> None:
        self.path, self.cfg, self.nav = path, cfg, cfg.navigation
        self.semantic = self.nav.semantic if semantic is None else bool(semantic)
        if self.semantic and assessor is None:
            raise NavigationError(
                "the semantic level needs an assessor: pass assessor=make_assessor(name, cfg.semantic) "
                "or switch it off with navigation.semantic=false"
            )
        self.tracker: TrackerLike = tracker or default_tracker(cfg)
        self.costmapper: CostmapFn = costmapper or default_costmapper(cfg)
        self.clock: Clock = clock or WallClock()
        self.on_event = on_event
        self.geometry = RoiGeometry.from_config(path, cfg)
        lethal_unknown = cfg.planner.unknown_is_lethal
        self.footprint = FootprintCheck(self.geometry.inflation_m, unknown_is_lethal=lethal_unknown)
        self.nominal = NominalLevel(
            planner, path, cfg, geometry=self.geometry, footprint=self.footprint,
            log_retry=lambda why: self._log(self.t_s, EventKind.PLANNER_RETRY, reason=why),
        )  # fmt: skip
        self.memory = SemanticMemory(reuse_overlap=self.nav.reuse_overlap)
        self.desk: QueryDesk | None = None
        self.level: SemanticLevel | None = None
        if self.semantic:
            self.desk = QueryDesk.for_assessor(assessor, cfg, views_dir=views_dir)
            self.level = SemanticLevel(self.desk, self.memory, self.geometry, cfg, self._log)
        self.state = NavState.NOMINAL
        self.events: list[NavEvent] = []
        self.costmap: Costmap | None = None
        self.caution_mask: NDArray[np.bool_] | None = None
        self.pending_mask: NDArray[np.bool_] | None = None
        self.speed_limit: float | None = None
        self.p_m = self.t_s = self.held_s = 0.0
        self.pacer = HoldPacer(self.nav.hold_replan_s)
        # A local map that accumulates scans keeps its own near field (the memory is a case of it).
        accumulates = bool(getattr(self.costmapper, "accumulates", False))
        self.near = NearFieldMemory(0.0 if accumulates else self.nav.near_memory_m)
        self.waiting_for: tuple[str, ...] = ()

    # ------------------------------------------------------------------ public API
    @property
    def plan(self) -> Plan | None:
        """The plan being followed (None when there is none)."""
        return self.nominal.plan

    @property
    def planner(self) -> PlannerLike:
        """The planner."""
        return self.nominal.planner

    @property
    def queries(self) -> int:
        """Queries submitted so far."""
        return 0 if self.desk is None else self.desk.submitted

    def tick(self, scan: PointCloud, pose: Pose2, sensor_pose: Any, t_s: float | None = None) -> NavStep:
        """One navigator cycle on a new scan; returns within the tick's compute, never waiting on the VLM.

        Args:
            scan: LiDAR scan in its sensor frame.
            pose: robot pose (x, y, yaw) in odom.
            sensor_pose: LiDAR pose in odom (6-vector or 4x4) for the costmap.
            t_s: the time of the scan (s); default: the injected clock's now.

        Raises:
            NavigationError: called while an intervention is pending (call :meth:`resume`).
        """
        pose = as_pose2(pose)
        if self.state is NavState.INTERVENTION:
            raise NavigationError("an intervention is pending: call resume() after the takeover")
        t = self.clock.now() if t_s is None else float(t_s)
        if self.state is NavState.WAITING:
            self.held_s += max(0.0, t - self.t_s)
        self.t_s = t
        step = NavStep.start(self.state, self.costmap)
        step.queries = self.poll(t)  # answers in
        if self.state is NavState.WAITING and not step.queries and self.pacer.may_skip(pose, t):
            step.waiting_for = self.waiting_for  # held, nothing new: no need to plan again yet
            return step
        p = self.progress(pose)
        if self.state is NavState.DONE or p >= self.path.length - self.nav.goal_tolerance_m:
            self._goto(NavState.DONE, t, "route end reached")
            self.nominal.plan, step.state, step.done = None, NavState.DONE, True
            return step
        t0 = time.perf_counter()
        geometric = self.near.merge(self.costmapper(scan, sensor_pose), sensor_pose)
        step.timings_ms["costmap"] = (time.perf_counter() - t0) * 1e3
        self.memory.forget_out_of_view(geometric)
        if self.level is not None:
            self.level.at(pose)
        step.costmap, step.geometric = self._revised(geometric), geometric
        scene = Scene(scan, pose, sensor_pose, p, geometric, t)
        result = self.nominal.next(pose, p, step, keep=self.state is NavState.NOMINAL)  # NOMINAL
        if isinstance(result, Plan):
            if self.level is not None and self.nav.query_ahead_m > 0:
                self.level.look_ahead(self.nominal.planner, scene, step.costmap, step)
            return self._follow(step, pose, result, t)
        self.nominal.plan = None
        if self.level is None:
            return self._intervene(step, pose, p, result, InterventionReason.NO_PATH, [])
        return self._semantic(step, scene, result)  # SEMANTIC -> WAITING / NOMINAL / INTERVENTION

    def wants_scan(self, pose: Pose2, t_s: float) -> bool:
        """Whether a tick at ``t_s`` would look at its scan (a held, unmoved robot between
        planning ticks does not: a simulator may skip rendering one)."""
        held = self.state is NavState.WAITING and not self.answers_ready(t_s)
        return not (held and self.pacer.may_skip(as_pose2(pose), t_s))

    def poll(self, t_s: float) -> list[AssessmentRecord]:
        """Take in the answers that arrived by ``t_s`` (and log abandoned ones as ignored)."""
        return [] if self.level is None else self.level.take_in(t_s)

    def answers_ready(self, t_s: float) -> bool:
        """Whether an answer not taken in yet (or a deadline) is due at ``t_s``."""
        return self.desk is not None and self.desk.ready(t_s)

    def control(self, pose: Pose2) -> tuple[float, float]:
        """Velocity command following the current plan between scans (zero without one)."""
        if self.plan is None or self.state is not NavState.NOMINAL:
            return (0.0, 0.0)
        cmd = self.tracker.command(pose, self.plan, speed_limit=self.speed_limit)
        return (float(cmd.v), float(cmd.omega))

    def progress(self, pose: Pose2) -> float:
        """Progress along the taught path (m) of a pose, kept monotone-friendly via ``last_p``."""
        self.p_m = float(self.path.project(float(pose[0]), float(pose[1]), last_p=self.p_m)[0])
        return self.p_m

    def request_intervention(
        self, pose: Pose2, t_s: float, *, reason: InterventionReason | str, ahead_m: float = 2.0
    ) -> InterventionRequest:
        """Ask for a human outside a planning failure (stuck, collision); logged like any other."""
        why = InterventionReason.parse(reason)
        pose = as_pose2(pose)
        p = self.progress(pose)
        return self._request(InterventionRequest(float(t_s), pose, p, why, [], p + float(ahead_m)))

    def resume(
        self, pose: Pose2, t_s: float, *, why: str = "takeover ended", p_m: float | None = None
    ) -> None:
        """Return to NOMINAL after an operator takeover or a new waypoint (planner tree reset).

        ``p_m``: the progress along the taught path where the human handed back, when known (a
        long takeover leaves the last projection far behind).
        """
        if self.state is NavState.DONE:
            return
        if p_m is not None:
            self.p_m = max(0.0, float(p_m) - 1.0)
        self.progress(pose)
        self.nominal.reset()
        self.near.reset()
        forget = getattr(self.costmapper, "reset", None)
        if callable(forget):
            forget()  # no scan reached the map while the human drove: what it holds is stale
        if self.level is not None:
            self.level.end_event()  # a takeover ends the planning failure it was asked for
        self.poll(t_s)
        # Stoppers the human drove past (no cell ahead of the footprint's front) are behind the
        # robot: their margins must not close the start of its next plan.
        front = self.p_m + 0.5 * self.cfg.robot.length
        passed = [r.region_id for r in self.memory.stoppers() if self.geometry.behind(front, r.cells_xy)]
        for rid in passed:
            self.memory.remove(rid)
        self._log(t_s, EventKind.RESUME, pose=list(map(float, pose)), p_m=self.p_m, why=why, passed=passed)
        self._goto(NavState.NOMINAL, t_s, why)

    def close(self) -> None:
        """Cancel the queries in flight."""
        if self.desk is not None:
            self.desk.close()

    def events_jsonl(self) -> str:
        """The event log, one JSON object per line."""
        return "".join(json.dumps(e.to_dict(), default=json_default) + "\n" for e in self.events)

    # ------------------------------------------------------------------ the levels
    def _semantic(self, step: NavStep, scene: Scene, result: Blocked) -> NavStep:
        """No path: ask about each blocking region not assessed yet; hold while an answer is needed."""
        assert self.level is not None
        t = scene.t
        if self.state is not NavState.WAITING:
            self._goto(NavState.SEMANTIC, t, f"no path: {result.reason}")
        involved, changed = self.level.blocking(scene, result, step)
        ahead = self.nav.query_ahead_m > 0 and any(r.pending for r in involved)
        for _ in range(_AHEAD_ROUNDS if ahead else 1 if changed else 0):
            # Newly seen cells, or (looking ahead) regions in flight: plan again on the revised
            # map; looking ahead, what blocks behind a region in flight is asked about at once.
            step.costmap = self._revised(scene.geometric)
            replanned = self.nominal.run(
                scene.pose, scene.p, step, fresh=True, budget=self.nav.replan_budget_ms
            )
            if isinstance(replanned, Plan):
                return self._follow(step, scene.pose, replanned, t)
            ids = [r.region_id for r in involved]
            self._log(t, EventKind.REPLAN, ok=False, regions=ids, reason=replanned.reason)
            result = replanned
            if not ahead:
                break
            more = [r for r in self.level.blocking(scene, result, step)[0] if r not in involved]
            if not any(r.pending for r in more):
                break
            involved += more
        pending = tuple(r.region_id for r in involved if r.pending)
        stopped = any(r.failed or r.cls == AssessClass.NO_GO for r in involved)
        if pending and not (ahead and stopped):  # looking ahead, a no-go does not wait for the rest
            return self._hold(
                step, scene.pose, t, pending, f"waiting for the answer about {', '.join(pending)}"
            )
        if any(r.failed for r in involved):
            why = InterventionReason.ASSESSOR_FAILED
        elif any(r.cls == AssessClass.NO_GO for r in involved):
            why = InterventionReason.NO_GO
        else:
            # Every region is traversable by its answer and still no path: search once more, longer.
            retry = self.nominal.run(scene.pose, scene.p, step, fresh=True, budget=self.nav.retry_budget_ms)
            if isinstance(retry, Plan):
                return self._follow(step, scene.pose, retry, t)
            result = retry
            stoppers = self._stoppers(scene, result)
            involved += [r for r in stoppers if r not in involved]
            if any(r.failed for r in stoppers):
                why = InterventionReason.ASSESSOR_FAILED
            elif stoppers:
                why = InterventionReason.NO_GO
            else:
                waiting = tuple(r.region_id for r in self._in_flight_ahead(scene))
                if waiting:
                    # An answer still in flight about the corridor ahead may open the way: a
                    # human is asked once it is in (or its deadline has passed), not before.
                    why_hold = f"no path yet: waiting for the answer about {', '.join(waiting)}"
                    return self._hold(step, scene.pose, t, waiting, why_hold)
                looked, grew = self.level.last_look(scene, step)
                if grew:
                    # Cells along the corridor inherited an answer: the way may be open now.
                    step.costmap = self._revised(scene.geometric)
                    again = self.nominal.run(
                        scene.pose, scene.p, step, fresh=True, budget=self.nav.replan_budget_ms
                    )
                    if isinstance(again, Plan):
                        return self._follow(step, scene.pose, again, t)
                    result = again
                asked = tuple(r.region_id for r in looked if r.pending)
                if asked:
                    # What else closes the way has not been asked about (a door at the window's
                    # end, beyond the cut the search reported): ask before calling a human.
                    why_hold = f"no path yet: asking about {', '.join(asked)} in the corridor ahead"
                    return self._hold(step, scene.pose, t, asked, why_hold)
                why = InterventionReason.SEMANTIC_REPLAN_FAILED
        return self._intervene(step, scene.pose, scene.p, result, why, involved)

    def _in_flight_ahead(self, scene: Scene) -> list[AssessmentRecord]:
        """Regions whose answers are still in flight, lying in the corridor ahead (the window)."""
        return self._in_corridor(scene, [r for r in self.memory if r.pending])

    def _in_corridor(self, scene: Scene, records: list[AssessmentRecord]) -> list[AssessmentRecord]:
        """The ``records`` with a cell in the corridor ahead of the robot (the planning window)."""
        return [r for r in records if self.geometry.in_corridor(scene.p, r.cells_xy)]

    def _stoppers(self, scene: Scene, result: Blocked) -> list[AssessmentRecord]:
        """The remembered no-go (or failed) regions that explain a failed replan.

        Every region of the failure reads traversable, so what still closes the way is a region
        remembered as no-go: one holding a cell of the failure's cut, else one in the corridor
        ahead within the planning window. A door answered no-go while looking ahead closes the
        window end, but the search reports the cut it met first on the revised map (brush just
        revised), not the door; the door is still why the robot stops.
        """
        cut = self.memory.stoppers_in(scene.geometric, result.blocking_mask)
        if cut:
            return cut
        return self._in_corridor(scene, self.memory.stoppers())

    def _revised(self, geometric: Costmap) -> Costmap:
        """The remembered regions applied to ``geometric``; sets this map's caution mask (slow
        down) and pending mask (answers in flight, looking ahead: _follow holds short of them)."""
        out, self.caution_mask, self.pending_mask = semantic_costmap(
            geometric, self.memory.records, look_ahead=self.nav.query_ahead_m > 0,
            clear_cost_scale=self.nav.clear_cost_scale, caution_cost=self.nav.caution_cost,
            reexamine=self.semantic and self.nav.reexamine_cleared,
            reexamine_min_cells=self.nav.reexamine_min_cells,
            relook=None if self.level is None else self.level.relook,
            solid_guard=None if self.level is None else self.level.solid_guard,
        )  # fmt: skip
        return out

    def _hold(self, step: NavStep, pose: Pose2, t: float, pending: tuple[str, ...], why: str) -> NavStep:
        """WAITING: zero command while the answers about ``pending`` are in flight."""
        self._goto(NavState.WAITING, t, why)
        self.waiting_for = pending
        if step.costmap is not None:
            self.costmap = step.costmap  # what held ticks in between report (and a node publishes)
        self.pacer.mark(pose, t)
        step.state, step.waiting_for, step.v, step.omega = NavState.WAITING, pending, 0.0, 0.0
        return step

    def _follow(self, step: NavStep, pose: Pose2, plan: Plan, t: float) -> NavStep:
        if self.state in (NavState.SEMANTIC, NavState.WAITING):
            self._log(t, EventKind.REPLAN, ok=True, regions=[r.region_id for r in self.memory.answered()])
        if self.level is not None:
            self.level.end_event()
        if self.pending_mask is not None and step.costmap is not None:
            near = plan_prefix(plan.xy, self.nav.hold_distance_m, from_xy=pose[:2])
            if self.footprint.touches(step.costmap, near, self.pending_mask):
                # The plan reaches a region whose answer is not in yet: hold short of it.
                pending = tuple(r.region_id for r in self.memory if r.pending)
                self.nominal.plan, step.plan = None, None
                return self._hold(
                    step, pose, t, pending, f"holding before {', '.join(pending)} for its answer"
                )
        self.nominal.plan, self.costmap, self.speed_limit = plan, step.costmap, None
        if self.caution_mask is not None and step.costmap is not None:
            within = self.nav.caution_lookahead_m + self.nav.lookahead_m
            if caution_ahead(step.costmap, self.caution_mask, plan.xy, within_m=within, from_xy=pose[:2]):
                self.speed_limit = float(self.nav.caution_speed)
        if self.pending_mask is not None and step.costmap is not None and self.speed_limit is None:
            # An answer in flight slows the robot only near the cells it must clear: within the
            # hold distance plus the tracker's lookahead (what it commits to before it can stop).
            within = self.nav.hold_distance_m + self.nav.lookahead_m
            if caution_ahead(step.costmap, self.pending_mask, plan.xy, within_m=within, from_xy=pose[:2]):
                self.speed_limit = float(self.nav.caution_speed)
        self._goto(NavState.NOMINAL, t, "plan found")
        cmd = self.tracker.command(pose, plan, speed_limit=self.speed_limit)
        step.state, step.plan, step.speed_limit = self.state, plan, self.speed_limit
        step.v, step.omega = float(cmd.v), float(cmd.omega)
        return step

    def _intervene(
        self,
        step: NavStep,
        pose: Pose2,
        p: float,
        result: Blocked,
        why: InterventionReason,
        involved: list[AssessmentRecord],
    ) -> NavStep:
        # The regions assessed no-go (or whose assessment failed) stop the robot: the whole ROI,
        # not only the planner's fragments of it.
        nogo = [r.polygon for r in involved if r.cls == AssessClass.NO_GO]
        regions, end = self.geometry.blocked_extent(p, result, nogo, step.costmap)
        ids = tuple(r.region_id for r in involved)
        step.intervention = self._request(InterventionRequest(self.t_s, pose, p, why, regions, end, ids))
        step.state = self.state
        return step

    def _request(self, req: InterventionRequest) -> InterventionRequest:
        """INTERVENTION: no plan, the queries in flight abandoned, a human asked (and logged)."""
        self.nominal.plan = None
        self._goto(NavState.INTERVENTION, req.t_s, str(req.reason))
        if self.desk is not None:
            self.desk.abandon(self.memory)  # their answers, when they come, are ignored
        self._log(req.t_s, EventKind.INTERVENTION, **req.to_dict())
        return req

    # ------------------------------------------------------------------ logging
    def _log(self, t_s: float, kind: EventKind, /, **data: Any) -> None:
        ev = NavEvent(t_s=float(t_s), kind=kind, data=data)
        self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)

    def _goto(self, state: NavState, t_s: float, why: str) -> None:
        if state is not self.state:
            self._log(t_s, EventKind.TRANSITION, src=self.state.value, dst=state.value, why=why)
            self.state = state
