"""The two-level navigator's state machine, with small fakes shaped like the contract's types.

The world: a straight taught path along +x; a lethal patch across it (x in [8, 10]) that the fake
planner cannot cross. The fake planner returns ``NoPath`` whenever a lethal cell lies inside the
corridor ahead of the robot, a straight ``Plan`` otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from pivot_nav.cloud import PointCloud
from pivot_nav.config import PivotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.navigation import (
    AssessmentRecord,
    ManualClock,
    NavigationError,
    Navigator,
    NavState,
    revise_costmap,
    robot_frame_cloud,
)
from pivot_nav.navigation.revision import plan_prefix
from pivot_nav.navigation.roi import mask_of
from pivot_nav.planning import NoPath, Plan
from pivot_nav.semantic import AnswerAt, Assessment, AssessmentError, AssessorTimeout, fuse

PATCH = (8.0, 10.0, -4.0, 4.0)  # x0, x1, y0, y1 of the lethal patch (odom)


class FakePath:
    """Straight taught path along +x: p = x, q = y."""

    def __init__(self, length: float) -> None:
        self.length = length

    def project(self, x: float, y: float, *, last_p: float | None = None) -> tuple[float, float]:
        return (float(np.clip(x, 0.0, self.length)), float(y))

    def to_pq(self, xy: Any, *, p_hint: float | None = None, window: float | None = None) -> np.ndarray:
        return np.asarray(xy, dtype=np.float64).reshape(-1, 2).copy()


class FakePlanner:
    def __init__(self, window: float = 12.0, q_max: float = 2.5) -> None:
        self.window, self.q_max = window, q_max
        self.calls: list[str] = []
        self.budgets: list[float | None] = []
        self.seen: list[Costmap] = []
        self.cuts: list[float] = []

    def _cut(self, pose: Any, costmap: Costmap, window: float) -> NoPath | None:
        X, Y = costmap.cell_centers()
        x0 = pose[0]
        corridor = (x0 <= X) & (x0 + window >= X) & (np.abs(Y) <= self.q_max)
        blocking = corridor & costmap.lethal
        if not blocking.any():
            return None
        i, j = np.nonzero(blocking)
        xy = costmap.cell_to_world(i, j)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        poly = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        return NoPath(blocking, np.stack([i, j], axis=1), [poly], elapsed_ms=1.0, reason="corridor blocked")

    def _solve(self, pose: Any, costmap: Costmap) -> Plan | NoPath:
        cut = self._cut(pose, costmap, self.window)
        if cut is not None:
            return cut
        xs = np.linspace(pose[0], pose[0] + self.window, 25)
        xy = np.stack([xs, np.zeros_like(xs)], axis=1)
        c = float(costmap.lookup(xy)["cost"].mean())
        return Plan(xy, np.zeros(25), xy.copy(), cost=c, length=self.window, first_solution_ms=1.0,
                    elapsed_ms=1.0, iterations=1)  # fmt: skip

    def reset(self) -> None:
        self.resets = getattr(self, "resets", 0) + 1

    def corridor_cut(self, robot_pose: Any, costmap: Costmap, *, ahead_m: float) -> NoPath | None:
        self.cuts.append(float(robot_pose[0]))
        return self._cut(robot_pose, costmap, ahead_m)

    def plan(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Any:
        self.calls.append("plan")
        self.budgets.append(budget_ms)
        self.seen.append(costmap)
        return self._solve(robot_pose, costmap)

    def update(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Any:
        self.calls.append("update")
        self.budgets.append(budget_ms)
        self.seen.append(costmap)
        return self._solve(robot_pose, costmap)


@dataclass(frozen=True)
class Cmd:
    v: float
    omega: float
    done: bool


class FakeTracker:
    def __init__(self, cruise: float = 1.0) -> None:
        self.cruise = cruise

    def command(self, pose: Any, plan: Any, *, speed_limit: float | None = None) -> Cmd:
        v = self.cruise if speed_limit is None else min(self.cruise, speed_limit)
        return Cmd(v, 0.0, False)


def fake_costmapper(scan: PointCloud, sensor_pose: Any) -> Costmap:
    """A 20 m x 20 m grid at 0.2 m centred on the sensor, lethal on PATCH, cost 0.1 elsewhere."""
    sp = np.asarray(sensor_pose, dtype=np.float64)
    cm = Costmap.empty(
        size_x=20.0, size_y=20.0, resolution=0.2, center=(float(sp[0]), float(sp[1])), cost=0.1
    )
    X, Y = cm.cell_centers()
    x0, x1, y0, y1 = PATCH
    patch = (x0 <= X) & (x1 >= X) & (y0 <= Y) & (y1 >= Y)
    cm.lethal[patch] = True
    cm.cost[patch] = 1.0
    return cm


@dataclass
class FakeAssessor:
    scores: tuple[float, float, float] = (0.2, 0.2, 0.2)
    name: str = "fake"
    simulated: bool = True
    raises: BaseException | None = None
    latency_s: float = 7.5
    queries: list[Any] = field(default_factory=list)

    def submit(self, query: Any, *, now_s: float) -> AnswerAt:
        """Answered ``latency_s`` later on the navigator's clock; a timeout never answers."""
        self.queries.append(query)
        if isinstance(self.raises, AssessorTimeout):
            return AnswerAt(ready_s=np.inf, error=self.raises)
        if self.raises is not None:
            return AnswerAt(ready_s=now_s + self.latency_s, error=self.raises)
        return AnswerAt(ready_s=now_s + self.latency_s, answer=self.assess(query))

    def assess(self, query: Any) -> Assessment:
        p, v, s = self.scores
        return Assessment(
            power=p,
            vibration=v,
            slip=s,
            reasoning="fake",
            raw="{}",
            model="fake-vlm (simulated)",
            latency_s=self.latency_s,
            simulated=True,
        )


SCAN = PointCloud.from_columns(np.array([[9.0, 0.0, -0.5], [20.0, 0.0, -0.9], [5.0, 1.0, -0.9]], np.float32))


def make(
    semantic: bool = True, assessor: Any = None, lane: float = 2.5, window: float = 12.0, **nav: Any
) -> tuple[Navigator, FakePlanner]:
    """A navigator over the fakes; the fake planner needs |y| <= ``lane`` free of lethal cells."""
    cfg = PivotConfig()
    # The ROI strip covers the fake planner's lane unless a test narrows both.
    nav.setdefault("roi_strip_m", lane + 0.5)
    # Stop-and-ask unless a test looks ahead (then unanswered regions are planned through).
    nav.setdefault("query_ahead_m", 0.0)
    for k, v in nav.items():
        setattr(cfg.navigation, k, v)
    planner = FakePlanner(window=window, q_max=lane)
    navi = Navigator(
        FakePath(60.0),
        cfg,
        assessor=assessor if assessor is not None else (FakeAssessor() if semantic else None),
        planner=planner,
        tracker=FakeTracker(),
        costmapper=fake_costmapper,
        semantic=semantic,
        clock=ManualClock(),
    )
    return navi, planner


