"""The calibration file: scalers, correlations and weights learnt on a data set (YAML).

Top-level keys (fixed by the team contract; ``pivot_nav.semantic.load_weights`` reads
``weights``)::

    weights: {power: 0.37, vibration: 0.34, slip: 0.29}   # sum 1, non-negative
    r: {power: ..., vibration: ..., slip: ...}             # Pearson R (null: not available)
    r2: {...}
    p_value: {...}
    n: {...}                                               # paired windows per modality
    scalers: {power: {kind, lo, hi} | null, ...}
    window_m: 2.0
    band_hz: [1.0, 30.0]
    sources: {...}                                         # the data it came from
    weights_source: fitted | paper | <file>
    tau_ref_corr: {r, r2, p_value, n} | null
    thresholds: {clear, no_go, rule, n, q_clear, q_no_go, tau_q_clear, tau_q_no_go,
                 margin_sd, residual_sd, fit: {intercept, slope}} | null
    thresholds_note: why there are no thresholds (absent when there are)
    stride_m, created, version, notes

``thresholds`` are the recommended clear and no-go thresholds of tau from the drive itself
(:mod:`pivot_nav.grounding.thresholds`); ``semantic.thresholds_from`` points the navigator at
them. Files written before they existed load with ``thresholds: None``.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from pivot_nav.config import read_yaml
from pivot_nav.grounding.correlation import MODALITIES, PAPER_R2, PAPER_WEIGHTS, Correlation
from pivot_nav.grounding.errors import CalibrationError
from pivot_nav.grounding.scaling import Scaler
from pivot_nav.grounding.thresholds import Thresholds

__all__ = ["CALIBRATION_VERSION", "Calibration"]

CALIBRATION_VERSION = 1


def _opt_float(v: Any, where: str) -> float | None:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where} must be a number or null, got {v!r}") from None
    return f


@dataclass
class Calibration:
    """Scalers, correlations and weights (see the module docstring for the YAML layout)."""

    weights: dict[str, float]
    r: dict[str, float | None] = field(default_factory=lambda: dict.fromkeys(MODALITIES))
    r2: dict[str, float | None] = field(default_factory=lambda: dict.fromkeys(MODALITIES))
    p_value: dict[str, float | None] = field(default_factory=lambda: dict.fromkeys(MODALITIES))
    n: dict[str, int | None] = field(default_factory=lambda: dict.fromkeys(MODALITIES))
    scalers: dict[str, Scaler | None] = field(default_factory=lambda: dict.fromkeys(MODALITIES))
    window_m: float = 2.0
    stride_m: float = 2.0
    band_hz: tuple[float, float] = (1.0, 30.0)
    sources: dict[str, Any] = field(default_factory=dict)
    weights_source: str = "fitted"
    tau_ref_corr: Correlation | None = None
    thresholds: Thresholds | None = None
    thresholds_note: str = ""
    created: str = ""
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        w = {m: float(self.weights.get(m, 0.0)) for m in MODALITIES}
        extra = set(self.weights) - set(MODALITIES)
        if extra:
            raise CalibrationError(
                f"weights has unknown key(s) {sorted(extra)}; accepted: {list(MODALITIES)}"
            )
        if not all(np.isfinite(v) and v >= 0 for v in w.values()):
            raise CalibrationError(f"weights must be finite and non-negative, got {w}")
        total = sum(w.values())
        if abs(total - 1.0) > 1e-3:
            raise CalibrationError(f"weights must sum to 1, got {w} (sum {total:.4f})")
        self.weights = w
        if not self.created:
            self.created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")

    @classmethod
    def default(cls) -> Calibration:
        """The paper's weights (R^2 = 0.74, 0.67, 0.57 -> 0.37, 0.34, 0.29), no scalers."""
        return cls(
            weights=dict(PAPER_WEIGHTS),
            r2={m: PAPER_R2[m] for m in MODALITIES},
            weights_source="paper",
            sources={"paper": "PIVOT, section IV-B"},
        )

    def weights_tuple(self) -> tuple[float, float, float]:
        """(w_power, w_vibration, w_slip)."""
        return (self.weights["power"], self.weights["vibration"], self.weights["slip"])

    def tau(self, predictions: NDArray[Any]) -> NDArray[np.float64]:
        """tau = sum_i w_i * prediction_i per row of (K, 3) predictions (modalities with w = 0 ignored)."""
        p = np.asarray(predictions, dtype=np.float64).reshape(-1, 3)
        w = np.asarray(self.weights_tuple())
        used = w > 0
        out: NDArray[np.float64] = p[:, used] @ w[used]
        return out

    def to_dict(self) -> dict[str, Any]:
        """Plain data for YAML."""

        def num(v: float | None) -> float | None:
            return None if v is None or not np.isfinite(v) else float(v)

        return {
            "version": CALIBRATION_VERSION,
            "weights": {m: float(self.weights[m]) for m in MODALITIES},
            "r": {m: num(self.r.get(m)) for m in MODALITIES},
            "r2": {m: num(self.r2.get(m)) for m in MODALITIES},
            "p_value": {m: num(self.p_value.get(m)) for m in MODALITIES},
            "n": {m: (None if self.n.get(m) is None else int(self.n[m])) for m in MODALITIES},  # type: ignore[arg-type]
            "scalers": {
                m: (s.to_dict() if (s := self.scalers.get(m)) is not None else None) for m in MODALITIES
            },
            "window_m": float(self.window_m),
            "stride_m": float(self.stride_m),
            "band_hz": [float(self.band_hz[0]), float(self.band_hz[1])],
            "sources": self.sources,
            "weights_source": self.weights_source,
            "tau_ref_corr": (
                None
                if self.tau_ref_corr is None
                else {
                    "r": self.tau_ref_corr.r,
                    "r2": self.tau_ref_corr.r2,
                    "p_value": self.tau_ref_corr.p_value,
                    "n": self.tau_ref_corr.n,
                }
            ),
            "thresholds": None if self.thresholds is None else self.thresholds.to_dict(),
            **({"thresholds_note": self.thresholds_note} if self._why_no_thresholds() else {}),
            "created": self.created,
            "notes": list(self.notes),
        }

    def _why_no_thresholds(self) -> bool:
        return self.thresholds is None and bool(self.thresholds_note)

    def save(self, path: str | Path) -> Path:
        """Write the YAML file and return its path."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(yaml.safe_dump(_plain(self.to_dict()), sort_keys=False), encoding="utf-8")
        return p

    @classmethod
    def from_dict(cls, data: Any, *, where: str = "calibration") -> Calibration:
        """Inverse of :meth:`to_dict`; only ``weights`` is required.

        Raises:
            CalibrationError: malformed fields.
        """
        if not isinstance(data, dict):
            raise CalibrationError(f"{where} must be a mapping with at least 'weights'")
        w = data.get("weights")
        if not isinstance(w, dict):
            raise CalibrationError(
                f"{where}: 'weights' must map power, vibration, slip to numbers, got {w!r}"
            )
        weights = {}
        for m in MODALITIES:
            v = _opt_float(w.get(m), f"{where}: weights.{m}")
            if v is None:
                raise CalibrationError(f"{where}: weights.{m} is missing")
            weights[m] = v

        def per(key: str) -> dict[str, Any]:
            block = data.get(key) or {}
            if not isinstance(block, dict):
                raise CalibrationError(f"{where}: {key!r} must be a mapping per modality")
            return {m: _opt_float(block.get(m), f"{where}: {key}.{m}") for m in MODALITIES}

        scal_block = data.get("scalers") or {}
        if not isinstance(scal_block, dict):
            raise CalibrationError(f"{where}: 'scalers' must be a mapping per modality")
        scalers = {
            m: (
                None
                if scal_block.get(m) is None
                else Scaler.from_dict(scal_block[m], where=f"{where}: scalers.{m}")
            )
            for m in MODALITIES
        }
        band = data.get("band_hz", (1.0, 30.0))
        try:
            band_t = (float(band[0]), float(band[1]))
        except (TypeError, ValueError, IndexError):
            raise CalibrationError(f"{where}: band_hz must be [f_min, f_max], got {band!r}") from None
        trc = data.get("tau_ref_corr")
        corr = None
        if isinstance(trc, dict):
            corr = Correlation(float(trc["r"]), float(trc["r2"]), float(trc["p_value"]), int(trc["n"]))
        n_block = per("n")
        thr = data.get("thresholds")
        thresholds = None if thr is None else Thresholds.from_dict(thr, where=f"{where}: thresholds")
        return cls(
            weights=weights,
            r=per("r"),
            r2=per("r2"),
            p_value=per("p_value"),
            n={m: (None if v is None else int(v)) for m, v in n_block.items()},
            scalers=scalers,
            window_m=_opt_float(data.get("window_m"), f"{where}: window_m") or 2.0,
            stride_m=_opt_float(data.get("stride_m", data.get("window_m")), f"{where}: stride_m") or 2.0,
            band_hz=band_t,
            sources=dict(data.get("sources") or {}),
            weights_source=str(data.get("weights_source", "fitted")),
            tau_ref_corr=corr,
            thresholds=thresholds,
            thresholds_note=str(data.get("thresholds_note", "")),
            created=str(data.get("created", "")),
            notes=[str(x) for x in data.get("notes") or []],
        )

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        """Read a calibration YAML file.

        Raises:
            CalibrationError: missing file, not YAML, or malformed fields.
        """
        p = Path(path)
        data = read_yaml(p, what="calibration file", error=CalibrationError)
        return cls.from_dict(data, where=f"calibration file {p}")


def _plain(obj: Any) -> Any:
    """numpy scalars and tuples to plain Python for yaml.safe_dump."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj
