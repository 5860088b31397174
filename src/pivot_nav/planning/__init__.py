"""Planning along the taught path: curvilinear coordinates and the C-BIT* planner.

``TaughtPath`` maps between the odometry frame and (p, q) (arc length, lateral offset with +q
left); ``CBitStar`` plans inside the corridor |q| <= q_max of a window ahead of the robot and
returns a ``Plan`` (its ``source`` says whether BIT* or a fallback found it) or, when lethal
cells cut the corridor, a ``NoPath`` carrying them.
"""

from __future__ import annotations

from pivot_nav.planning.cbitstar import CBitStar
from pivot_nav.planning.errors import PlanningError
from pivot_nav.planning.path import TaughtPath
from pivot_nav.planning.results import NoPath, Plan, PlanSource

__all__ = ["CBitStar", "NoPath", "Plan", "PlanSource", "PlanningError", "TaughtPath"]