def pose6(x: float, y: float = 0.0) -> np.ndarray:
    return np.array([x, y, 0.95, 0.0, 0.0, 0.0])


def _at_origin(navi: Navigator) -> tuple[Any, Costmap, Any]:
    """The semantic level, the fake costmap and the scene of one tick of a robot at the origin."""
    from pivot_nav.navigation.semantic_level import Scene

    cm = fake_costmapper(SCAN, pose6(0.0))
    assert navi.level is not None
    return navi.level, cm, Scene(SCAN, (0.0, 0.0, 0.0), pose6(0.0), 0.0, cm, 0.0)


def test_open_terrain_plans_without_a_query() -> None:
    navi, planner = make(assessor=FakeAssessor())
    step = navi.tick(SCAN, (-20.0, 0.0, 0.0), pose6(-20.0), t_s=0.0)
    assert step.state is NavState.NOMINAL and step.plan is not None
    assert (step.v, step.omega) == (1.0, 0.0)
    assert step.queries == [] and navi.queries == 0 and navi.events == []
    assert planner.calls == ["plan"]
    navi.tick(SCAN, (-19.0, 0.0, 0.0), pose6(-19.0), t_s=1.0)
    assert planner.calls == ["plan", "update"]


def test_valid_plan_is_reused_until_replan_distance_or_a_new_obstacle() -> None:
    navi, planner = make(semantic=False)
    step = navi.tick(SCAN, (12.0, 0.0, 0.0), pose6(12.0), t_s=0.0)  # past the patch: plan to x = 24
    assert planner.calls == ["plan"] and not step.reused_plan
    for k, x in enumerate((13.0, 14.0, 14.9)):  # < replan_every_m (3 m) since the plan, ends 9+ m ahead
        step = navi.tick(SCAN, (x, 0.0, 0.0), pose6(x), t_s=1.0 + k)
        assert step.reused_plan and step.plan is not None and (step.v, step.omega) == (1.0, 0.0)
    assert planner.calls == ["plan"] and navi.nominal.reuses == 3 and navi.nominal.calls == 1
    step = navi.tick(SCAN, (15.0, 0.0, 0.0), pose6(15.0), t_s=5.0)  # 3 m since the last call
    assert planner.calls == ["plan", "update"] and not step.reused_plan
    # The plan was still valid, so the planner only extends it, on the short budget.
    assert planner.budgets == [None, 20.0]
    # Off the plan by more than reuse_offset_m (0.5 m): the planner is asked, with its own budget.
    navi.tick(SCAN, (15.5, 0.6, 0.0), pose6(15.5, 0.6), t_s=6.0)
    assert planner.calls[-1] == "update" and len(planner.calls) == 3 and planner.budgets[-1] is None


def test_new_lethal_cell_within_the_footprint_of_the_plan_stops_reuse() -> None:
    navi, planner = make(semantic=False)
    navi.tick(SCAN, (12.0, 0.0, 0.0), pose6(12.0), t_s=0.0)
    lethal_at: list[tuple[float, float]] = []

    def costmapper(scan: PointCloud, sensor_pose: Any) -> Costmap:
        cm = fake_costmapper(scan, sensor_pose)
        for x, y in lethal_at:
            i, j = cm.world_to_cell(np.array([[x, y]]))
            cm.lethal[i, j] = True
        return cm

    navi.costmapper = costmapper
    # A lethal cell 1.1 m beside the plan (footprint inflation 0.85 m): still valid.
    lethal_at.append((18.0, 1.1))
    assert navi.tick(SCAN, (13.0, 0.0, 0.0), pose6(13.0), t_s=1.0).reused_plan
    # One 0.5 m beside it: the plan is no longer valid; the (fake) planner then finds it blocking.
    lethal_at.append((20.0, -0.5))
    step = navi.tick(SCAN, (13.5, 0.0, 0.0), pose6(13.5), t_s=2.0)
    assert not step.reused_plan and planner.calls == ["plan", "update"] and planner.budgets[-1] is None
    assert step.intervention is not None and step.intervention.reason == "no-path"


def test_plan_reuse_can_be_switched_off() -> None:
    navi, planner = make(semantic=False, reuse_plan=False)
    for k, x in enumerate((12.0, 13.0, 14.0)):
        navi.tick(SCAN, (x, 0.0, 0.0), pose6(x), t_s=float(k))
    assert planner.calls == ["plan", "update", "update"] and navi.nominal.reuses == 0


def test_geometry_only_asks_for_a_human_on_no_path() -> None:
    navi, _ = make(semantic=False)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=3.0)
    assert step.state is NavState.INTERVENTION
    req = step.intervention
    assert req is not None and req.reason == "no-path" and req.region_ids == ()
    assert req.p_m == pytest.approx(2.0)
    # blocking cells span x in [8.1, 9.9] (cell centres) -> operator drives past 9.9 m
    assert req.block_end_m == pytest.approx(9.9)
    assert (step.v, step.omega) == (0.0, 0.0) and navi.queries == 0
    kinds = [e.kind for e in navi.events]
    assert kinds == ["transition", "intervention"]
    assert navi.events[0].data == {"src": "nominal", "dst": "intervention", "why": "no-path"}
    with pytest.raises(NavigationError, match="resume"):
        navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=4.0)
    navi.resume((11.0, 0.0, 0.0), t_s=20.0)
    assert navi.state is NavState.NOMINAL
    step = navi.tick(SCAN, (11.0, 0.0, 0.0), pose6(11.0), t_s=21.0)
    assert step.state is NavState.NOMINAL and step.plan is not None


