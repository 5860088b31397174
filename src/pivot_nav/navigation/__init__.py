"""The two-level navigator (geometry nominal, semantic fallback, human last) and the tracker.

Parts, by name: :mod:`~pivot_nav.navigation.navigator` (the state machine),
:mod:`~pivot_nav.navigation.records` (steps, events, interventions, assessments),
:mod:`~pivot_nav.navigation.roi` (regions, hulls, the corridor strip),
:mod:`~pivot_nav.navigation.revision` (the semantic costmap, footprint check),
:mod:`~pivot_nav.navigation.memory` (remembered regions: match, extend, forget),
:mod:`~pivot_nav.navigation.queries` (queries in flight, deadlines),
:mod:`~pivot_nav.navigation.clock` (injected time), :mod:`~pivot_nav.navigation.tracker`.
"""

from __future__ import annotations

from typing import Any

from pivot_nav.navigation.clock import Clock, ManualClock, WallClock
from pivot_nav.navigation.memory import SemanticMemory
from pivot_nav.navigation.navigator import Navigator
from pivot_nav.navigation.nominal import PlannerLike, TrackerLike
from pivot_nav.navigation.records import (
    AssessClass,
    AssessmentRecord,
    EventKind,
    InterventionReason,
    InterventionRequest,
    NavEvent,
    NavigationError,
    NavState,
    NavStep,
)
from pivot_nav.navigation.revision import revise_costmap
from pivot_nav.navigation.roi import group_regions, robot_frame_cloud

__all__ = [
    "AssessClass",
    "AssessmentRecord",
    "Clock",
    "EventKind",
    "InterventionReason",
    "InterventionRequest",
    "ManualClock",
    "NavEvent",
    "NavState",
    "NavStep",
    "NavigationError",
    "Navigator",
    "PlannerLike",
    "SemanticMemory",
    "Tracker",
    "TrackerCommand",
    "TrackerLike",
    "WallClock",
    "group_regions",
    "revise_costmap",
    "robot_frame_cloud",
]


def __getattr__(name: str) -> Any:
    # The tracker lives in its own module; load it on first use only.
    if name in ("Tracker", "TrackerCommand"):
        from pivot_nav.navigation import tracker

        return getattr(tracker, name)
    raise AttributeError(f"module 'pivot_nav.navigation' has no attribute {name!r}")
