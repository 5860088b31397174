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