def test_clear_region_is_asked_held_for_revised_and_driven_through() -> None:
    fake = FakeAssessor(scores=(0.3, 0.2, 0.1))
    navi, planner = make(assessor=fake)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=5.0)
    # The answer is in flight: the robot holds, naming what it waits for.
    assert step.state is NavState.WAITING and step.plan is None and (step.v, step.omega) == (0.0, 0.0)
    assert step.submitted == ["r1"] and step.waiting_for == ("r1",) and step.queries == []
    assert navi.queries == 1 and navi.memory.get("r1") is not None and navi.memory.get("r1").pending
    # the query: robot-frame ROI (odom x - 2), pose and the scan moved down to the ground
    q = fake.queries[0]
    assert q.pose == (2.0, 0.0, 0.0)
    # the whole visible patch in the corridor (cell edges from x = 8.0) is the ROI
    assert q.roi_world()[:, 0].min() == pytest.approx(8.0)
    assert q.roi_polygon[:, 0].min() == pytest.approx(6.0)
    assert q.cloud.xyz[0].tolist() == pytest.approx([9.0, 0.0, 0.45], abs=1e-6)  # sensor 0.95 m up
    # Still in flight 5 s later: hold again, no second query; the robot has not moved, so it does
    # not plan again before hold_replan_s (10 s) has passed.
    calls = len(planner.calls)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=10.0)
    assert step.state is NavState.WAITING and navi.queries == 1 and step.submitted == []
    assert step.waiting_for == ("r1",) and len(planner.calls) == calls
    assert step.costmap is not None and step.costmap is navi.costmap  # the map it holds on
    assert not navi.answers_ready(12.4) and navi.answers_ready(12.5)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=12.5)
    tau = 0.37 * 0.3 + 0.34 * 0.2 + 0.29 * 0.1
    assert step.state is NavState.NOMINAL and step.plan is not None and step.v == 1.0
    assert len(step.queries) == 1
    rec = step.queries[0]
    assert rec.cls == "clear" and rec.tau == pytest.approx(tau) and not rec.failed
    assert rec.scores == (0.3, 0.2, 0.1) and rec.latency_s == pytest.approx(7.5)
    assert navi.held_s == pytest.approx(7.5)
    # the plan was made on the revised map: patch not lethal inside the corridor, cost tau there
    revised = planner.seen[-1]
    inside = revised.lookup(np.array([[9.0, 0.0], [9.0, 2.4]]))
    assert not inside["lethal"].any()
    assert inside["cost"] == pytest.approx([tau, tau], abs=1e-6)
    # outside the region (and its 0.4 m margin) the patch stays lethal
    assert revised.lookup(np.array([[9.0, 3.9]]))["lethal"].all()
    kinds = [(e.kind, e.data.get("dst")) for e in navi.events]
    assert kinds == [
        ("transition", "semantic"),
        ("submit", None),
        ("transition", "waiting"),
        ("query", None),
        ("replan", None),
        ("transition", "nominal"),
    ]
    q_event = navi.events[3].data
    assert q_event["class"] == "clear" and q_event["scores"] == {"power": 0.3, "vibration": 0.2, "slip": 0.1}
    # the next scan builds a fresh geometric map: the remembered assessment is applied again
    calls = len(planner.calls)
    step2 = navi.tick(SCAN, (3.0, 0.0, 0.0), pose6(3.0), t_s=13.5)
    assert step2.state is NavState.NOMINAL and step2.queries == [] and navi.queries == 1
    # ... so the plan through the (revised) patch stays valid and is followed without a call
    assert step2.reused_plan and len(planner.calls) == calls
    assert not planner.seen[-1].lookup(np.array([[9.0, 0.0]]))["lethal"].any()


def test_tick_never_blocks_while_a_5_s_answer_is_in_flight() -> None:
    """A slow VLM (5 s) on the injected clock: every tick returns at once and holds only while needed."""
    import time

    fake = FakeAssessor(scores=(0.3, 0.2, 0.1), latency_s=5.0)
    navi, _ = make(assessor=fake)
    states, walls = [], []
    for k in range(7):  # 0.0 .. 6.0 s of robot time
        t0 = time.perf_counter()
        step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=float(k))
        walls.append(time.perf_counter() - t0)
        states.append(step.state)
    assert states[:5] == [NavState.WAITING] * 5 and states[5:] == [NavState.NOMINAL] * 2
    # Compute only, nothing waited for the 5 s answer (the first tick may compile the kernels).
    assert max(walls[1:]) < 1.0
    assert navi.held_s == pytest.approx(5.0) and navi.queries == 1


def test_look_ahead_asks_while_driving_and_the_robot_never_holds() -> None:
    fake = FakeAssessor(scores=(0.3, 0.2, 0.1), latency_s=2.0)
    navi, planner = make(assessor=fake, window=6.0, query_ahead_m=15.0)
    # At x = -1 the patch (x 8..10) is 9 m ahead: beyond the planner's 6 m window, inside 15 m.
    step = navi.tick(SCAN, (-1.0, 0.0, 0.0), pose6(-1.0), t_s=0.0)
    assert step.state is NavState.NOMINAL and step.v == 1.0 and step.submitted == ["r1"]
    assert planner.cuts == [-1.0] and navi.memory.get("r1").purpose == "ahead"
    # Driving on at 1 m/s: the answer is in at t = 2 s, before the window reaches the patch.
    for k, x in enumerate((0.0, 1.0, 2.0, 3.0)):
        step = navi.tick(SCAN, (x, 0.0, 0.0), pose6(x), t_s=1.0 + k)
        assert step.state is NavState.NOMINAL and step.v == 1.0
    # The patch was first seen at the map's edge; seen whole, its cells beyond the ROI that was
    # shown grew past reask_growth and it was asked about once more, still while driving.
    assert navi.queries == 2 and navi.memory.get("r2").reasked and navi.memory.get("r2").cls == "clear"
    assert [e.kind for e in navi.events].count("transition") == 0 and navi.held_s == 0.0


def test_looking_ahead_the_robot_drives_toward_an_unanswered_region_and_holds_short_of_it() -> None:
    fake = FakeAssessor(scores=(0.3, 0.2, 0.1), latency_s=30.0)
    navi, planner = make(assessor=fake, window=6.0, query_ahead_m=15.0, hold_distance_m=4.0)
    step = navi.tick(SCAN, (-1.0, 0.0, 0.0), pose6(-1.0), t_s=0.0)  # patch 9 m ahead
    assert step.submitted == ["r1"] and step.state is NavState.NOMINAL and step.v > 0
    # planned through at caution cost (not lethal) while the answer is in flight
    assert not planner.seen[-1].lookup(np.array([[9.0, 0.0]]))["lethal"].any()
    step = navi.tick(SCAN, (3.0, 0.0, 0.0), pose6(3.0), t_s=8.0)  # 5 m before it: still driving
    assert step.state is NavState.NOMINAL and step.v > 0
    step = navi.tick(SCAN, (4.5, 0.0, 0.0), pose6(4.5), t_s=11.0)  # within 4 m + the footprint
    # Seen whole now: the rest of the patch is asked about at once (r2), not after r1's answer,
    # and not inherited from it.
    assert step.state is NavState.WAITING and step.submitted == ["r2"]
    assert step.waiting_for == ("r1", "r2") and (step.v, step.omega) == (0, 0)
    step = navi.tick(SCAN, (4.5, 0.0, 0.0), pose6(4.5), t_s=30.0)  # r1 answered clear ...
    assert navi.memory.get("r1").cls == "clear" and navi.memory.get("r2").pending
    # ... about the part seen from afar: only the cells it did not cover wait for r2
    answered = mask_of(step.costmap, navi.memory.get("r1").cells_xy)
    assert navi.pending_mask is not None and navi.pending_mask.any()
    assert not (navi.pending_mask & answered).any()
    assert step.state is NavState.WAITING and step.waiting_for == ("r2",)
    step = navi.tick(SCAN, (4.5, 0.0, 0.0), pose6(4.5), t_s=45.0)  # r2 answered clear
    assert navi.memory.get("r2").cls == "clear"
    assert step.state is NavState.NOMINAL and step.v > 0


def test_looking_ahead_the_hold_is_measured_from_the_robot_on_a_kept_plan() -> None:
    """A plan kept over several ticks starts behind the robot: the hold distance is measured from
    where the robot is (a trial drove into a manikin on a plan it had kept for 2 m)."""
    from pivot_nav.navigation.records import NavStep

    navi, _ = make(query_ahead_m=15.0, hold_distance_m=2.0)
    cm = fake_costmapper(SCAN, pose6(0.0))
    xs = np.linspace(-3.0, 9.0, 61)  # made 3 m back, kept since
    plan = Plan(np.stack([xs, np.zeros_like(xs)], axis=1), np.zeros(61), np.zeros((61, 2)), cost=1.0,
                length=12.0, first_solution_ms=1.0, elapsed_ms=1.0, iterations=1)  # fmt: skip
    X, Y = cm.cell_centers()
    pending = (np.abs(X - 2.8) < 0.15) & (np.abs(Y) < 0.5)  # unanswered cells 2.8 m ahead
    for mask, expect in ((pending, NavState.WAITING), (np.zeros_like(pending), NavState.NOMINAL)):
        navi.pending_mask = mask
        step = NavStep.start(navi.state, cm)
        step.costmap = cm
        step = navi._follow(step, (0.0, 0.0, 0.0), plan, 0.0)
        assert step.state is expect, (expect, step.state)
    # 2 m plus the footprint inflation (0.85 m) reaches the cells from the robot, not from the
    # plan's start (from there the first 2 m end 1 m behind the robot).
    assert plan_prefix(plan.xy, 2.0, from_xy=(0.0, 0.0))[:, 0].max() == pytest.approx(2.0)
    assert plan_prefix(plan.xy, 2.0)[:, 0].max() == pytest.approx(-1.0)


def test_cells_no_answer_covers_are_asked_about_even_beyond_a_region_asked_twice() -> None:
    """A region asked about twice already is not asked a third time as such; but when the planner
    is blocked by its cells that no remembered region covers, those are asked about: otherwise
    every region involved reads traversable and the robot calls a human for nothing."""
    from dataclasses import replace as dc_replace

    from pivot_nav.navigation.records import NavStep

    navi, _ = make()
    level, cm, scene = _at_origin(navi)
    X, Y = cm.cell_centers()
    near = (X >= 8.0) & (X <= 8.6) & (np.abs(Y) <= 1.0)
    far = (X >= 9.2) & (X <= 9.8) & (np.abs(Y) <= 1.0)  # beyond what the first ROI showed
    poly = np.array([[7.9, -1.1], [8.7, -1.1], [8.7, 1.1], [7.9, 1.1]])
    first = level.ask(scene, poly, near, NavStep.start(navi.state, cm), purpose="stop")
    first.cls, first.tau, first.asked_again = "clear", 0.3, True
    grown_poly = np.array([[7.9, -1.1], [9.9, -1.1], [9.9, 1.1], [7.9, 1.1]])
    step = NavStep.start(navi.state, cm)
    _, again = level.grow(first, scene, grown_poly, near | far, step, purpose="stop")
    assert again is not None and again.pending and step.submitted == [again.region_id]
    assert (mask_of(cm, again.cells_xy) & far).sum() == far.sum()  # the uncovered cells
    # Covered by a remembered region already: nothing more to ask.
    navi.memory.add(dc_replace(again, region_id="r-other"))
    navi.memory.remove(again.region_id)
    level.event_queries = 0
    assert (
        level.grow(first, scene, grown_poly, near | far, NavStep.start(navi.state, cm), purpose="stop")[1]
        is None
    )
    # Looking ahead (not blocked yet) it waits until the planner needs the cells.
    navi.memory.remove("r-other")
    assert (
        level.grow(first, scene, grown_poly, near | far, NavStep.start(navi.state, cm), purpose="ahead")[1]
        is None
    )


def test_a_remembered_no_go_region_cutting_the_corridor_is_the_reason_of_a_failed_replan() -> None:
    """Every region of this failure reads traversable, but what still cuts the corridor is a door
    asked about earlier: the intervention is a no-go stop there, not a failed replan."""
    from pivot_nav.navigation.records import NavStep

    navi, _ = make()
    level, cm, scene = _at_origin(navi)
    X, Y = cm.cell_centers()
    door = (X >= 9.4) & (X <= 9.8) & (np.abs(Y) <= 2.0)
    brush = (X >= 8.0) & (X <= 8.6) & (np.abs(Y) <= 2.0)
    box = np.array([[7.9, -2.1], [9.9, -2.1], [9.9, 2.1], [7.9, 2.1]])
    a = level.ask(scene, box, door, NavStep.start(navi.state, cm), purpose="ahead")
    b = level.ask(scene, box, brush, NavStep.start(navi.state, cm), purpose="stop")
    a.cls, a.tau, b.cls, b.tau = "no-go", 0.97, "clear", 0.3

    def cut(mask: np.ndarray) -> NoPath:
        return NoPath(mask & cm.lethal, np.zeros((0, 2), np.int64), [], elapsed_ms=1.0, reason="cut")

    assert navi.memory.stoppers_in(cm, cut(door).blocking_mask) == [a]
    assert navi.memory.stoppers_in(cm, cut(brush).blocking_mask) == []
    # The search reports the brush it met first, not the door that closes the window behind it:
    # the door, remembered no-go in the corridor ahead, is still the reason.
    assert navi._stoppers(scene, cut(door)) == [a]
    assert navi._stoppers(scene, cut(brush)) == [a]
    # A no-go region beside the corridor, or behind the robot, or beyond the window, is not.
    g = navi.geometry
    beside, beyond = g.q_max + g.inflation_m + 1.0, g.window_m + g.inflation_m + 1.0
    for name, cx, cy in (("beside", 8.3, beside), ("behind", -3.0, 0.0), ("beyond", beyond, 0.0)):
        a.cells_xy = np.array([[cx, cy], [cx + 0.2, cy]])
        assert navi._stoppers(scene, cut(brush)) == [], name


