"""The operator model: true/false positive from ground truth and where it hands back."""

from __future__ import annotations

import numpy as np
import pytest

from pivot_nav.config import PivotConfig
from pivot_nav.navigation import InterventionRequest
from pivot_nav.planning import TaughtPath
from pivot_nav.sim.env import SimEnvironment
from pivot_nav.sim.operator import Operator
from pivot_nav.sim.scenario import make_route, make_test_scenario


def _box(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _operator(kind: str) -> Operator:
    sc = make_test_scenario(kind, 0)  # straight 40 m path along +x from the origin
    return Operator(sc, TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64)))


def test_operator_drives_past_the_whole_grass_patch_not_only_the_scanned_part() -> None:
    op = _operator("tall-grass")  # tall grass x in [20, 24.8], |y| <= 5 (traversable)
    near_part = [_box(20.0, 21.0, -1.0, 1.0)]
    assert op.necessary(near_part, p_m=12.0, block_end_m=21.0) is False  # a false positive
    assert op.obstacle_end(near_part, p_m=12.0, block_end_m=21.0) == pytest.approx(24.8, abs=0.06)
    assert op.handover_p(12.0, op.obstacle_end(near_part, p_m=12.0, block_end_m=21.0)) == pytest.approx(
        27.8, abs=0.06
    )
    # Without ground truth overlapping the regions, the navigator's block end stands.
    assert op.obstacle_end([_box(30.0, 31.0, -1.0, 1.0)], p_m=25.0, block_end_m=31.0) == 31.0


def test_operator_door_is_a_true_positive_and_corridor_without_regions() -> None:
    op = _operator("door")  # closed door x in [19.96, 20.04], |y| <= 1.15
    door = [_box(19.8, 20.2, -1.0, 1.0)]
    assert op.necessary(door, p_m=15.0, block_end_m=20.2) is True
    # A region of costmap cells ends up to a cell short of the face it outlines: that stop at
    # the door is still true; one that ends half a metre short is not about the door.
    assert op.necessary([_box(18.0, 19.85, -1.0, 1.0)], p_m=15.0, block_end_m=19.85) is True
    assert op.necessary([_box(18.0, 19.4, -1.0, 1.0)], p_m=15.0, block_end_m=19.4) is False
    assert op.obstacle_end(door, p_m=15.0, block_end_m=20.2) == pytest.approx(20.2)
    # A stuck robot reports no regions: the corridor ahead up to block_end is asked.
    assert op.necessary([], p_m=18.5, block_end_m=20.5) is True
    assert op.necessary([], p_m=10.0, block_end_m=12.0) is False
    assert op.obstacle_end([], p_m=18.5, block_end_m=20.5) == pytest.approx(20.5)


def test_take_over_moves_the_robot_and_counts_time_and_distance() -> None:
    sc = make_test_scenario("tall-grass", 0)
    path = TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64))
    op = Operator(sc, path, reaction_s=10.0, speed=0.8)
    env = SimEnvironment(sc, PivotConfig(), seed=0)
    env.reset()
    env.teleport_along_path(12.0, count_distance=False)
    t0, d0 = env.time_s, env.distance_m
    req = InterventionRequest(
        t_s=t0,
        pose=env.pose,
        p_m=12.0,
        reason="no-path",
        regions=[_box(20.0, 21.0, -1.0, 1.0)],
        block_end_m=21.0,
    )
    done = op.take_over(env, req, p_m=12.0)
    rec = done.record
    assert rec.true_positive is False and rec.reason == "no-path"
    assert rec.start_m == 12.0 and rec.end_m == pytest.approx(27.8, abs=0.06)
    assert rec.manual_m == pytest.approx(15.8, abs=0.06)
    assert env.true_pose[0] == pytest.approx(27.8, abs=0.06) and abs(env.true_pose[1]) < 1e-9
    assert env.distance_m - d0 == pytest.approx(15.8, abs=0.06)
    assert env.time_s - t0 == pytest.approx(10.0 + 15.8 / 0.8, abs=0.1)


def test_blockage_in_a_narrow_passage_is_judged_on_the_swept_strip() -> None:
    # The building segment draws its passages, hedges and manikin per seed: take the first seed
    # with a hedged passage and the manikin.
    for seed in range(20):
        sc = make_route(seed, segment="building")
        by_name = {o.name: o for o in sc.obstacles}
        hedges = [n for n in by_name if n.startswith("hedge-")]
        if hedges and "manikin" in by_name:
            break
    else:
        pytest.fail("no seed in 0..19 has both a hedge and the manikin")
    path = TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64))
    op = Operator(sc, path)
    for name, necessary in ((hedges[0], False), ("manikin", True)):
        ob = by_name[name]
        p = float(ob.s_m)
        # The blocking region spans the passage wall to wall, as the planner reports it.
        region = path.to_xy(np.array([p - 0.5, p + 2.5, p + 2.5, p - 0.5]), np.array([-2.0, -2.0, 2.0, 2.0]))
        assert not sc.is_traversable_region(region)  # the walls are inside the region
        assert op.necessary([region], p_m=p - 6.0, block_end_m=p + 2.5) is necessary


