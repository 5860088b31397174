"""Where the navigator's time comes from: injected, so no part below ``sim`` knows it is simulated.

On a robot the clock is the wall clock (or the ROS clock, which follows ``/clock`` under
``use_sim_time``); in the simulator it is the simulator's clock, advanced by its steps. The
navigator reads it for the log, for query deadlines and for asking whether an answer is in.
"""

from __future__ import annotations

import time
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "ManualClock", "WallClock"]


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
