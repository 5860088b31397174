"""Pure-pursuit tracker: known commands on straight and curved plans, limits, done."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pivot_nav.config import NavigationConfig, RobotConfig
from pivot_nav.navigation.tracker import Tracker, TrackerCommand
from pivot_nav.planning import Plan, PlanningError


def _plan(xy: np.ndarray) -> Plan:
    d = np.diff(xy, axis=0)
    yaw = np.r_[np.arctan2(d[:, 1], d[:, 0]), np.arctan2(d[-1, 1], d[-1, 0])]
    return Plan(
        xy=xy, yaw=yaw, pq=xy.copy(), cost=1.0, length=1.0, first_solution_ms=0, elapsed_ms=0, iterations=0
    )


STRAIGHT = _plan(np.c_[np.linspace(0, 10, 201), np.zeros(201)])
TRACK = Tracker(RobotConfig(), NavigationConfig(lookahead_m=1.5, cruise_speed=1.0))


def test_on_a_straight_plan_drives_straight_at_cruise_speed() -> None:
    cmd = TRACK.command((0.0, 0.0, 0.0), STRAIGHT)
    assert cmd == TrackerCommand(1.0, 0.0, False)


def test_lateral_offset_steers_back_on_the_pure_pursuit_arc() -> None:
    cmd = TRACK.command((2.0, 0.5, 0.0), STRAIGHT)
    # Target 1.5 m ahead along the plan from the nearest point (2, 0): (3.5, 0) -> robot frame (1.5, -0.5).
    kappa = 2 * -0.5 / (1.5**2 + 0.5**2)
    assert cmd.omega == pytest.approx(cmd.v * kappa)
    assert cmd.v == pytest.approx(min(1.0, 1.0 / abs(kappa)))
    assert cmd.omega < 0


def test_speed_limit_and_yaw_rate_limit() -> None:
    assert TRACK.command((0.0, 0.0, 0.0), STRAIGHT, speed_limit=0.4).v == pytest.approx(0.4)
    th = np.linspace(0, math.pi, 200)
    tight = _plan(np.c_[0.8 * np.sin(th), 0.8 * (1 - np.cos(th))])
    cmd = Tracker(RobotConfig(max_yaw_rate=0.5), NavigationConfig(lookahead_m=0.5)).command(
        (0.0, 0.0, 0.0), tight
    )
    assert abs(cmd.omega) <= 0.5 + 1e-12
    assert cmd.omega > 0


def test_turns_in_place_when_the_plan_is_behind() -> None:
    cmd = TRACK.command((0.0, 0.0, math.pi), STRAIGHT)
    assert cmd.v == 0.0 and abs(cmd.omega) == pytest.approx(RobotConfig().max_yaw_rate)


def test_slows_down_near_the_end_and_reports_done() -> None:
    near = TRACK.command((9.5, 0.0, 0.0), STRAIGHT)
    assert near.v == pytest.approx(0.5)
    assert TRACK.command((9.9, 0.0, 0.0), STRAIGHT).done


def test_bad_input() -> None:
    with pytest.raises(PlanningError, match="finite"):
        TRACK.command((np.nan, 0.0, 0.0), STRAIGHT)
    with pytest.raises(PlanningError, match="speed_limit"):
        TRACK.command((0.0, 0.0, 0.0), STRAIGHT, speed_limit=-1.0)
