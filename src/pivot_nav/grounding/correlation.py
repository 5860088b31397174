"""Pearson correlation per modality and the paper's weights w_i = R_i^2 / sum R^2 (section III-C).

A negative R means the prediction runs against the measurement; the paper's formula assumes
positive correlations, so such a modality gets weight 0 and a :class:`GroundingWarning`. A
modality without data (e.g. no battery) gets weight 0 and the weights are renormalised over
the others. Fewer than 3 paired windows, zero variance, or no usable modality at all raise
:class:`CalibrationError`: weights are never NaN.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.errors import CalibrationError, GroundingWarning

__all__ = [
    "MODALITIES",
    "PAPER_R2",
    "PAPER_WEIGHTS",
    "Correlation",
    "pearson",
    "weights_from_r",
    "weights_from_r2",
]

MODALITIES = ("power", "vibration", "slip")
PAPER_R2 = {"power": 0.74, "vibration": 0.67, "slip": 0.57}
PAPER_WEIGHTS = {"power": 0.37, "vibration": 0.34, "slip": 0.29}


@dataclass(frozen=True)
class Correlation:
    """Pearson R, R^2, two-sided p-value and number of paired windows of one modality."""

    r: float
    r2: float
    p_value: float
    n: int


def pearson(pred: NDArray[Any], meas: NDArray[Any], *, what: str = "modality") -> Correlation:
    """Pearson correlation of the finite pairs of ``pred`` and ``meas``.

    Raises:
        CalibrationError: fewer than 3 finite pairs, or zero variance in either.
    """
    from scipy.stats import pearsonr

    x = np.asarray(pred, dtype=np.float64)
    y = np.asarray(meas, dtype=np.float64)
    ok = np.isfinite(x) & np.isfinite(y)
    n = int(ok.sum())
    if n < 3:
        raise CalibrationError(
            f"{what}: {n} window(s) with both a prediction and a measurement; need at least 3"
        )
    x, y = x[ok], y[ok]
    for arr, name in ((x, "predictions"), (y, "measurements")):
        if float(np.ptp(arr)) == 0.0:
            raise CalibrationError(
                f"{what}: the {name} are constant ({arr[0]:g}) over {n} windows; R is undefined"
            )
    res = pearsonr(x, y)
    r = float(res.statistic)
    return Correlation(r, r * r, float(res.pvalue), n)


def weights_from_r(r: Mapping[str, float | None]) -> tuple[dict[str, float], list[str]]:
    """Weights R_i^2 / sum R^2 over the modalities with a positive R; returns (weights, warnings).

    ``r`` maps modality to Pearson R (None: not available).

    Raises:
        CalibrationError: no modality has a positive R.
    """
    notes: list[str] = []
    sq: dict[str, float] = {}
    for m in MODALITIES:
        v = r.get(m)
        if v is None or not np.isfinite(v):
            sq[m] = 0.0
            continue
        if v < 0:
            msg = (
                f"{m}: R = {v:.3f} is negative (the prediction runs against the measurement); its weight is 0"
            )
            warnings.warn(msg, GroundingWarning, stacklevel=2)
            notes.append(msg)
            sq[m] = 0.0
            continue
        sq[m] = float(v) ** 2
    return weights_from_r2(sq), notes


def weights_from_r2(r2: Mapping[str, float | None]) -> dict[str, float]:
    """Weights w_i = R_i^2 / sum R^2; the paper's R^2 = 0.74, 0.67, 0.57 give 0.37, 0.34, 0.29.

    Raises:
        CalibrationError: the R^2 values are negative, not finite, or sum to zero.
    """
    sq = {m: (0.0 if r2.get(m) is None else float(r2[m])) for m in MODALITIES}  # type: ignore[arg-type]
    if not all(np.isfinite(v) and v >= 0 for v in sq.values()):
        raise CalibrationError(f"R^2 values must be finite and non-negative, got {sq}")
    total = sum(sq.values())
    if not total > 0:
        raise CalibrationError(
            f"no modality has a positive correlation (R^2 over positive R: {sq}); weights cannot be formed"
        )
    return {m: sq[m] / total for m in MODALITIES}
