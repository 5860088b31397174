"""Normalisation of the physical metrics to [0, 1], fitted on a data set and reusable.

``minmax`` maps [min, max] of the fitted data to [0, 1]; ``percentile`` maps the
[lo, hi] percentiles (default 5th and 95th) to [0, 1], robust to outliers. Values outside are
clipped. A scaler fitted on constant data (hi == lo) maps everything to 0.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.errors import CalibrationError

__all__ = ["Scaler"]


@dataclass(frozen=True)
class Scaler:
    """x -> clip((x - lo) / (hi - lo), 0, 1)."""

    kind: str
    lo: float
    hi: float

    @classmethod
    def fit(
        cls, values: NDArray[Any], *, kind: str = "minmax", percentiles: tuple[float, float] = (5.0, 95.0)
    ) -> Scaler:
        """Fit on the finite entries of ``values``.

        Raises:
            CalibrationError: no finite value, or an unknown kind.
        """
        v = np.asarray(values, dtype=np.float64)
        v = v[np.isfinite(v)]
        if v.size == 0:
            raise CalibrationError("cannot fit a scaler: no finite value")
        if kind == "minmax":
            return cls(kind, float(v.min()), float(v.max()))
        if kind == "percentile":
            lo, hi = np.percentile(v, percentiles)
            return cls(kind, float(lo), float(hi))
        raise CalibrationError(f"unknown scaler kind {kind!r}; accepted: minmax, percentile")

    def transform(self, values: NDArray[Any]) -> NDArray[np.float64]:
        """Scaled and clipped values (NaN stays NaN)."""
        v = np.asarray(values, dtype=np.float64)
        span = self.hi - self.lo
        if not span > 0:
            return np.where(np.isfinite(v), 0.0, np.nan)
        out: NDArray[np.float64] = np.clip((v - self.lo) / span, 0.0, 1.0)
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for YAML."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "scaler") -> Scaler:
        """Inverse of :meth:`to_dict`.

        Raises:
            CalibrationError: fields missing or not numbers.
        """
        try:
            s = cls(str(data["kind"]), float(data["lo"]), float(data["hi"]))
        except (KeyError, TypeError, ValueError):
            raise CalibrationError(f"{where} must be a mapping with kind, lo, hi; got {data!r}") from None
        if s.kind not in ("minmax", "percentile") or not (np.isfinite(s.lo) and np.isfinite(s.hi)):
            raise CalibrationError(
                f"{where}: kind must be minmax or percentile and lo, hi finite; got {data!r}"
            )
        return s
