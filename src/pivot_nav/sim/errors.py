"""Typed errors of the simulator."""

from __future__ import annotations

from pivot_nav.errors import PivotError

__all__ = ["ScenarioError", "SimError"]


class SimError(PivotError, ValueError):
    """A simulator input (pose, command, world query, material) is invalid."""


class ScenarioError(SimError):
    """A scenario name, segment or test kind is unknown or inconsistent."""