def test_a_failed_replan_waits_for_an_answer_in_flight_about_the_corridor_ahead(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every region of this failure reads traversable and still no path, but an answer about
    cells in the corridor ahead is in flight: the robot holds for it, and a human is asked
    only once it is in (a brush stretch that kept revealing new cells ended in a human called
    while the next answer about the cells ahead was 5 s from coming)."""
    from pivot_nav.navigation.records import NavStep

    navi, _ = make(query_ahead_m=15.0)
    level, cm, scene = _at_origin(navi)
    X, Y = cm.cell_centers()
    near = (X >= 4.0) & (X <= 4.6) & (np.abs(Y) <= 2.0)
    further = (X >= 7.0) & (X <= 7.6) & (np.abs(Y) <= 2.0)
    box = np.array([[3.9, -2.1], [7.7, -2.1], [7.7, 2.1], [3.9, 2.1]])
    answered = level.ask(scene, box, near, NavStep.start(navi.state, cm), purpose="stop")
    in_flight = level.ask(scene, box, further, NavStep.start(navi.state, cm), purpose="stop")
    answered.cls, answered.tau = "clear", 0.3
    cut = NoPath(near & cm.lethal, np.zeros((0, 2), np.int64), [], elapsed_ms=1.0, reason="cut")
    monkeypatch.setattr(navi.nominal, "run", lambda *a, **k: cut)
    monkeypatch.setattr(level, "blocking", lambda *a, **k: ([answered], False))

    step = navi._semantic(NavStep.start(navi.state, cm), scene, cut)
    assert step.state is NavState.WAITING and step.intervention is None
    assert step.waiting_for == (in_flight.region_id,) and step.v == 0.0
    assert navi._in_flight_ahead(scene) == [in_flight]
    # Beside the corridor or behind the robot an answer in flight is no reason to wait.
    g = navi.geometry
    for cx, cy in ((5.0, g.q_max + g.inflation_m + 1.0), (-3.0, 0.0)):
        in_flight.cells_xy = np.array([[cx, cy], [cx + 0.2, cy]])
        assert navi._in_flight_ahead(scene) == []
    # Once it is in (traversable too) and there is still no path, a human is asked.
    in_flight.cls, in_flight.tau = "clear", 0.3
    step = navi._semantic(NavStep.start(navi.state, cm), scene, cut)
    assert step.state is NavState.INTERVENTION and step.intervention is not None
    assert step.intervention.reason == "semantic-replan-failed"


def test_a_takeover_ends_the_event_so_its_query_cap_does_not_carry_over() -> None:
    """max_queries_per_event caps the queries of one planning failure. A human takeover ends
    that failure: after resume the next one may ask again (it once carried over, and every
    hand-back check in 61 m of brush failed without a query)."""
    from pivot_nav.navigation.records import NavStep

    navi, _ = make(max_queries_per_event=1)
    level, cm, scene = _at_origin(navi)
    X, Y = cm.cell_centers()
    brush = (X >= 8.0) & (X <= 8.6) & (np.abs(Y) <= 2.0)
    assert (brush & cm.lethal).any()
    box = np.array([[7.9, -2.1], [8.7, -2.1], [8.7, 2.1], [7.9, 2.1]])
    cut = NoPath(brush & cm.lethal, np.zeros((0, 2), np.int64), [box], elapsed_ms=1.0, reason="cut")
    level.event_queries = 1  # this failure has had its query
    involved, _ = level.blocking(scene, cut, NavStep.start(navi.state, cm))
    assert involved == [] and navi.queries == 0
    navi.resume((0.0, 0.0, 0.0), 30.0, why="hand-back check", p_m=0.0)
    involved, _ = level.blocking(scene, cut, NavStep.start(navi.state, cm))
    assert len(involved) == 1 and involved[0].pending and navi.queries == 1


def test_a_no_go_region_the_human_drove_past_is_forgotten_at_hand_back() -> None:
    """The margin of a no-go region reaches past the obstacle. A human who hands back just past
    it leaves the robot's start inside that margin, and keeping it closed the next plan at once
    (a new intervention, named after the region behind the robot). Regions with no cell ahead
    of the footprint's front are forgotten at hand-back; a region ahead is kept."""
    navi, _ = make(assessor=FakeAssessor(scores=(0.95, 0.9, 0.9)))
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=8.0)
    assert step.state is NavState.INTERVENTION and navi.memory.get("r1").cls == "no-go"
    assert navi.memory.get("r1").cells_xy[:, 0].max() > 10.1  # the margin beyond the patch
    navi.resume((9.0, 0.0, 0.0), 20.0, why="hand-back check", p_m=9.0)  # front still on it
    assert navi.memory.get("r1") is not None
    navi.resume((10.2, 0.0, 0.0), 30.0, why="hand-back check", p_m=10.2)
    assert navi.memory.get("r1") is None
    assert [e.data["passed"] for e in navi.events if e.kind == "resume"] == [[], ["r1"]]
    step = navi.tick(SCAN, (10.2, 0.0, 0.0), pose6(10.2), t_s=31.0)
    assert step.state is NavState.NOMINAL and step.intervention is None and step.v > 0


def test_looking_ahead_a_no_go_answer_stops_the_robot_before_the_region() -> None:
    fake = FakeAssessor(scores=(0.95, 0.9, 0.9), latency_s=20.0)
    navi, _ = make(assessor=fake, window=6.0, query_ahead_m=15.0, hold_distance_m=4.0)
    navi.tick(SCAN, (-1.0, 0.0, 0.0), pose6(-1.0), t_s=0.0)
    step = navi.tick(SCAN, (4.5, 0.0, 0.0), pose6(4.5), t_s=10.0)
    assert step.state is NavState.WAITING and step.submitted == ["r2"]  # the rest, seen whole now
    step = navi.tick(SCAN, (4.5, 0.0, 0.0), pose6(4.5), t_s=20.0)
    # r1 (seen from afar) is no-go; the ways past it cross regions still in flight: hold for them
    assert navi.memory.get("r1").cls == "no-go" and step.state is NavState.WAITING
    assert "r2" in step.waiting_for and "r1" not in step.waiting_for and step.v == 0
    step = navi.tick(SCAN, (4.5, 0.0, 0.0), pose6(4.5), t_s=45.0)  # every answer in, all no-go
    assert step.state is NavState.INTERVENTION and step.intervention is not None
    assert step.intervention.reason == "no-go"


def test_look_ahead_off_is_stop_and_ask() -> None:
    navi, planner = make(assessor=FakeAssessor(latency_s=4.0), window=6.0, query_ahead_m=0.0)
    step = navi.tick(SCAN, (-1.0, 0.0, 0.0), pose6(-1.0), t_s=0.0)
    assert step.submitted == [] and planner.cuts == [] and navi.queries == 0
    step = navi.tick(SCAN, (3.0, 0.0, 0.0), pose6(3.0), t_s=4.0)  # the patch enters the window
    assert step.state is NavState.WAITING and step.submitted == ["r1"]


def test_look_ahead_respects_max_inflight() -> None:
    fake = FakeAssessor(latency_s=100.0)
    navi, planner = make(
        assessor=fake, window=6.0, query_ahead_m=15.0, max_inflight=1, query_deadline_s=200.0
    )
    navi.tick(SCAN, (-1.0, 0.0, 0.0), pose6(-1.0), t_s=0.0)
    navi.tick(SCAN, (0.0, 0.0, 0.0), pose6(0.0), t_s=1.0)
    assert navi.queries == 1 and len(navi.desk.inflight) == 1 and planner.cuts == [-1.0]


def test_roi_is_cut_to_the_strip_the_robot_traverses() -> None:
    # The patch spans |y| <= 4; the robot only needs the lane |y| <= 1 along its path.
    fake = FakeAssessor(scores=(0.3, 0.2, 0.1))
    navi, planner = make(assessor=fake, lane=1.0, roi_strip_m=1.0)
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=5.0)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=13.0)
    assert step.state is NavState.NOMINAL and navi.queries == 1
    roi = fake.queries[0].roi_world()
    assert roi[:, 0].min() == pytest.approx(8.0) and roi[:, 0].max() == pytest.approx(10.0)
    assert roi[:, 1].min() == pytest.approx(-1.0) and roi[:, 1].max() == pytest.approx(1.0)
    revised = planner.seen[-1]
    assert not revised.lookup(np.array([[9.0, 0.0], [9.0, 1.0]]))["lethal"].any()
    # beyond the strip and its 0.4 m margin the patch stays lethal
    assert revised.lookup(np.array([[9.0, 2.4], [9.0, -2.4]]))["lethal"].all()


