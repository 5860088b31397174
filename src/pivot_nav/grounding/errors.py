"""Typed errors and warnings of the physical-grounding part."""

from __future__ import annotations

from pivot_nav.errors import PivotError

__all__ = [
    "CalibrationError",
    "ClockJumpError",
    "GroundingError",
    "GroundingWarning",
    "InsufficientDataError",
    "PredictionError",
    "SignalError",
]


class GroundingError(PivotError, ValueError):
    """Base class of the grounding errors."""


class SignalError(GroundingError):
    """A signal (battery, IMU, command, odometry) is missing, empty or malformed."""


class ClockJumpError(SignalError):
    """A signal's time runs backwards by more than the allowed reordering (``max_gap_s``)."""


class InsufficientDataError(GroundingError):
    """Too little data: the drive is shorter than one window, or no window survived."""


class CalibrationError(GroundingError):
    """Correlations and weights cannot be computed (too few windows, zero variance, no predictions)
    or a calibration file is malformed."""


class PredictionError(GroundingError):
    """A predictions file or prediction source is malformed."""


class GroundingWarning(UserWarning):
    """Something the user should know that does not stop the computation (e.g. a negative R)."""
