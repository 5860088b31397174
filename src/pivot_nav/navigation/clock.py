"""Where the navigator's time comes from: injected, so no part below ``sim`` knows it is simulated.

On a robot the clock is the wall clock (or the ROS clock, which follows ``/clock`` under
``use_sim_time``); in the simulator it is the simulator's clock, advanced by its steps. The
navigator reads it for the log, for query deadlines and for asking whether an answer is in.
"""

from __future__ import annotations

import math
import time
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "HoldPacer", "ManualClock", "WallClock"]


@runtime_checkable
class Clock(Protocol):
    """A source of time in seconds (monotone for a running robot)."""

    def now(self) -> float:
        """The current time (s)."""
        ...


class WallClock:
    """The host's monotonic clock (s)."""

    def now(self) -> float:
        """``time.monotonic()``."""
        return time.monotonic()


class ManualClock:
    """A clock set by its owner (the simulator, tests).

    Args:
        t_s: the start time (s).
    """

    def __init__(self, t_s: float = 0.0) -> None:
        self.t_s = float(t_s)

    def now(self) -> float:
        """The time last set."""
        return self.t_s

    def set(self, t_s: float) -> None:
        """Move to ``t_s``."""
        self.t_s = float(t_s)

    def advance(self, dt_s: float) -> None:
        """Move forward by ``dt_s``."""
        self.t_s += float(dt_s)


class HoldPacer:
    """How often a robot holding for an answer plans again from a new scan.

    While the robot holds (``WAITING``) and has not moved, a new scan shows what the last one
    showed: ticks in between only take in answers (and deadlines), and the costmap, the plan and
    the blocking regions are worked out again every ``every_s`` seconds, or at once when an
    answer comes in or the robot moved.

    Args:
        every_s: the planning period while held (s); 0: every tick.
        still_m: the robot counts as not moved within this distance (m) ...
        still_rad: ... and this heading change (rad).
    """

    def __init__(self, every_s: float, *, still_m: float = 0.05, still_rad: float = 0.02) -> None:
        self.every_s, self.still_m, self.still_rad = float(every_s), float(still_m), float(still_rad)
        self._anchor: tuple[float, float, float, float] | None = None

    def mark(self, pose: tuple[float, float, float], t_s: float) -> None:
        """A full (planning) tick ended in a hold at ``pose`` at ``t_s``."""
        self._anchor = (float(pose[0]), float(pose[1]), float(pose[2]), float(t_s))

    def may_skip(self, pose: tuple[float, float, float], t_s: float) -> bool:
        """Whether a held tick at ``pose``, ``t_s`` (no answer in) may skip planning."""
        a = self._anchor
        if a is None or self.every_s <= 0 or t_s - a[3] >= self.every_s:
            return False
        turned = abs(math.remainder(float(pose[2]) - a[2], math.tau))
        return (
            math.hypot(float(pose[0]) - a[0], float(pose[1]) - a[1]) < self.still_m
            and turned < self.still_rad
        )