def test_caution_slows_down_and_no_go_intervenes() -> None:
    navi, planner = make(assessor=FakeAssessor(scores=(0.6, 0.5, 0.55)))
    navi.tick(SCAN, (6.0, 0.0, 0.0), pose6(6.0), t_s=0.0)
    step = navi.tick(SCAN, (6.0, 0.0, 0.0), pose6(6.0), t_s=8.0)
    tau = 0.37 * 0.6 + 0.34 * 0.5 + 0.29 * 0.55
    assert step.queries[0].cls == "caution"
    assert step.speed_limit == 0.25 and step.v == 0.25
    assert planner.seen[-1].lookup(np.array([[9.0, 0.0]]))["cost"][0] == pytest.approx(max(tau, 0.85))

    navi, planner = make(assessor=FakeAssessor(scores=(0.95, 0.9, 0.9)))
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=8.0)
    assert step.state is NavState.INTERVENTION
    assert step.intervention is not None and step.intervention.reason == "no-go"
    assert step.intervention.region_ids == ("r1",)
    assert step.queries[0].cls == "no-go"
    # the request carries the planner's fragment and the whole no-go ROI that was queried
    assert len(step.intervention.regions) == 2
    np.testing.assert_allclose(step.intervention.regions[1], step.queries[0].polygon)
    navi.resume((2.0, 0.0, 0.0), t_s=9.0)
    # still in view: the same region is not asked again, a human is asked straight away
    step = navi.tick(SCAN, (2.5, 0.0, 0.0), pose6(2.5), t_s=10.0)
    assert step.intervention is not None and step.intervention.reason == "no-go"
    assert step.queries == [] and navi.queries == 1


@pytest.mark.parametrize(
    ("exc", "held"),
    [
        (AssessorTimeout("request timed out after 60 s"), 60.0),  # never answers: the deadline decides
        (AssessmentError("the answer is not strict JSON", raw="garbage"), 7.5),
        (RuntimeError("connection reset"), 7.5),
    ],
)
def test_assessor_failure_or_deadline_is_no_go_never_clear(exc: BaseException, held: float) -> None:
    navi, _ = make(assessor=FakeAssessor(raises=exc), query_deadline_s=60.0)
    t = 0.0
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=t)
    while step.state is NavState.WAITING and t < 100.0:
        t += 0.5
        step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=t)
    assert step.state is NavState.INTERVENTION
    assert step.intervention is not None and step.intervention.reason == "assessor-failed"
    rec = step.queries[0]
    assert rec.failed and rec.cls == "no-go" and rec.tau == 1.0 and rec.scores is None
    if isinstance(exc, AssessorTimeout):
        assert "deadline" in (rec.error or "")
    else:
        assert type(exc).__name__ in (rec.error or "")
    assert navi.held_s == pytest.approx(held)
    assert step.costmap is not None and step.costmap.lookup(np.array([[9.0, 0.0]]))["lethal"].all()


def test_late_answer_after_a_takeover_is_ignored_and_logged() -> None:
    fake = FakeAssessor(scores=(0.1, 0.1, 0.1), latency_s=30.0)
    navi, _ = make(assessor=fake, query_deadline_s=60.0)
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    # The operator takes over while the answer is in flight (e.g. a person walked up).
    req = navi.request_intervention((2.0, 0.0, 0.0), 5.0, reason="stuck")
    assert req.reason == "stuck" and navi.state is NavState.INTERVENTION
    assert navi.memory.get("r1") is None  # abandoned: it no longer holds or clears anything
    navi.resume((12.0, 0.0, 0.0), t_s=40.0)  # the answer came at t = 30 s, after the handover
    late = [e for e in navi.events if e.kind == "late-answer"]
    assert len(late) == 1 and late[0].data["region_id"] == "r1"
    assert not any(e.kind == "query" for e in navi.events) and navi.memory.answered() == []
    with pytest.raises(NavigationError, match="accepted"):
        navi.request_intervention((2.0, 0.0, 0.0), 41.0, reason="bored")


def test_region_grown_beyond_what_was_shown_is_asked_again_never_inherited() -> None:
    fake = FakeAssessor(scores=(0.1, 0.1, 0.1), latency_s=1.0)
    # The growth rule alone (re-examination, which asks about the new cells at once, is below).
    navi, _ = make(assessor=fake, reexamine_cleared=False)
    extra: list[float] = []

    def costmapper(scan: PointCloud, sensor_pose: Any) -> Costmap:
        cm = fake_costmapper(scan, sensor_pose)
        X, Y = cm.cell_centers()
        for x1 in extra:  # the patch seen deeper: lethal from x 10 to x1
            grow = (X >= 10.0) & (x1 >= X) & (np.abs(Y) <= 4.0)
            cm.lethal[grow], cm.cost[grow] = True, 1.0
        return cm

    navi.costmapper = costmapper
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=1.0)
    assert navi.memory.get("r1").cls == "clear" and navi.queries == 1
    extra.append(13.0)  # 8..13 m: more than twice the 8..10 m that was asked about
    step = navi.tick(SCAN, (2.5, 0.0, 0.0), pose6(2.5), t_s=2.0)
    assert navi.queries == 2 and step.submitted == ["r2"] and navi.memory.get("r2").reasked
    assert step.state is NavState.WAITING  # the new part keeps its geometry until the answer
    step = navi.tick(SCAN, (2.5, 0.0, 0.0), pose6(2.5), t_s=3.0)
    assert step.state is NavState.NOMINAL and navi.memory.get("r1").asked_again
    # r1 is not asked about a second time: its growth is r2's now
    step = navi.tick(SCAN, (3.0, 0.0, 0.0), pose6(3.0), t_s=4.0)
    assert navi.queries == 2 and step.state is NavState.NOMINAL
    extra.append(16.0)  # seen from x = 6 it reaches 16 m, beyond what r2 was shown: asked again
    step = navi.tick(SCAN, (6.0, 0.0, 0.0), pose6(6.0), t_s=5.0)
    assert navi.queries == 3 and step.submitted == ["r3"] and step.state is NavState.WAITING
    step = navi.tick(SCAN, (6.0, 0.0, 0.0), pose6(6.0), t_s=6.0)
    assert step.state is NavState.NOMINAL and navi.queries == 3


def test_region_is_forgotten_when_out_of_view() -> None:
    navi, _ = make(assessor=FakeAssessor())
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=8.0)
    assert len(navi.memory) == 1
    navi.tick(SCAN, (25.0, 0.0, 0.0), pose6(25.0), t_s=30.0)  # 20 m map centred at 25: patch gone
    assert len(navi.memory) == 0


