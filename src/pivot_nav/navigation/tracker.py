"""Pure-pursuit path tracker: turns a :class:`~pivot_nav.planning.Plan` into (v, omega) commands.

Each call finds the plan point nearest the robot, takes the point ``lookahead_m`` further along
the plan, and steers on the arc through it (curvature 2 y / L^2 in the robot frame). Speed is
the least of the cruise speed, the caller's limit, the platform limit, the yaw-rate limit on
that arc and a ramp-down over the last ``slowdown_m`` of the plan; a target behind the robot
turns it in place. ``done`` is set within ``goal_tolerance_m`` of the plan's end.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from pivot_nav.config.navigation import NavigationConfig, TrackerConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.planning import Plan, PlanningError

__all__ = ["Tracker", "TrackerCommand", "TrackerConfig"]


class TrackerCommand(NamedTuple):
    """A velocity command: forward speed (m/s), yaw rate (rad/s, +left), and whether the plan is done."""

    v: float
    omega: float
    done: bool


class Tracker:
    """Pure pursuit on a plan, with speed limits.

    Args:
        robot: platform limits (max_speed, max_yaw_rate).
        cfg: navigation settings (lookahead_m, cruise_speed).
        tracker: further tracker settings (defaults when None).
    """

    def __init__(
        self, robot: RobotConfig, cfg: NavigationConfig, tracker: TrackerConfig | None = None
    ) -> None:
        self.robot = robot
        self.cfg = cfg
        self.tcfg = tracker if tracker is not None else TrackerConfig()

    def command(self, pose: Any, plan: Plan, *, speed_limit: float | None = None) -> TrackerCommand:
        """The command that follows ``plan`` from ``pose`` (x, y, yaw in the plan's frame).

        Raises:
            PlanningError: a non-finite pose or speed limit, or a plan without points.
        """
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(-1)[:3])
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise PlanningError(f"tracker pose must be finite (x, y, yaw), got {pose!r}")
        if speed_limit is not None and not (math.isfinite(speed_limit) and speed_limit >= 0):
            raise PlanningError(f"speed_limit must be a finite number >= 0, got {speed_limit!r}")
        xy = np.asarray(plan.xy, dtype=np.float64)
        if xy.ndim != 2 or len(xy) == 0:
            raise PlanningError("the plan has no points to track")
        seg = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        k = int(np.argmin(np.hypot(xy[:, 0] - x, xy[:, 1] - y)))
        remaining = float(s[-1] - s[k]) + float(np.hypot(xy[k, 0] - x, xy[k, 1] - y)) * (k == len(xy) - 1)
        end_dist = float(np.hypot(xy[-1, 0] - x, xy[-1, 1] - y))
        if end_dist <= self.tcfg.goal_tolerance_m or (
            k == len(xy) - 1 and end_dist <= self.cfg.lookahead_m * 0.5
        ):
            return TrackerCommand(0.0, 0.0, True)
        s_target = s[k] + self.cfg.lookahead_m
        tx = float(np.interp(s_target, s, xy[:, 0]))
        ty = float(np.interp(s_target, s, xy[:, 1]))
        c, sn = math.cos(yaw), math.sin(yaw)
        lx = c * (tx - x) + sn * (ty - y)
        ly = -sn * (tx - x) + c * (ty - y)
        dist2 = lx * lx + ly * ly
        w_max = self.robot.max_yaw_rate
        v_cap = min(self.cfg.cruise_speed, self.robot.max_speed)
        if speed_limit is not None:
            v_cap = min(v_cap, speed_limit)
        if dist2 < 1e-12:
            return TrackerCommand(0.0, 0.0, False)
        bearing = math.atan2(ly, lx)
        if abs(bearing) > math.radians(self.tcfg.turn_in_place_deg):
            return TrackerCommand(0.0, math.copysign(w_max, bearing), False)
        kappa = 2.0 * ly / dist2
        v = v_cap
        if abs(kappa) > 1e-9:
            v = min(v, w_max / abs(kappa))
        if self.tcfg.slowdown_m > 0:
            v = min(v, max(self.tcfg.min_speed, v_cap * remaining / self.tcfg.slowdown_m))
        v = max(0.0, min(v, v_cap))
        omega = max(-w_max, min(w_max, v * kappa))
        return TrackerCommand(float(v), float(omega), False)
