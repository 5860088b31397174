"""Typed errors of the planning part."""

from __future__ import annotations

from pivot_nav.errors import PivotError

__all__ = ["PlanningError"]


class PlanningError(PivotError, ValueError):
    """Bad planner input: a malformed taught path, a start outside the corridor, a bad budget."""
