"""The clear and no-go thresholds of tau, from a calibration drive alone.

Every window of a calibration drive was driven, so every window is evidence of terrain the robot
can traverse; its fused VLM score ``tau`` (paper section III-C) and its measured
reference ``tau_ref`` (the mean of the normalised power, vibration and slip) are all the rule
uses. Nothing in it comes from closed-loop trials. With the ``n`` windows that have both::

    tau ~ a + b * tau_ref                      least squares over the drive's windows
    s   = sqrt(sum(residual^2) / (n - 2))      the VLM's scatter about the physical trend
    clear = Q(tau, q_clear) + k * s            (defaults q_clear = 0.5, k = 1)
    no_go = Q(tau, q_no_go) + k * s            (default  q_no_go = 0.99)

``Q`` is the sample quantile (numpy's default linear interpolation). A region is clear at
``tau <= clear``, caution at ``clear < tau <= no_go``, no-go above. Why: every window was driven,
so a no-go threshold must call (almost) none of them no-go. ``Q(tau, 0.99)`` is how hard (in tau)
the hardest terrain the robot drove was answered, short of the top 1 % (room for a VLM's odd
answer, which would make the maximum itself meaningless); the VLM answers terrain of the same
physical difficulty up to about ``s`` higher (its scatter against what the robot measured), so
only an answer above both says "harder than anything this robot drove". The median plus the same
scatter is the typical terrain of the drive: answered no harder than that, a region is clear.
The line absorbs the offset and scale of ``tau_ref`` (normalised on the data set itself), so
``s`` is the scatter, not the difference of two scales. The drive holds no stopper, so it
bounds false stops only; what a threshold costs in missed stoppers is what the sweep
``pivot study --vary semantic.caution_max_tau=...`` shows.

A drive the rule cannot use raises :class:`ThresholdError`: fewer than ``min_windows`` windows
with both scores (the default 100 is the fewest for which the top 1 % is one window), no spread
in tau or tau_ref, or a no-go threshold at or above 1 (nothing would ever be no-go).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.errors import CalibrationError

__all__ = ["THRESHOLD_RULE", "ThresholdError", "Thresholds", "thresholds_from_drive"]

THRESHOLD_RULE = (
    "clear = Q(tau, q_clear) + k*s; no_go = Q(tau, q_no_go) + k*s; s = sd of tau - (a + b*tau_ref)"
)
"""The rule in one line, written into ``calibration.yaml`` beside the thresholds."""


class ThresholdError(CalibrationError):
    """The drive cannot give thresholds (too few windows, no spread, or a no-go threshold >= 1)."""


@dataclass(frozen=True)
class Thresholds:
    """Recommended thresholds of tau and the drive statistics they came from.

    Attributes:
        clear: tau at or below: clear.
        no_go: tau above: no-go (``semantic.caution_max_tau``).
        n: windows with both tau and tau_ref.
        q_clear, q_no_go: the quantiles of tau used.
        tau_q_clear, tau_q_no_go: tau at those quantiles.
        margin_sd: k, residual standard deviations added.
        residual_sd: s.
        fit: (a, b) of tau ~ a + b tau_ref.
        above_no_go: windows of the drive (all driven) with tau above ``no_go``.
    """

    clear: float
    no_go: float
    n: int
    q_clear: float
    q_no_go: float
    tau_q_clear: float
    tau_q_no_go: float
    margin_sd: float
    residual_sd: float
    fit: tuple[float, float]
    above_no_go: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``calibration.yaml`` (key ``thresholds``)."""
        return {
            "clear": float(self.clear),
            "no_go": float(self.no_go),
            "rule": THRESHOLD_RULE,
            "n": int(self.n),
            "q_clear": float(self.q_clear),
            "q_no_go": float(self.q_no_go),
            "tau_q_clear": float(self.tau_q_clear),
            "tau_q_no_go": float(self.tau_q_no_go),
            "margin_sd": float(self.margin_sd),
            "residual_sd": float(self.residual_sd),
            "fit": {"intercept": float(self.fit[0]), "slope": float(self.fit[1])},
            "above_no_go": int(self.above_no_go),
        }

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "thresholds") -> Thresholds:
        """Inverse of :meth:`to_dict`.

        Raises:
            CalibrationError: not a mapping, a field missing or not a number, or clear > no_go.
        """
        if not isinstance(data, dict):
            raise CalibrationError(f"{where} must be a mapping with clear and no_go, got {data!r}")

        def num(key: str, block: dict[str, Any] = data) -> float:
            try:
                v = float(block[key])
            except KeyError:
                raise CalibrationError(f"{where}.{key} is missing") from None
            except (TypeError, ValueError):
                raise CalibrationError(f"{where}.{key} must be a number, got {block[key]!r}") from None
            if not np.isfinite(v):
                raise CalibrationError(f"{where}.{key} must be finite, got {v}")
            return v

        fit = data.get("fit")
        if not isinstance(fit, dict):
            raise CalibrationError(f"{where}.fit must map intercept and slope to numbers, got {fit!r}")
        out = cls(
            clear=num("clear"),
            no_go=num("no_go"),
            n=int(num("n")),
            q_clear=num("q_clear"),
            q_no_go=num("q_no_go"),
            tau_q_clear=num("tau_q_clear"),
            tau_q_no_go=num("tau_q_no_go"),
            margin_sd=num("margin_sd"),
            residual_sd=num("residual_sd"),
            fit=(num("intercept", fit), num("slope", fit)),
            above_no_go=int(data.get("above_no_go", 0)),
        )
        if not 0.0 <= out.clear <= out.no_go <= 1.0:
            raise CalibrationError(f"{where}: need 0 <= clear <= no_go <= 1, got {out.clear}, {out.no_go}")
        return out


