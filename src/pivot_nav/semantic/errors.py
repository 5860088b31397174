"""Typed errors of the semantic assessor.

The navigator treats every one of them as "no-go": an assessor never guesses a score.
"""

from __future__ import annotations

from pivot_nav.errors import PivotError

__all__ = ["AssessmentError", "AssessorTimeout", "CalibrationError", "QueryError"]


class QueryError(PivotError, ValueError):
    """A query is malformed: bad ROI polygon or mask, mismatched lengths, empty cloud."""


class AssessmentError(PivotError, RuntimeError):
    """The assessor could not produce a valid assessment.

    Attributes:
        raw: the raw response text when one was received (None otherwise), so a caller can
            log what the model actually said.
        attempts: how many HTTP attempts were made (0 when none was).
    """

    def __init__(self, message: str, *, raw: str | None = None, attempts: int = 0) -> None:
        super().__init__(message)
        self.raw = raw
        self.attempts = attempts


class AssessorTimeout(AssessmentError, TimeoutError):  # noqa: N818 - the contract's name
    """A request timed out, or the total deadline of a query passed, before a valid answer."""


class CalibrationError(PivotError, ValueError):
    """A calibration file is missing, unreadable or has no valid ``weights`` mapping."""
