"""The two-level navigator (geometry nominal, semantic fallback, human last) and the tracker."""

from __future__ import annotations

from typing import Any

from pivot_nav.navigation.navigator import (
    AssessmentRecord,
    InterventionRequest,
    NavEvent,
    NavigationError,
    Navigator,
    NavState,
    NavStep,
    revise_costmap,
    robot_frame_cloud,
)

__all__ = [
    "AssessmentRecord",
    "InterventionRequest",
    "NavEvent",
    "NavState",
    "NavStep",
    "NavigationError",
    "Navigator",
    "Tracker",
    "TrackerCommand",
    "revise_costmap",
    "robot_frame_cloud",
]


def __getattr__(name: str) -> Any:
    # The tracker lives in its own module; load it on first use only.
    if name in ("Tracker", "TrackerCommand"):
        from pivot_nav.navigation import tracker

        return getattr(tracker, name)
    raise AttributeError(f"module 'pivot_nav.navigation' has no attribute {name!r}")