def thresholds_from_drive(
    tau: NDArray[Any],
    tau_ref: NDArray[Any],
    *,
    q_clear: float = 0.5,
    q_no_go: float = 0.99,
    margin_sd: float = 1.0,
    min_windows: int = 100,
) -> Thresholds:
    """The clear and no-go thresholds of a calibration drive (see the module docstring).

    Args:
        tau: fused VLM score per window of the drive (NaN: no prediction, dropped).
        tau_ref: measured reference per window (NaN: dropped).
        q_clear, q_no_go: quantiles of tau, 0 <= q_clear <= q_no_go <= 1.
        margin_sd: residual standard deviations added to both (k >= 0).
        min_windows: fewest windows with both scores the rule accepts (>= 3).

    Raises:
        ThresholdError: arrays of different lengths, invalid rule parameters, fewer than
            ``min_windows`` usable windows, no spread in tau or tau_ref, or no_go >= 1.
    """
    t = np.asarray(tau, dtype=np.float64).reshape(-1)
    r = np.asarray(tau_ref, dtype=np.float64).reshape(-1)
    if t.shape != r.shape:
        raise ThresholdError(f"tau and tau_ref must have one value per window, got {t.shape} and {r.shape}")
    if not 0.0 <= q_clear <= q_no_go <= 1.0:
        raise ThresholdError(f"quantiles must satisfy 0 <= q_clear <= q_no_go <= 1, got {q_clear}, {q_no_go}")
    if not (np.isfinite(margin_sd) and margin_sd >= 0):
        raise ThresholdError(f"margin_sd must be a finite number >= 0, got {margin_sd}")
    if min_windows < 3:
        raise ThresholdError(f"min_windows must be at least 3 (a line and its scatter), got {min_windows}")
    ok = np.isfinite(t) & np.isfinite(r)
    t, r = t[ok], r[ok]
    n = int(t.size)
    if n < min_windows:
        raise ThresholdError(
            f"{n} window(s) have both tau and tau_ref; the threshold rule needs at least {min_windows} "
            "(drive further, or lower grounding.thresholds_min_windows)"
        )
    if np.ptp(t) == 0.0:
        raise ThresholdError(f"tau is {t[0]:.4g} on every window: the answers do not separate any terrain")
    if np.ptp(r) == 0.0:
        raise ThresholdError(
            f"tau_ref is {r[0]:.4g} on every window: no physical trend to measure the scatter against"
        )
    slope, intercept = np.polyfit(r, t, 1)
    resid = t - (intercept + slope * r)
    s = float(np.sqrt(np.sum(resid**2) / (n - 2)))
    tq_clear, tq_no_go = (float(v) for v in np.quantile(t, [q_clear, q_no_go]))
    clear = tq_clear + margin_sd * s
    no_go = tq_no_go + margin_sd * s
    if no_go >= 1.0:
        raise ThresholdError(
            f"no-go threshold Q(tau, {q_no_go:g}) + {margin_sd:g} * s = {tq_no_go:.3f} + {margin_sd:g} * "
            f"{s:.3f} = {no_go:.3f} is at or above 1: nothing would ever be no-go; the VLM scores terrain "
            "this robot drove as hard as anything can score"
        )
    return Thresholds(
        clear=clear, no_go=no_go, n=n, q_clear=float(q_clear), q_no_go=float(q_no_go), tau_q_clear=tq_clear,
        tau_q_no_go=tq_no_go, margin_sd=float(margin_sd), residual_sd=s,
        fit=(float(intercept), float(slope)), above_no_go=int(np.sum(t > no_go)),
    )  # fmt: skip
