"""The simulator's named choices, defined once: route segments, methods, injected faults.

Each is a ``StrEnum``, so a member compares equal to its string (``Method.PIVOT == "pivot"``)
and serialises as it (run directories, ``runs.csv``, JSON); the CLI lists and checks them from
here.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Fault", "Method", "MethodChoice", "Segment", "SegmentChoice"]


class Segment(StrEnum):
    """A segment of the simulated route (paper IV: building, grass, woods, parking lot)."""

    BUILDING = "building"
    GRASS = "grass"
    WOODS = "woods"
    PARKING_LOT = "parking-lot"


class SegmentChoice(StrEnum):
    """A segment, or ``all`` of them in route order."""

    ALL = "all"
    BUILDING = "building"
    GRASS = "grass"
    WOODS = "woods"
    PARKING_LOT = "parking-lot"


class Method(StrEnum):
    """A navigation method of the study: geometry-only C-BIT*, or PIVOT."""

    GEOMETRY = "geometry"
    PIVOT = "pivot"


class MethodChoice(StrEnum):
    """A method, or ``both`` of them."""

    BOTH = "both"
    GEOMETRY = "geometry"
    PIVOT = "pivot"

    def methods(self) -> list[Method]:
        """The methods this choice stands for, in table order."""
        return list(Method) if self is MethodChoice.BOTH else [Method(self.value)]


class Fault(StrEnum):
    """A fault injected into the simulated VLM endpoint."""

    VLM_TIMEOUT = "vlm-timeout"
    VLM_GARBAGE = "vlm-garbage"
