"""Fusion of the three scores into tau and the clear / caution / no-go class (paper III-C, III-D)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal, Protocol

from pivot_nav.config import SemanticConfig, read_yaml
from pivot_nav.semantic.errors import CalibrationError

__all__ = ["PAPER_WEIGHTS", "Scored", "classify", "fuse", "load_weights"]

#: The paper's weights w_i = R_i^2 / sum R^2 with R^2 = 0.74, 0.67, 0.57: (power, vibration, slip).
PAPER_WEIGHTS: tuple[float, float, float] = (0.37, 0.34, 0.29)

TerrainClass = Literal["clear", "caution", "no-go"]


class Scored(Protocol):
    """Anything with the three scores (an :class:`Assessment`)."""

    @property
    def power(self) -> float: ...
    @property
    def vibration(self) -> float: ...
    @property
    def slip(self) -> float: ...


def _check_weights(weights: tuple[float, float, float], source: str) -> tuple[float, float, float]:
    w = tuple(float(v) for v in weights)
    if len(w) != 3 or not all(math.isfinite(v) and v >= 0 for v in w) or sum(w) <= 0:
        raise CalibrationError(
            f"weights from {source} must be three finite non-negative numbers "
            f"(power, vibration, slip) with a positive sum, got {weights!r}"
        )
    return (w[0], w[1], w[2])


def fuse(assessment: Scored, weights: tuple[float, float, float] | None = None) -> float:
    """tau = w_p p + w_v v + w_r r, weights (power, vibration, slip) normalised to sum 1.

    ``weights=None`` uses the paper's (0.37, 0.34, 0.29). The result is in [0, 1], 1 = hardest.
    """
    w = _check_weights(weights if weights is not None else PAPER_WEIGHTS, "the caller")
    total = sum(w)
    tau = (w[0] * assessment.power + w[1] * assessment.vibration + w[2] * assessment.slip) / total
    return float(min(1.0, max(0.0, tau)))


def classify(tau: float, cfg: SemanticConfig | None = None) -> TerrainClass:
    """``"clear"`` when tau <= clear_max_tau, ``"caution"`` when <= caution_max_tau, else ``"no-go"``.

    A non-finite tau is ``"no-go"``. The thresholds are ``cfg``'s fields; ``semantic.thresholds_from``
    sets them from a calibration file when the config is loaded (``pivot_nav.config.load_config``).
    """
    cfg = cfg or SemanticConfig()
    if not math.isfinite(tau):
        return "no-go"
    if tau <= cfg.clear_max_tau:
        return "clear"
    if tau <= cfg.caution_max_tau:
        return "caution"
    return "no-go"


def load_weights(path: str | Path) -> tuple[float, float, float]:
    """Read ``weights: {power, vibration, slip}`` from a calibration YAML written by ``pivot ground``.

    Raises:
        CalibrationError: missing file, not YAML, no ``weights`` mapping, or invalid values.
    """
    p = Path(path)
    data = read_yaml(p, what="calibration file", error=CalibrationError)
    weights = data.get("weights") if isinstance(data, dict) else None
    if not isinstance(weights, dict) or not {"power", "vibration", "slip"} <= set(weights):
        raise CalibrationError(
            f"calibration file {p} needs a top-level 'weights' mapping with keys power, vibration, slip"
        )
    try:
        values = (float(weights["power"]), float(weights["vibration"]), float(weights["slip"]))
    except (TypeError, ValueError):
        raise CalibrationError(f"calibration file {p}: weights must be numbers, got {weights!r}") from None
    return _check_weights(values, str(p))