def _request(env: SimEnvironment, p: float, regions: list[np.ndarray]) -> InterventionRequest:
    return InterventionRequest(
        t_s=env.time_s, pose=env.pose, p_m=p, reason="no-path", regions=regions, block_end_m=p + 3.0
    )


def _asphalt_operator(**operator: float) -> tuple[TaughtPath, PivotConfig, Operator, SimEnvironment]:
    """A 60 m asphalt scenario, an operator with ``cfg.sim.operator`` fields set, the robot at 10 m."""
    sc = make_test_scenario("asphalt", 0, length=60.0)
    path = TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64))
    cfg = PivotConfig()
    for k, v in operator.items():
        setattr(cfg.sim.operator, k, v)
    op = Operator.from_config(sc, path, cfg)
    env = SimEnvironment(sc, cfg, seed=0)
    env.teleport_along_path(10.0, count_distance=False)
    return path, cfg, op, env


def test_hand_back_rule_check_spacing_consecutive_successes_and_minimum_advance() -> None:
    path, _cfg, op, env = _asphalt_operator(
        check_every_m=2.0, handback_successes=3, min_advance_m=5.0, reaction_s=4.0, speed=0.5
    )
    asked: list[float] = []
    answers = iter([True, False, True, True, True, True])

    def can_plan() -> bool:
        asked.append(env.path_progress()[0])
        return next(answers)

    t0 = env.time_s
    done = op.take_over(env, _request(env, 10.0, []), p_m=10.0, can_plan=can_plan)
    # Asked every 2 m once 5 m were driven: at 16, 18 (no), 20, 22, 24 -> three in a row.
    assert asked == pytest.approx([16.0, 18.0, 20.0, 22.0, 24.0], abs=1e-6)
    assert done.record.manual_m == pytest.approx(14.0) and done.p_end_m == pytest.approx(24.0)
    assert env.time_s - t0 == pytest.approx(4.0 + 14.0 / 0.5, abs=0.05)
    # A robot that never can plan again is driven to the route end: one takeover.
    env.teleport_along_path(30.0, count_distance=False)
    done = op.take_over(env, _request(env, 30.0, []), p_m=30.0, can_plan=lambda: False)
    assert done.p_end_m == pytest.approx(path.length)


def test_a_takeover_through_a_long_stretch_of_tall_grass_is_one_long_intervention() -> None:
    from pivot_nav.config import apply_overrides
    from pivot_nav.config.profiles import profile_overrides
    from pivot_nav.sim.operator import geometric_check

    cfg = apply_overrides(PivotConfig(), profile_overrides("fast"))
    sc = make_route(0, "grass", cfg)
    path = TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64))
    fields = sorted((o for o in sc.obstacles if o.name.startswith("tall-grass")), key=lambda o: o.s_m)
    field = next(o for o in fields if sc.project(o.polygon[len(o.polygon) // 2 - 1])[0] - o.s_m >= 30.0)
    end = sc.project(field.polygon[len(field.polygon) // 2 - 1])[0]
    env = SimEnvironment(sc, cfg, seed=0)
    p0 = field.s_m - 3.0
    env.teleport_along_path(p0, count_distance=False)
    can_plan = geometric_check(env, path, cfg)
    assert can_plan() is False  # the robot's own costmap: tall grass ahead reads as an obstacle
    op = Operator.from_config(sc, path, cfg)
    region = path.to_xy(
        np.array([field.s_m, field.s_m + 2, field.s_m + 2, field.s_m]), np.array([-2.0, -2.0, 2.0, 2.0])
    )
    done = op.take_over(env, _request(env, p0, [region]), p_m=p0, can_plan=can_plan)
    # One takeover, past the whole stretch (the robot cannot plan while grass fills its window).
    assert done.p_end_m > end
    assert done.record.manual_m >= end - p0
    assert done.record.true_positive is False  # tall grass is traversable: a false positive
    assert can_plan() is True


def test_the_operator_never_hands_back_a_robot_touching_a_stopper() -> None:
    sc = make_test_scenario("door", 0)
    path = TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64))
    cfg = PivotConfig()
    cfg.sim.operator.check_every_m = 0.5
    cfg.sim.operator.min_advance_m = 0.5
    op = Operator.from_config(sc, path, cfg)
    env = SimEnvironment(sc, cfg, seed=0)
    env.teleport_along_path(18.5, count_distance=False)
    done = op.take_over(env, _request(env, 18.5, []), p_m=18.5, can_plan=lambda: True)
    # The robot would "plan" anywhere here; the door at 20 m is behind its rear at the handback.
    assert done.p_end_m > 20.0 + 0.5 * cfg.robot.length
    assert not env.robot.collides(env.world, *env.true_pose)


def test_the_hand_back_check_keeps_perceiving_from_the_takeover_start() -> None:
    """A check with a memory is reset when the takeover starts and fed a scan at every step
    before the first question, so what the LiDAR saw on the way is still there when asked."""
    path, cfg, op, env = _asphalt_operator(check_every_m=1.0, min_advance_m=4.0, handback_successes=1)
    log: list[tuple[str, float]] = []

    class Check:
        def reset(self) -> None:
            log.append(("reset", env.path_progress()[0]))

        def observe(self) -> None:
            log.append(("observe", env.path_progress()[0]))

        def __call__(self) -> bool:
            log.append(("ask", env.path_progress()[0]))
            return True

    op.take_over(env, _request(env, 10.0, []), p_m=10.0, can_plan=Check())
    assert [k for k, _ in log] == ["reset", "observe", "observe", "observe", "ask"]
    assert [p for _, p in log[1:]] == pytest.approx([11.0, 12.0, 13.0, 14.0], abs=1e-6)
    # The real check perceives as the navigator does: its local map, whose near field is the
    # navigator's (navigation.near_memory_m); with accumulation off, one scan and the memory of
    # lethal cells.
    from pivot_nav.sim.operator import geometric_check
    from pivot_nav.terrain import LocalMap

    check = geometric_check(env, path, cfg)
    assert isinstance(check.costmapper, LocalMap)
    assert check.costmapper.near_m == cfg.navigation.near_memory_m == 2.5
    assert check.memory.radius_m == 0.0
    single = cfg.model_copy(deep=True)
    single.geometry.accumulate_s = 0.0
    check = geometric_check(env, path, single)
    assert not isinstance(check.costmapper, LocalMap) and check.memory.radius_m == 2.5


def test_the_navigator_hand_back_rule_lets_pivot_go_on_in_tall_grass_but_not_geometry() -> None:
    """Inside a long tall-grass field the geometric check fails; asked as a whole, a PIVOT
    navigator goes on (it asks the VLM and holds, or plans on what it remembers) while a
    geometry-only navigator has only the geometric check, which fails."""
    from pivot_nav.config import apply_overrides
    from pivot_nav.config.profiles import profile_overrides
    from pivot_nav.navigation import ManualClock, Navigator, NavState
    from pivot_nav.sim.closed_loop import ClockedAssessor
    from pivot_nav.sim.operator import NavigatorCheck, geometric_check
    from pivot_nav.sim.trial import make_trial_assessor

    cfg = apply_overrides(PivotConfig(), profile_overrides("fast"))
    sc = make_route(0, "grass", cfg)
    path = TaughtPath.from_points(np.asarray(sc.taught_path, dtype=np.float64))
    fields = sorted((o for o in sc.obstacles if o.name.startswith("tall-grass")), key=lambda o: o.s_m)
    field = next(o for o in fields if sc.project(o.polygon[len(o.polygon) // 2 - 1])[0] - o.s_m >= 30.0)
    env = SimEnvironment(sc, cfg, seed=0)
    env.teleport_along_path(field.s_m + 5.0, count_distance=False)
    answers = {}
    for method in ("geometry", "pivot"):
        clock = ManualClock()
        pcfg = cfg.model_copy(deep=True)
        pcfg.navigation.semantic = method == "pivot"
        assessor = ClockedAssessor(make_trial_assessor(sc, pcfg, seed=0)) if method == "pivot" else None
        nav = Navigator(path, pcfg, assessor=assessor, semantic=method == "pivot", clock=clock)
        geometric = geometric_check(env, path, pcfg)
        assert geometric() is False  # the grass reads as an obstacle on the geometric costmap
        check = NavigatorCheck(geometric, nav, clock)
        answers[method] = (check(), nav.state, nav.queries)
        nav.close()
    assert answers["geometry"][0] is False and answers["geometry"][2] == 0  # the geometric check alone
    ok, state, queries = answers["pivot"]
    assert ok is True and state in (NavState.WAITING, NavState.NOMINAL) and queries >= 1