def test_route_end_is_done() -> None:
    navi, _ = make(semantic=False)
    step = navi.tick(SCAN, (59.5, 0.0, 0.0), pose6(59.5), t_s=0.0)
    assert step.done and step.state is NavState.DONE and (step.v, step.omega) == (0.0, 0.0)


def test_semantic_needs_an_assessor() -> None:
    cfg = PivotConfig()
    with pytest.raises(NavigationError, match="needs an assessor"):
        Navigator(FakePath(10), cfg, planner=FakePlanner(), tracker=FakeTracker(), costmapper=fake_costmapper)


def _rec(cls: str, tau: float, xy: list[list[float]]) -> AssessmentRecord:
    return AssessmentRecord(
        region_id=cls,
        cls=cls,
        tau=tau,
        cells_xy=np.array(xy, float),
        resolution=1.0,
        polygon=np.array([[0, 0], [1, 0], [1, 1.0]]),
    )


def test_revise_costmap_classes_and_no_go_wins() -> None:
    cm = Costmap.empty(size_x=4.0, size_y=1.0, resolution=1.0, center=(2.0, 0.5), cost=0.2)
    cm.lethal[0, :] = True
    cm.cost[0, :] = 1.0
    cm.cost[0, 3] = 0.2
    cm.lethal[0, 3] = False
    recs = [
        _rec("clear", 0.3, [[0.5, 0.5], [2.5, 0.5], [3.5, 0.5]]),
        _rec("caution", 0.6, [[1.5, 0.5]]),
        _rec("no-go", 0.9, [[2.5, 0.5]]),
    ]
    out, caution = revise_costmap(cm, recs, caution_cost=0.85)
    assert out.lethal[0].tolist() == [False, False, True, False]
    assert out.cost[0].tolist() == pytest.approx([0.3, 0.85, 1.0, 0.2])
    assert caution[0].tolist() == [False, True, False, False]
    assert cm.lethal[0, 0]  # the geometric map is left alone


def test_robot_frame_cloud_levels_and_rotates() -> None:
    cloud = PointCloud.from_columns(np.array([[1.0, 0.0, 0.0]], np.float32))
    yaw = np.pi / 2
    out = robot_frame_cloud(cloud, [3.0, 4.0, 1.0, 0.0, 0.0, yaw], (3.0, 4.0, yaw), lidar_height=0.95)
    # sensor looks along +y of odom; the point is 1 m ahead of the robot, 0.95 m above the ground
    assert out.xyz[0].tolist() == pytest.approx([1.0, 0.0, 0.95], abs=1e-6)
    assert out.frame_id == "base_link"


def test_registered_fake_assessor_drives_the_navigator() -> None:
    from pivot_nav.semantic import available_assessors, make_assessor, register_assessor

    register_assessor("test-fake-nav", lambda cfg, **kw: FakeAssessor(scores=(0.1, 0.1, 0.1)))
    assert "test-fake-nav" in available_assessors()
    cfg = PivotConfig()
    cfg.navigation.roi_strip_m = 3.0  # the fake planner's whole corridor, as in make()
    cfg.navigation.query_ahead_m = 0.0  # stop-and-ask, as in make(): the event count below
    navi = Navigator(
        FakePath(60.0),
        cfg,
        assessor=make_assessor("test-fake-nav", cfg.semantic),
        planner=FakePlanner(),
        tracker=FakeTracker(),
        costmapper=fake_costmapper,
    )
    navi.clock = ManualClock()
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=8.0)
    assert step.queries[0].tau == pytest.approx(fuse(FakeAssessor(scores=(0.1, 0.1, 0.1)).assess(None)))
    assert step.state is NavState.NOMINAL
    assert navi.events_jsonl().count("\n") == 6


@pytest.mark.parametrize("every_s", [10.0, 0.0])
def test_a_held_robot_plans_again_when_due_moved_or_answered(every_s: float) -> None:
    """While WAITING and still, planning repeats every hold_replan_s; moving plans at once."""
    fake = FakeAssessor(scores=(0.3, 0.2, 0.1), latency_s=40.0)
    navi, planner = make(assessor=fake, hold_replan_s=every_s)
    assert navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0).state is NavState.WAITING
    planned, wanted = [], []
    for t in (2.5, 5.0, 7.5, 10.0, 12.5):
        calls = len(planner.calls)
        wanted.append(navi.wants_scan((2.0, 0.0, 0.0), t))
        step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=t)
        assert step.state is NavState.WAITING and step.waiting_for == ("r1",)
        assert (step.v, step.omega) == (0.0, 0.0)
        planned.append(len(planner.calls) > calls)
    # Paced: only the tick 10 s after the last planning tick plans; unpaced: every tick.
    assert planned == ([False, False, False, True, False] if every_s else [True] * 5)
    assert wanted == planned  # a simulator need not render the scans of the ticks that skip
    # A robot pushed 0.2 m (still held) plans at once.
    calls = len(planner.calls)
    navi.tick(SCAN, (2.2, 0.0, 0.0), pose6(2.2), t_s=13.0)
    assert len(planner.calls) > calls
    # The answer coming in plans at once too, and the robot drives on.
    step = navi.tick(SCAN, (2.2, 0.0, 0.0), pose6(2.2), t_s=40.0)
    assert step.state is NavState.NOMINAL and len(step.queries) == 1 and navi.held_s == pytest.approx(40.0)


def test_near_field_memory_keeps_a_low_obstacle_the_lidar_loses_close_by() -> None:
    """Lethal cells stay lethal within the near field (no ground seen there); farther out and
    after a reset every scan decides afresh."""
    from pivot_nav.navigation.revision import NearFieldMemory

    def scan_map(sensor_x: float, lethal_x: tuple[float, ...]) -> Costmap:
        cm = Costmap.empty(size_x=20.0, size_y=20.0, resolution=0.2, center=(sensor_x, 0.0), cost=0.1)
        for x in lethal_x:
            i, j = cm.world_to_cell(np.array([[x, 0.0]]))
            cm.lethal[i, j], cm.cost[i, j] = True, 1.0
        return cm

    mem = NearFieldMemory(2.5)
    # 3 m ahead the branch is seen (and a noisy cell 8 m ahead); 1.4 m ahead it reads as ground
    # (sensor moves by whole cells here, so the remembered cell lands exactly on its own).
    first = mem.merge(scan_map(0.0, (3.0, 8.0)), pose6(0.0))
    assert first.lethal.sum() == 2
    close = mem.merge(scan_map(1.6, ()), pose6(1.6))
    i, j = close.world_to_cell(np.array([[3.0, 0.0], [8.0, 0.0]]))
    assert close.lethal[i, j].tolist() == [True, False]  # 1.4 m away: kept; 6.4 m: the scan decides
    assert close.cost[i[0], j[0]] == 1.0 and close.meta["near_field_kept"] == 1
    # Still in the near field one scan later: the memory chains.
    again = mem.merge(scan_map(2.0, ()), pose6(2.0))
    assert again.lethal[again.world_to_cell(np.array([[3.0, 0.0]]))].all()
    # Behind the sensor by more than the near field: gone.
    past = mem.merge(scan_map(6.0, ()), pose6(6.0))
    assert not past.lethal.any()
    # A reset (takeover) forgets; radius 0 turns it off.
    mem.merge(scan_map(0.0, (3.0,)), pose6(0.0))
    mem.reset()
    assert not mem.merge(scan_map(1.6, ()), pose6(1.6)).lethal.any()
    off = NearFieldMemory(0.0)
    off.merge(scan_map(0.0, (3.0,)), pose6(0.0))
    assert not off.merge(scan_map(1.6, ()), pose6(1.6)).lethal.any()


