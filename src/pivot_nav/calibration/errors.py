"""Typed errors of the calibration part."""

from __future__ import annotations

from pivot_nav.grounding.errors import GroundingError

__all__ = ["CalibrateError", "ScanError"]


class CalibrateError(GroundingError):
    """A calibration run cannot proceed (no bag counted, no assessor for a live run)."""


class ScanError(CalibrateError):
    """The bag's LiDAR scans are missing, ambiguous or unusable for the window queries."""
