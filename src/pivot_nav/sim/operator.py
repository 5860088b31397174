"""The human operator of the closed-loop experiment (paper section IV-C).

On an intervention request the operator takes over after a reaction time and drives along the
taught path until the robot's own nominal planner can plan again from its current scan (the
check the trial passes as ``can_plan``: a scan, the geometric costmap and a fresh C-BIT* plan,
see :func:`geometric_check`; with ``sim.operator.hand_back: navigator``, the default,
:class:`NavigatorCheck` asks the robot's whole navigator where that fails, so a PIVOT robot that
would go on by asking the VLM is handed back), then hands back: once past what the robot
reported blocked, every ``check_every_m`` metres the robot is asked, and ``handback_successes``
consecutive successes (footprint clear of obstacles) after at least ``min_advance_m`` end the
takeover. A takeover through a long stretch of tall grass is therefore one long intervention.
Without a check the operator drives past the ground-truth obstacle (:meth:`Operator.obstacle_end`).

Each takeover records the manual distance and whether it was necessary: a true positive when the
strip the robot sweeps along the path holds really non-traversable terrain (ground truth from
the scenario), a false positive when the robot could have driven through.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from pivot_nav.sim.evaluation import InterventionRecord

__all__ = ["GeometricCheck", "NavigatorCheck", "Operator", "OperatorEnv", "Takeover", "geometric_check"]


class OperatorEnv(Protocol):
    """What the operator needs from the simulator environment."""

    @property
    def time_s(self) -> float:
        """Simulation time (s)."""

    @property
    def pose(self) -> tuple[float, float, float]:
        """Estimated robot pose (x, y, yaw) in odom."""


@dataclass(frozen=True)
class Takeover:
    """What one takeover did: the record for the metrics plus the track of the manual drive."""

    record: InterventionRecord
    t_end_s: float
    p_end_m: float


@dataclass
class Operator:
    """Takes over on request and drives past the blockage.

    Args:
        scenario: ground truth (``is_traversable_region``).
        path: the taught path (``TaughtPath``).
        clearance_m: how far past the blocking region's far edge the operator hands back (m).
        min_advance_m: the operator always drives at least this far (m).
        speed: manual driving speed (m/s).
        reaction_s: time from the request until the operator drives (s).
        corridor_m: half-width of the drive's corridor: the part of a ground-truth obstacle
            within it must be behind the robot at the handover (m).
        lookahead_m: only obstacles starting within this distance ahead count; their extent is
            searched up to 1.5 times as far (m).
        swept_half_width_m: half-width of the strip along the taught path the robot sweeps
            (half the Warthog's 1.38 m plus a margin); the ground truth of a blockage is asked
            there, so walls beside a narrow passage do not make a hedge in it a true positive.
        extent_tolerance_m: the navigator's regions are made of costmap cells, so what one
            outlines may lie up to a cell beyond its edge (a door's face at the far edge of the
            ROI that named it); the strip asked reaches this far past each end (m).
    """

    scenario: Any
    path: Any
    clearance_m: float = 3.0
    min_advance_m: float = 3.0
    speed: float = 0.8
    reaction_s: float = 15.0
    corridor_m: float = 2.5
    lookahead_m: float = 25.0
    swept_half_width_m: float = 0.8
    check_every_m: float = 1.0
    handback_successes: int = 2
    past_block_m: float = 1.0
    extent_tolerance_m: float = 0.2

    @classmethod
    def from_config(cls, scenario: Any, path: Any, cfg: Any) -> Operator:
        """The operator of ``cfg.sim.operator`` (a ``PivotConfig``) on ``scenario`` and ``path``."""
        oc = cfg.sim.operator
        return cls(
            scenario,
            path,
            min_advance_m=float(oc.min_advance_m),
            speed=float(oc.speed),
            reaction_s=float(oc.reaction_s),
            swept_half_width_m=float(oc.swept_half_width_m),
            check_every_m=float(oc.check_every_m),
            handback_successes=int(oc.handback_successes),
            past_block_m=float(oc.past_block_m),
            extent_tolerance_m=float(cfg.geometry.resolution),
        )

    def necessary(self, regions: list[NDArray[np.float64]], *, p_m: float, block_end_m: float) -> bool:
        """Ground truth: was the blocked terrain really non-traversable (a true positive)?

        The question is whether the robot could have driven on along the taught path: for each
        blocking polygon, the strip the robot sweeps along the path (``swept_half_width_m``)
        over the polygon's extent in p (plus ``extent_tolerance_m`` at each end) is asked.
        Without polygons the strip ahead of the robot up to the blocking end is asked.
        """
        polys = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in regions]
        polys = [r for r in polys if r.shape[0] >= 3]
        half = self.swept_half_width_m
        if not polys:
            strips = [self._corridor(p_m, max(block_end_m, p_m + 1.0), half)]
        else:
            hint, window = p_m + 0.5 * self.lookahead_m, self.lookahead_m
            strips = []
            for poly in polys:
                pq = np.asarray(self.path.to_pq(poly, p_hint=hint, window=window), dtype=np.float64)
                tol = self.extent_tolerance_m
                p0 = max(float(pq[:, 0].min()) - tol, p_m - 1.0)
                p1 = max(float(pq[:, 0].max()) + tol, p0 + 0.2)  # at least one world cell long
                strips.append(self._corridor(p0, p1, half))
        return any(not bool(self.scenario.is_traversable_region(strip)) for strip in strips)

    def _corridor(self, p0: float, p1: float, half_width: float) -> NDArray[np.float64]:
        ps = np.linspace(p0, p1, 8)
        left = self.path.to_xy(ps, half_width)
        right = self.path.to_xy(ps[::-1], -half_width)
        return np.asarray(np.concatenate([left, right]), dtype=np.float64)

    def obstacle_end(self, regions: list[NDArray[np.float64]], *, p_m: float, block_end_m: float) -> float:
        """Far end (m along the path) of the blocked stretch as the operator sees it.

        The navigator only reports what its scan showed of the blockage; the operator sees
        all of it: every ground-truth obstacle of the scenario (not ground patches such as
        gravel or mud) that overlaps a blocking region (or, without regions, the corridor up
        to ``block_end_m``) is driven past, as far as it reaches into the corridor
        (``|q| <= corridor_m``).
        """
        polys = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in regions]
        polys = [r for r in polys if r.shape[0] >= 3]
        if not polys:
            polys = [self._corridor(p_m, max(block_end_m, p_m + 1.0), 1.0)]
        obstacles = getattr(self.scenario, "obstacles_in", None)
        world = getattr(self.scenario, "world", None)
        end = float(block_end_m)
        if obstacles is None or world is None:
            return end
        seen: set[str] = set()
        hint, window = p_m + 0.5 * self.lookahead_m, self.lookahead_m
        for poly in polys:
            for ob in obstacles(poly):
                if ob.name in seen or ob.kind == "ground" or float(ob.s_m) > p_m + self.lookahead_m:
                    continue
                seen.add(ob.name)
                pts = np.asarray(world.cell_centers_in(ob.polygon), dtype=np.float64).reshape(-1, 2)
                pts = np.concatenate([pts, np.asarray(ob.polygon, dtype=np.float64).reshape(-1, 2)])
                pq = np.asarray(self.path.to_pq(pts, p_hint=hint, window=window), dtype=np.float64)
                pq = pq.reshape(-1, 2)
                near = (
                    (np.abs(pq[:, 1]) <= self.corridor_m)
                    & (pq[:, 0] >= p_m - 1.0)
                    & (pq[:, 0] < hint + window - 0.5)  # beyond the searched stretch: clamped
                )
                if near.any():
                    end = max(end, float(pq[near, 0].max()))
        return end

    def handover_p(self, p_m: float, block_end_m: float) -> float:
        """Route progress where the operator hands back (m along the taught path)."""
        target = max(block_end_m + self.clearance_m, p_m + self.min_advance_m)
        return float(min(target, self.path.length))

    def take_over(
        self, env: Any, request: Any, *, p_m: float, can_plan: Callable[[], bool] | None = None
    ) -> Takeover:
        """Drive the robot along the taught path until it can plan again; return what happened.

        After the reaction time (the robot stands) the operator drives in steps of
        ``check_every_m`` (``env.teleport_along_path``, counting the distance and advancing the
        clock at the operator's speed). With ``can_plan`` the robot is asked after each step
        once ``min_advance_m`` is driven and the robot is ``past_block_m`` past the far edge of
        the blockage it reported (``request.block_end_m``), and ``handback_successes`` consecutive successes
        (with the footprint clear of every obstacle) end the takeover; without it the operator
        drives past the whole ground-truth blockage
        (:meth:`obstacle_end`). The drive ends at the route end in any case.
        """
        t0 = float(env.time_s)
        x0, y0 = float(request.pose[0]), float(request.pose[1])
        regions = list(request.regions)
        tp = self.necessary(regions, p_m=p_m, block_end_m=float(request.block_end_m))
        remaining = self.reaction_s
        while remaining > 1e-9:
            dt = min(1.0, remaining)
            env.step(0.0, 0.0, dt)
            remaining -= dt
        length = float(self.path.length)
        if can_plan is None:
            end = self.obstacle_end(regions, p_m=p_m, block_end_m=float(request.block_end_m))
            p1 = self.handover_p(p_m, end)
            env.teleport_along_path(p1, count_distance=True, speed=self.speed)
        else:
            # The operator gets the robot past what it reported blocked before asking it (a
            # stopper right in front of the robot is in the LiDAR's blind zone).
            first = max(p_m + self.min_advance_m, float(request.block_end_m) + self.past_block_m)
            p1, ok = float(p_m), 0
            observe = getattr(can_plan, "observe", None)  # the robot keeps perceiving while driven
            if hasattr(can_plan, "reset"):
                can_plan.reset()
            while p1 < length - 1e-6:
                p1 = min(p1 + self.check_every_m, length)
                env.teleport_along_path(p1, count_distance=True, speed=self.speed)
                if p1 + 1e-9 < first:
                    if observe is not None:
                        observe()
                    continue
                # No operator hands back a robot pressed against a door or lying on a branch.
                ok = ok + 1 if not _in_contact(env) and can_plan() else 0
                if ok >= self.handback_successes:
                    break
        manual = max(0.0, p1 - p_m)
        record = InterventionRecord(
            start_m=float(p_m),
            end_m=float(p1),
            x=x0,
            y=y0,
            true_positive=tp,
            t_s=t0,
            manual_m=manual,
            reason=str(request.reason),
        )
        return Takeover(record=record, t_end_s=float(env.time_s), p_end_m=p1)


def _in_contact(env: Any) -> bool:
    """Whether the robot's footprint touches a non-traversable object where it stands."""
    robot, world = getattr(env, "robot", None), getattr(env, "world", None)
    if robot is None or world is None or not hasattr(robot, "collides"):
        return False
    x, y, yaw = env.true_pose
    return bool(robot.collides(world, float(x), float(y), float(yaw)))


def geometric_check(env: Any, path: Any, cfg: Any) -> GeometricCheck:
    """The robot's own hand-back check (see :class:`GeometricCheck`)."""
    return GeometricCheck(env, path, cfg)


class GeometricCheck:
    """The robot's own hand-back check: can its nominal planner plan from where it stands?

    Each call takes a scan (not recorded), builds the geometric costmap as the navigator does
    (``cfg.geometry``: the robot's own local map, fed every scan of the takeover, or with
    accumulation off one scan with the near-field memory of lethal cells,
    ``cfg.navigation.near_memory_m``: a low obstacle the LiDAR loses close by stays lethal,
    so the robot is not handed back right in front of it) and runs a fresh C-BIT* plan
    (``cfg.planner``, no tree kept) from the robot's estimated pose; a search that runs out of
    time without a cut is retried once with ``cfg.navigation.retry_budget_ms``, as the
    navigator does. :meth:`observe` feeds a scan to the map without planning (the operator's
    steps before the first check); :meth:`reset` forgets it (a new takeover).
    """

    def __init__(self, env: Any, path: Any, cfg: Any) -> None:
        from pivot_nav.navigation.nominal import default_costmapper
        from pivot_nav.navigation.revision import NearFieldMemory
        from pivot_nav.planning import CBitStar

        self.env, self.cfg = env, cfg

        self.planner = CBitStar(path, cfg.planner, robot=cfg.robot)
        self.costmapper = default_costmapper(cfg)
        accumulates = bool(getattr(self.costmapper, "accumulates", False))
        self.memory = NearFieldMemory(0.0 if accumulates else float(cfg.navigation.near_memory_m))

    def reset(self) -> None:
        """Forget the map (a new takeover)."""
        self.memory.reset()
        forget = getattr(self.costmapper, "reset", None)
        if callable(forget):
            forget()

    def observe(self) -> Any:
        """One scan into the map; returns the geometric costmap."""
        env = self.env
        scan = env.scan(record=False)
        costmap = self.costmapper(scan, env.sensor_pose())
        return self.memory.merge(costmap, env.sensor_pose())

    def __call__(self) -> bool:
        """Whether a fresh plan from the current scan (and the memory) succeeds."""
        from pivot_nav.planning import NoPath

        env, cfg, planner = self.env, self.cfg, self.planner
        costmap = self.observe()
        planner.reset()
        planner.last_p = max(0.0, float(env.path_progress()[0]) - 0.5)  # where the operator stands
        result = planner.plan(env.pose, costmap)
        if isinstance(result, NoPath) and not np.asarray(result.blocking_mask).any():
            result = planner.plan(env.pose, costmap, budget_ms=float(cfg.navigation.retry_budget_ms))
        return not isinstance(result, NoPath)


class NavigatorCheck:
    """Hand-back rule ``navigator``: the geometric check, and where it fails the robot's navigator.

    Where the nominal planner cannot plan from the current scan (vegetation ahead of a PIVOT
    robot, say), the operator hands the robot back for one navigator tick on that scan, as
    an operator who knows the robot assesses terrain itself would: a plan, or a hold while
    the semantic level asks about what blocks, counts as a success; a request for a human
    does not (it is logged by the navigator, and the operator drives on). A geometry-only
    navigator has no semantic level, so for it this rule is the geometric check.
    """

    def __init__(self, geometric: GeometricCheck, nav: Any, clock: Any) -> None:
        self.geometric, self.nav, self.clock = geometric, nav, clock

    def reset(self) -> None:
        """Forget the geometric check's near-field memory."""
        self.geometric.reset()

    def observe(self) -> Any:
        """One scan into the geometric check's memory (see :meth:`GeometricCheck.observe`)."""
        return self.geometric.observe()

    def __call__(self) -> bool:
        """Whether the robot can go on: its nominal planner plans, or its navigator does not ask for help."""
        if self.geometric():
            return True
        nav = self.nav
        if getattr(nav, "level", None) is None:
            return False
        env = self.geometric.env
        t = float(env.time_s)
        self.clock.set(t)
        nav.resume(env.pose, t, why="hand-back check", p_m=float(env.path_progress()[0]))
        step = nav.tick(env.scan(record=False), env.pose, env.sensor_pose())
        return step.intervention is None