def test_the_walls_of_a_narrow_passage_are_two_regions_not_one_across_the_way() -> None:
    """A cut through the walls either side of a narrow passage (their inflation closes it) has
    no lethal cell on the path. Its hull covered the way between them: the VLM was shown two
    walls, answered no-go, and the region closed the passage (a hedge passage was stopped at
    its walls). Each side is its own region now; the way between them is in neither."""
    from pivot_nav.navigation.roi import RoiGeometry

    cfg = PivotConfig()
    geometry = RoiGeometry.from_config(FakePath(30.0), cfg)
    cm = Costmap.empty(size_x=20.0, size_y=20.0, resolution=0.2, center=(5.0, 0.0), cost=0.1)
    X, Y = cm.cell_centers()
    walls = (X >= 10.0) & (X <= 14.0) & (np.abs(Y) >= 1.7) & (np.abs(Y) <= 2.0)
    cm.lethal[walls] = True
    cut = walls & (X <= 10.2)
    box = np.array([[9.9, -2.1], [10.3, -2.1], [10.3, 2.1], [9.9, 2.1]])
    result = NoPath(cut, np.zeros((0, 2), np.int64), [box], elapsed_ms=1.0, reason="cut")
    rois = geometry.rois(0.0, cm, result)
    assert len(rois) == 2
    assert sorted(np.sign(r[:, 1]).mean() for r in rois) == [-1.0, 1.0]  # one per side
    way = np.array([[10.1, 0.0], [10.1, 1.0], [10.1, -1.0]])
    assert not any(cm.polygon_mask(r)[cm.world_to_cell(way)].any() for r in rois)
    # one wall beside the path keeps its whole region (as far as the corridor reaches)
    cm.lethal[walls & (Y < 0)] = False
    side = np.array([[9.9, 1.6], [10.3, 1.6], [10.3, 2.1], [9.9, 2.1]])
    one = geometry.rois(0.0, cm, NoPath(cut & (Y > 0), np.zeros((0, 2), np.int64), [side], 1.0, "cut"))
    assert len(one) == 1 and one[0][:, 1].min() >= 1.5 and one[0][:, 0].max() >= 12.5


def test_a_failed_replan_asks_about_the_corridor_before_calling_a_human(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every region of the failure reads traversable and still no path: what else closes the way
    (a closed door at the window's end, beyond the brush cut the search reported) is asked about
    before a human is called, once per failure and past its query cap (the brush had taken it),
    and the stop is then named after it. A human was called on the brush, and the door not yet
    asked about made it a false positive."""
    from pivot_nav.navigation.records import NavStep

    for answer in ("no-go", "clear"):
        navi, _ = make()
        level, cm, scene = _at_origin(navi)
        X, Y = cm.cell_centers()
        brush = (X >= 4.0) & (X <= 4.6) & (np.abs(Y) <= 2.0)
        cm.lethal[brush] = True
        box = np.array([[3.9, -2.1], [4.7, -2.1], [4.7, 2.1], [3.9, 2.1]])
        answered = level.ask(scene, box, brush, NavStep.start(navi.state, cm), purpose="stop")
        answered.cls, answered.tau = "clear", 0.3
        cut = NoPath(brush, np.zeros((0, 2), np.int64), [box], elapsed_ms=1.0, reason="cut")
        monkeypatch.setattr(navi.nominal, "run", lambda *a, cut=cut, **k: cut)
        level.event_queries = navi.nav.max_queries_per_event  # the brush took this failure's queries

        step = navi._semantic(NavStep.start(navi.state, cm), scene, cut)
        assert step.state is NavState.WAITING and step.intervention is None and step.v == 0.0
        (door,) = [navi.memory.get(r) for r in step.waiting_for]
        assert door.pending and door.cells_xy[:, 0].min() >= 7.5  # the patch at x 8-10, not the brush
        door.cls, door.tau = answer, 0.95 if answer == "no-go" else 0.3
        step = navi._semantic(NavStep.start(navi.state, cm), scene, cut)
        assert step.intervention is not None and navi.queries == 2
        if answer == "no-go":
            assert step.intervention.reason == "no-go" and door.region_id in step.intervention.region_ids
        else:  # nothing is left to ask: a human is called
            assert step.intervention.reason == "semantic-replan-failed"


def test_new_lethal_cells_inside_a_cleared_region_are_asked_about_not_lifted() -> None:
    """Re-examination: cells lethal now, not when the region was asked, stay lethal until asked."""
    fake = FakeAssessor(scores=(0.1, 0.1, 0.1), latency_s=1.0)
    navi, _ = make(assessor=fake)
    extra: list[float] = []

    def costmapper(scan: PointCloud, sensor_pose: Any) -> Costmap:
        cm = fake_costmapper(scan, sensor_pose)
        X, Y = cm.cell_centers()
        for x1 in extra:
            grow = (X >= 10.0) & (x1 >= X) & (np.abs(Y) <= 4.0)
            cm.lethal[grow], cm.cost[grow] = True, 1.0
        return cm

    navi.costmapper = costmapper
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=1.0)
    assert navi.memory.get("r1").cls == "clear" and navi.queries == 1
    extra.append(10.6)  # new lethal cells just beyond the old ones, inside r1's margin
    step = navi.tick(SCAN, (2.5, 0.0, 0.0), pose6(2.5), t_s=2.0)
    assert navi.queries == 2 and step.submitted == ["r2"] and navi.memory.get("r2").reexamines == "r1"
    assert step.state is NavState.WAITING  # held until the answer about the new cells is in
    step = navi.tick(SCAN, (2.5, 0.0, 0.0), pose6(2.5), t_s=3.0)
    assert step.state is NavState.NOMINAL and navi.queries == 2  # answered clear: lifted, not asked again
    # The same map with the rule off: r1's answer lifts the new cells at once, nothing is asked.
    navi_off, _ = make(assessor=FakeAssessor(scores=(0.1, 0.1, 0.1), latency_s=1.0), reexamine_cleared=False)
    navi_off.costmapper = costmapper
    extra.clear()
    navi_off.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
    navi_off.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=1.0)
    extra.append(10.6)
    step = navi_off.tick(SCAN, (2.5, 0.0, 0.0), pose6(2.5), t_s=2.0)
    assert navi_off.queries == 1 and step.state is NavState.NOMINAL
