"""The grounding pipeline: signals -> windows -> metrics -> normalisation -> correlation -> weights
(-> with predictions, the clear and no-go thresholds of tau: :mod:`pivot_nav.grounding.thresholds`).

``ground(signals, cfg, predictions=...)`` is the whole of paper section III-C in one call; its
body is the outline. ``read_signals`` reads bags and logs alike.
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.grounding import GroundingConfig
from pivot_nav.grounding.bagread import ProgressFn, read_bag_signals
from pivot_nav.grounding.calibration import Calibration
from pivot_nav.grounding.correlation import MODALITIES, Correlation, pearson, weights_from_r
from pivot_nav.grounding.errors import CalibrationError, InsufficientDataError, SignalError
from pivot_nav.grounding.metrics import Metrics, VibrationInfo, power_metric, slip_metric, vibration_metric
from pivot_nav.grounding.predictions import PredictionSource, check_predictions
from pivot_nav.grounding.scaling import Scaler
from pivot_nav.grounding.signals import Series, Signals, signals_from_logs
from pivot_nav.grounding.thresholds import ThresholdError, thresholds_from_drive
from pivot_nav.grounding.windows import Windows, make_windows, travelled_distance
from pivot_nav.io.logs import is_log

__all__ = [
    "GroundingResult",
    "Measured",
    "attach",
    "compute_metrics",
    "fit",
    "ground",
    "measure",
    "read_signals",
]

_SIGNAL_OF = {"power": ("battery",), "vibration": ("imu",), "slip": ("cmd", "odom")}


def read_signals(
    paths: str | Path | Sequence[str | Path],
    cfg: GroundingConfig | None = None,
    *,
    topics: Mapping[str, str] | None = None,
    progress: ProgressFn | None = None,
) -> Signals:
    """Signals from bags (ROS 1 / ROS 2) or CSV/Parquet logs (not both in one call).

    ``topics`` overrides ``cfg.topics``.
    """
    cfg = cfg or GroundingConfig()
    seq = [paths] if isinstance(paths, str | Path) else list(paths)
    if not seq:
        raise SignalError("no input given: pass bags or CSV/Parquet logs")
    logs = [is_log(p) for p in seq]
    if all(logs):
        return signals_from_logs(seq)
    if any(logs):
        raise SignalError("give either bags or CSV/Parquet logs, not both in one run")
    return read_bag_signals(
        seq,
        topics={**cfg.topics, **dict(topics or {})},
        bulk=cfg.bulk_decode,
        time_source=cfg.time_source,
        clock_tolerance_s=cfg.clock_tolerance_s,
        progress=progress,
        spill_imu=cfg.spill_imu,
    )


@dataclass
class GroundingResult:
    """Everything the grounding computed, per window and overall."""

    windows: Windows
    metrics: Metrics
    normalised: NDArray[np.float64]
    tau_ref: NDArray[np.float64]
    calibration: Calibration
    available: list[str]
    missing_signals: list[str]
    predictions: NDArray[np.float64] | None = None
    tau: NDArray[np.float64] | None = None
    geometry: NDArray[np.float64] | None = None
    correlations: dict[str, Correlation | None] = field(default_factory=dict)
    tau_ref_corr: Correlation | None = None
    vibration_info: VibrationInfo | None = None
    track: Series | None = None
    notes: list[str] = field(default_factory=list)
    sources: dict[str, Any] = field(default_factory=dict)
    bags: NDArray[np.object_] | None = None
    failures: dict[str, str] = field(default_factory=dict)

    @property
    def missing_metrics(self) -> list[str]:
        """Modalities that could not be computed (their signals are absent)."""
        return [m for m in MODALITIES if m not in self.available]

    def table(self) -> dict[str, NDArray[np.float64]]:
        """The columns of ``windows.csv``."""
        w, m, nrm = self.windows, self.metrics, self.normalised
        cols: dict[str, NDArray[np.float64]] = {
            "d": w.d,
            "t_start": w.t_start,
            "t_end": w.t_end,
            "power_w": m.power_w,
            "vibration": m.vibration,
            "slip_mps": m.slip_mps,
            "power_norm": nrm[:, 0],
            "vibration_norm": nrm[:, 1],
            "slip_norm": nrm[:, 2],
            "tau_ref": self.tau_ref,
        }
        if self.predictions is not None and self.tau is not None:
            cols.update(
                pred_power=self.predictions[:, 0],
                pred_vibration=self.predictions[:, 1],
                pred_slip=self.predictions[:, 2],
                tau=self.tau,
            )
        if self.geometry is not None:
            cols["geometry"] = self.geometry
        return cols

    def _bag_of(self, k: int) -> str:
        return "" if self.bags is None else str(self.bags[k])

    def write_csv(self, path: str | Path) -> Path:
        """Write ``windows.csv`` (empty cells for NaN)."""
        p = Path(path)
        cols = self.table()
        names = list(cols)
        with p.open("w", newline="", encoding="utf-8") as fh:
            wr = csv.writer(fh)
            lead = ["bag"] if self.bags is not None else []
            wr.writerow(lead + names)
            for k in range(len(self.windows)):
                row = ["" if not np.isfinite(v := cols[n][k]) else f"{float(v):.9g}" for n in names]
                wr.writerow(([self._bag_of(k)] if lead else []) + row)
        return p

    def summary(self) -> dict[str, Any]:
        """A JSON-ready summary (the ``--json`` object of ``pivot ground``)."""

        def corr(c: Correlation | None) -> dict[str, float | int] | None:
            return None if c is None else {"r": c.r, "r2": c.r2, "p_value": c.p_value, "n": c.n}

        cal = self.calibration
        return {
            "windows": len(self.windows),
            "skipped": len(self.windows.skipped),
            "skipped_reasons": _count_reasons([s.reason for s in self.windows.skipped]),
            "distance_m": self.windows.total_distance_m,
            "r": {m: (c.r if (c := self.correlations.get(m)) else None) for m in MODALITIES},
            "r2": {m: (c.r2 if (c := self.correlations.get(m)) else None) for m in MODALITIES},
            "p_value": {m: (c.p_value if (c := self.correlations.get(m)) else None) for m in MODALITIES},
            "n": {m: (c.n if (c := self.correlations.get(m)) else None) for m in MODALITIES},
            "weights": dict(cal.weights),
            "weights_source": cal.weights_source,
            "tau_ref_corr": corr(self.tau_ref_corr),
            "thresholds": None if cal.thresholds is None else cal.thresholds.to_dict(),
            "missing": {"signals": self.missing_signals, "metrics": self.missing_metrics},
            "predictions": self.predictions is not None,
            "vibration": None
            if self.vibration_info is None
            else {
                "fs_hz": self.vibration_info.fs_hz,
                "nperseg": self.vibration_info.nperseg,
                "band_hz": list(self.vibration_info.band_hz),
                "gravity": self.vibration_info.gravity,
            },
            "means": {
                "power_w": _nanmean(self.metrics.power_w),
                "vibration": _nanmean(self.metrics.vibration),
                "slip_mps": _nanmean(self.metrics.slip_mps),
            },
            "sources": self.sources,
            "clock": _clocks(self.sources),
            "bags": None if self.bags is None else sorted({str(b) for b in self.bags}),
            "failures": dict(self.failures),
            "notes": self.notes,
        }


def _clocks(sources: dict[str, Any]) -> Any:
    """The clock of the data set, or of each bag when several were merged."""
    if "_clock" in sources:
        return sources["_clock"]
    per = {k: v["_clock"] for k, v in sources.items() if isinstance(v, dict) and "_clock" in v}
    return per or None


def _nanmean(a: NDArray[np.float64]) -> float | None:
    return float(np.nanmean(a)) if np.isfinite(a).any() else None


def _count_reasons(reasons: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in reasons:
        key = r.split(":")[0] if ":" in r else r.split(" at ")[0]
        out[key] = out.get(key, 0) + 1
    return out


def compute_metrics(
    signals: Signals, cfg: GroundingConfig
) -> tuple[Windows, Metrics, list[str], VibrationInfo | None]:
    """Windows and raw metrics of cleaned ``signals``; returns (windows, metrics, available, vibration info).

    Windows where an available metric cannot be computed are skipped with the reason.

    Raises:
        SignalError: no odometry, or no signal for any metric.
        InsufficientDataError: shorter than one window, or no window survives.
    """
    odom = signals.odom
    if odom is None:
        raise SignalError("odometry is required (distance windows); none was found")
    available = [m for m in MODALITIES if all(signals.get(s) is not None for s in _SIGNAL_OF[m])]
    if not available:
        raise SignalError(
            "no metric can be computed: power needs battery, vibration needs IMU, slip needs commands; "
            f"missing signals: {signals.missing}"
        )
    streams = {n: s for n in ("battery", "imu", "cmd") if (s := signals.get(n)) is not None}
    windows = make_windows(
        odom, window_m=cfg.window_m, stride_m=cfg.stride_m, min_step_m=cfg.min_step_m,
        min_speed_mps=cfg.min_speed_mps, max_stop_s=cfg.max_stop_s, max_gap_s=cfg.max_gap_s, signals=streams,
    )  # fmt: skip
    if len(windows) == 0:
        raise InsufficientDataError(
            f"no window survived: {_count_reasons([s.reason for s in windows.skipped])}"
        )
    k = len(windows)
    power = np.full(k, np.nan)
    vib = np.full(k, np.nan)
    slip = np.full(k, np.nan)
    u_cmd = np.full(k, np.nan)
    u_odo = np.full(k, np.nan)
    info: dict[str, Any] = {}
    vinfo = None
    if signals.battery is not None:
        power, sign = power_metric(signals.battery, windows, current_sign=cfg.current_sign)
        info["current_sign"] = sign
    if signals.imu is not None:
        vib, vinfo = vibration_metric(
            signals.imu, windows, band_hz=cfg.band_hz, gravity=cfg.gravity,
            gravity_lowpass_hz=cfg.gravity_lowpass_hz, resample_hz=cfg.resample_hz,
            nperseg=cfg.nperseg, nperseg_max=cfg.nperseg_max, detrend=cfg.detrend, block_s=cfg.block_s,
        )  # fmt: skip
    if signals.cmd is not None:
        od = odom
        if not od.has("u_odo") or not np.any(od.col("u_odo")):
            od = _with_speed_from_positions(odom, cfg.min_step_m)
            info["u_odo"] = "derived from odometry positions (no twist in the odometry)"
        slip, u_cmd, u_odo = slip_metric(signals.cmd, od, windows)
    metrics = Metrics(power, vib, slip, u_cmd, u_odo, info)
    arr = metrics.as_array()
    cols = [MODALITIES.index(m) for m in available]
    bad = ~np.isfinite(arr[:, cols]).all(axis=1)
    if bad.any():
        reasons = [
            "metric not computable: "
            + ", ".join(m for m in available if not np.isfinite(arr[i, MODALITIES.index(m)]))
            for i in range(k)
        ]
        keep = np.asarray(~bad, dtype=bool)
        windows = windows.select(keep, reasons)
        metrics = Metrics(power[keep], vib[keep], slip[keep], u_cmd[keep], u_odo[keep], info)
        if len(windows) == 0:
            raise InsufficientDataError("no window has computable metrics")
    return windows, metrics, available, vinfo


def _with_speed_from_positions(odom: Series, min_step_m: float) -> Series:
    xyz = odom.cols("x", "y", "z") if odom.has("z") else odom.cols("x", "y")
    d = travelled_distance(xyz, min_step_m=0.0)
    u = np.gradient(d, odom.t) if len(odom) > 1 else np.zeros(len(odom))
    base = odom.drop("u_odo") if odom.has("u_odo") else odom
    return Series(base.t, np.column_stack([base.values, u]), (*base.columns, "u_odo"))


@dataclass
class Measured:
    """One data set's (one bag's) windows and raw metrics, before normalisation and correlation.

    This is what a worker returns for its bag; :func:`fit` merges several into one grounding.
    ``predictions`` (K, 3) and ``geometry`` (K,) are aligned with ``windows`` when known.
    """

    name: str
    windows: Windows
    metrics: Metrics
    available: list[str]
    missing_signals: list[str]
    vibration_info: VibrationInfo | None
    track: Series | None
    notes: list[str] = field(default_factory=list)
    sources: dict[str, Any] = field(default_factory=dict)
    predictions: NDArray[np.float64] | None = None
    geometry: NDArray[np.float64] | None = None


def measure(signals: Signals, cfg: GroundingConfig | None = None, *, name: str = "") -> Measured:
    """Clean ``signals`` and compute their windows and raw metrics (the per-bag half of :func:`ground`).

    Raises:
        SignalError, InsufficientDataError: see :func:`compute_metrics`.
    """
    cfg = cfg or GroundingConfig()
    clean = signals.cleaned(cfg.max_gap_s)
    windows, metrics, available, vinfo = compute_metrics(clean, cfg)
    notes = list(clean.notes) + (list(vinfo.notes) if vinfo is not None else [])
    return Measured(
        name=name, windows=windows, metrics=metrics, available=available, missing_signals=clean.missing,
        vibration_info=vinfo, track=clean.odom, notes=notes, sources=_sources_summary(clean),
    )  # fmt: skip


class MeasureBag:
    """The per-bag task of a grounding over many bags: read, clean, window, measure (picklable)."""

    def __init__(self, cfg: GroundingConfig, progress: ProgressFn | None = None) -> None:
        self.cfg = cfg
        self.progress = progress

    def __call__(self, bag: Path) -> Measured:
        return measure(read_signals(bag, self.cfg, progress=self.progress), self.cfg, name=Path(bag).name)


def ground(
    signals: Signals,
    cfg: GroundingConfig | None = None,
    *,
    predictions: PredictionSource | NDArray[Any] | None = None,
    geometry: NDArray[Any] | Callable[[Windows, Series], NDArray[Any] | None] | None = None,
    calibration: Calibration | None = None,
) -> GroundingResult:
    """Physical grounding of one data set (paper section III-C): :func:`measure`, then :func:`fit`.

    Args:
        signals: raw signals (cleaned here: NaN dropped, reorderings sorted, clock jumps raise).
        cfg: windows, band, scaler and signal-handling settings.
        predictions: a :class:`PredictionSource` (file, assessor) or a (K, 3) array aligned with
            the windows; None: metrics, tau_ref and scalers only (weights stay the paper's or
            ``calibration``'s).
        geometry: geometry score per window (K,), or a function ``(windows, odometry) -> (K,)``
            (e.g. :func:`pivot_nav.grounding.geometry.geometry_from_costmaps`); optional, for
            the comparison figure.
        calibration: apply these scalers and weights instead of fitting new ones (the
            correlations are still measured on this data).

    Raises:
        SignalError, InsufficientDataError: see :func:`compute_metrics`.
        CalibrationError: predictions given but fewer than 3 paired windows, zero variance, or
            no prediction at all.
    """
    cfg = cfg or GroundingConfig()
    m = measure(signals, cfg)
    attach(m, predictions=predictions, geometry=geometry)
    return fit([m], cfg, calibration=calibration)


def attach(
    m: Measured,
    *,
    predictions: PredictionSource | NDArray[Any] | None = None,
    geometry: NDArray[Any] | Callable[[Windows, Series], NDArray[Any] | None] | None = None,
) -> Measured:
    """Align predictions and geometry scores with ``m``'s windows (validated) and store them in ``m``.

    Raises:
        PredictionError: wrong shape, or a score outside [0, 1].
        CalibrationError: geometry scores of the wrong length.
    """
    if predictions is not None:
        if isinstance(predictions, PredictionSource):
            m.predictions = check_predictions(
                predictions.predict(m.windows), len(m.windows), where=predictions.name
            )
            m.notes.extend(getattr(predictions, "notes", []) or [])
        else:
            m.predictions = check_predictions(predictions, len(m.windows))
    if callable(geometry):
        assert m.track is not None
        geometry = geometry(m.windows, m.track)
    if geometry is not None:
        geom = np.asarray(geometry, dtype=np.float64).reshape(-1)
        if geom.shape != (len(m.windows),):
            raise CalibrationError(f"geometry scores: expected {len(m.windows)} values, got {geom.shape}")
        m.geometry = geom
    return m


def _concat_windows(parts: Sequence[Windows]) -> Windows:
    def cat(name: str) -> NDArray[np.float64]:
        return np.concatenate([getattr(w, name) for w in parts]) if parts else np.zeros(0)

    skipped = [s for w in parts for s in w.skipped]
    return Windows(
        cat("d"), cat("d_start"), cat("d_end"), cat("t_start"), cat("t_end"), skipped,
        float(sum(w.total_distance_m for w in parts)),
    )  # fmt: skip


def fit(
    measured: Sequence[Measured],
    cfg: GroundingConfig | None = None,
    *,
    calibration: Calibration | None = None,
) -> GroundingResult:
    """Normalise, correlate and weigh the windows of one or more measured data sets as one table.

    Scalers are fitted on all windows together; correlations pair every window that has both a
    prediction and a measurement. A modality measured in some data sets only is NaN elsewhere.

    Raises:
        InsufficientDataError: ``measured`` is empty.
        CalibrationError: predictions given but fewer than 3 paired windows, zero variance, or
            no prediction for any measured metric.
    """
    cfg = cfg or GroundingConfig()
    if not measured:
        raise InsufficientDataError("no data set to ground")
    windows = _concat_windows([m.windows for m in measured])

    def cat(name: str) -> NDArray[np.float64]:
        return np.concatenate([getattr(m.metrics, name) for m in measured])

    metrics = Metrics(
        cat("power_w"), cat("vibration"), cat("slip_mps"), cat("u_cmd"), cat("u_odo"),
        dict(measured[0].metrics.info),
    )  # fmt: skip
    available = [mod for mod in MODALITIES if any(mod in m.available for m in measured)]
    missing_signals = sorted(set().union(*(set(m.missing_signals) for m in measured)))
    vinfo = next((m.vibration_info for m in measured if m.vibration_info is not None), None)
    notes: list[str] = []
    for m in measured:
        notes.extend(f"{m.name}: {n}" if m.name and len(measured) > 1 else n for n in m.notes)
    # Normalisation: fitted here, or reused from a calibration.
    raw = metrics.as_array()
    scalers: dict[str, Scaler | None] = {}
    for j, mod in enumerate(MODALITIES):
        if mod not in available:
            scalers[mod] = None
        elif calibration is not None and calibration.scalers.get(mod) is not None:
            scalers[mod] = calibration.scalers[mod]
        else:
            scalers[mod] = Scaler.fit(raw[:, j], kind=cfg.normalisation, percentiles=cfg.percentiles)
    normalised = np.full_like(raw, np.nan)
    for j, mod in enumerate(MODALITIES):
        if (sc := scalers[mod]) is not None:
            normalised[:, j] = sc.transform(raw[:, j])
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        tau_ref = np.nanmean(normalised[:, [MODALITIES.index(mod) for mod in available]], axis=1)
    if len(available) < 3:
        notes.append(f"tau_ref averages the available metrics only: {', '.join(available)}")
    # Correlations and weights.
    pred = None
    if any(m.predictions is not None for m in measured):
        pred = np.concatenate(
            [
                m.predictions if m.predictions is not None else np.full((len(m.windows), 3), np.nan)
                for m in measured
            ]
        )
    correlations: dict[str, Correlation | None] = dict.fromkeys(MODALITIES)
    weights_notes: list[str] = []
    if pred is not None:
        usable = [mod for mod in available if np.isfinite(pred[:, MODALITIES.index(mod)]).any()]
        if not usable:
            raise CalibrationError(
                f"no window has a prediction for a measured metric ({', '.join(available)}); "
                "check that the predictions' d values match the windows' centres"
            )
        for mod in usable:
            j = MODALITIES.index(mod)
            correlations[mod] = pearson(pred[:, j], normalised[:, j], what=mod)
    if calibration is not None:
        weights = dict(calibration.weights)
        weights_source = (
            calibration.weights_source if calibration.weights_source != "fitted" else "calibration"
        )
    elif pred is not None:
        weights, weights_notes = weights_from_r({m: (c.r if c else None) for m, c in correlations.items()})
        weights_source = "fitted"
    else:
        default = Calibration.default()
        weights, weights_source = dict(default.weights), "paper"
    notes.extend(weights_notes)
    sources: dict[str, Any] = (
        dict(measured[0].sources)
        if len(measured) == 1
        else {m.name or str(k): m.sources for k, m in enumerate(measured)}
    )
    cal = Calibration(
        weights=weights,
        r={m: (c.r if c else None) for m, c in correlations.items()},
        r2={m: (c.r2 if c else None) for m, c in correlations.items()},
        p_value={m: (c.p_value if c else None) for m, c in correlations.items()},
        n={m: (c.n if c else None) for m, c in correlations.items()},
        scalers=scalers,
        window_m=cfg.window_m,
        stride_m=cfg.stride_m,
        band_hz=vinfo.band_hz if vinfo is not None else cfg.band_hz,
        sources=sources,
        weights_source=weights_source,
        notes=weights_notes,
    )
    tau = None
    tau_ref_corr = None
    if pred is not None:
        tau = cal.tau(pred)
        try:
            tau_ref_corr = pearson(tau, tau_ref, what="tau vs tau_ref")
        except CalibrationError as exc:
            notes.append(str(exc))
        cal.tau_ref_corr = tau_ref_corr
        try:
            cal.thresholds = thresholds_from_drive(
                tau, tau_ref, q_clear=cfg.thresholds_clear_quantile, q_no_go=cfg.thresholds_no_go_quantile,
                margin_sd=cfg.thresholds_margin_sd, min_windows=cfg.thresholds_min_windows,
            )  # fmt: skip
        except ThresholdError as exc:
            cal.thresholds_note = f"no thresholds: {exc}"
            notes.append(cal.thresholds_note)
    geom = None
    if any(m.geometry is not None for m in measured):
        geom = np.concatenate(
            [m.geometry if m.geometry is not None else np.full(len(m.windows), np.nan) for m in measured]
        )
    bags = np.concatenate([np.full(len(m.windows), m.name, dtype=object) for m in measured])
    return GroundingResult(
        windows=windows, metrics=metrics, normalised=normalised, tau_ref=tau_ref, calibration=cal,
        available=available, missing_signals=missing_signals, predictions=pred, tau=tau, geometry=geom,
        correlations=correlations, tau_ref_corr=tau_ref_corr, vibration_info=vinfo,
        track=measured[0].track if len(measured) == 1 else None, notes=notes, sources=sources,
        bags=bags if len(measured) > 1 else None,
    )  # fmt: skip


def _sources_summary(sig: Signals) -> dict[str, Any]:
    return {k: dict(v) for k, v in sig.sources.items()}
