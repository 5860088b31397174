"""Physical metrics per window (paper section III-C): power, vibration and slip.

* Power: (1/dt_k) * integral of V(t) I(t) dt over W_k, trapezoidal with the boundary values
  interpolated (exact for piecewise-linear V*I).
* Vibration: gravity-compensated acceleration resampled to a uniform rate, Welch PSD per axis
  (Hann window, 50 % overlap, linear detrend, density scaling, as ``scipy.signal.welch``),
  summed over the three axes and integrated over [f_min, f_max] (capped at Nyquist). Segments
  sit on one grid over the whole drive and a window averages the segments lying inside it; the
  segment length (``nperseg``) is the largest power of two that fits twice into the shortest
  (5th percentile) window, at most ``nperseg_max``, unless configured.
* Slip: |mean u_cmd - mean u_odo| with time-weighted means over W_k; commands are held until
  the next one (zero-order hold), odometry velocity is interpolated linearly.

Gravity compensation: with the IMU orientation (body-to-world quaternion) a - R^T (0, 0, g);
without it, a zero-phase low-pass estimate of gravity (Butterworth, ``gravity_lowpass_hz``)
is subtracted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.errors import SignalError
from pivot_nav.grounding.signals import Series
from pivot_nav.grounding.windows import Windows

__all__ = [
    "GRAVITY",
    "Metrics",
    "VibrationInfo",
    "compensate_gravity",
    "mean_over",
    "power_metric",
    "slip_metric",
    "vibration_metric",
]

GRAVITY = 9.80665


@dataclass
class VibrationInfo:
    """How the vibration metric was computed."""

    fs_hz: float
    nperseg: int
    band_hz: tuple[float, float]
    gravity: str
    notes: list[str] = field(default_factory=list)


@dataclass
class Metrics:
    """Raw metrics per window (NaN where missing): power (W), vibration ((m/s^2)^2), slip (m/s)."""

    power_w: NDArray[np.float64]
    vibration: NDArray[np.float64]
    slip_mps: NDArray[np.float64]
    u_cmd: NDArray[np.float64]
    u_odo: NDArray[np.float64]
    info: dict[str, Any] = field(default_factory=dict)

    def as_array(self) -> NDArray[np.float64]:
        """(K, 3) power, vibration, slip."""
        return np.stack([self.power_w, self.vibration, self.slip_mps], axis=1)


def _cumulative(t: NDArray[np.float64], y: NDArray[np.float64], hold: bool) -> NDArray[np.float64]:
    dt = np.diff(t)
    inc = y[:-1] * dt if hold else 0.5 * (y[:-1] + y[1:]) * dt
    return np.concatenate([[0.0], np.cumsum(inc)])


def _integral_to(
    t: NDArray[np.float64], y: NDArray[np.float64], c: NDArray[np.float64], x: NDArray[np.float64], hold: bool
) -> NDArray[np.float64]:
    """Integral of the interpolated y from t[0] to x (x clipped to the samples' span)."""
    x = np.clip(x, t[0], t[-1])
    j = np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2)
    h = x - t[j]
    if hold:
        return c[j] + y[j] * h
    slope = (y[j + 1] - y[j]) / (t[j + 1] - t[j])
    return c[j] + y[j] * h + 0.5 * slope * h * h


def mean_over(
    t: NDArray[np.float64], y: NDArray[np.float64], t0: NDArray[np.float64], t1: NDArray[np.float64],
    *, hold: bool = False,
) -> NDArray[np.float64]:  # fmt: skip
    """Time-weighted mean of y over each [t0_k, t1_k]: linear interpolation, or zero-order hold."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    t0 = np.asarray(t0, dtype=np.float64)
    t1 = np.asarray(t1, dtype=np.float64)
    if len(t) == 1:
        return np.full(t0.shape, float(y[0]))
    # Integrate y - y[0] and add y[0] back: a constant signal gives its value exactly.
    ref = float(y[0])
    y = y - ref
    c = _cumulative(t, y, hold)
    dur = t1 - t0
    num = _integral_to(t, y, c, t1, hold) - _integral_to(t, y, c, t0, hold)
    out: NDArray[np.float64] = np.where(dur > 0, ref + num / np.where(dur > 0, dur, 1.0), np.nan)
    return out


def power_metric(
    battery: Series, windows: Windows, *, current_sign: str = "auto"
) -> tuple[NDArray[np.float64], int]:
    """Mean electrical power per window (W) and the sign applied to the current (+1 or -1).

    ``current_sign="auto"`` negates the current when V*I is negative on average (ROS
    ``BatteryState`` reports a discharging current as negative), so power is positive.
    """
    p = battery.col("voltage") * battery.col("current")
    if current_sign == "negate":
        sign = -1
    elif current_sign == "as-is":
        sign = 1
    else:
        sign = -1 if len(p) and float(np.mean(p)) < 0 else 1
    return mean_over(battery.t, sign * p, windows.t_start, windows.t_end), sign


def slip_metric(
    cmd: Series, odom: Series, windows: Windows
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(slip |u_cmd - u_odo|, mean u_cmd, mean u_odo) per window (m/s)."""
    if not odom.has("u_odo"):
        raise SignalError("odometry has no longitudinal velocity column u_odo; slip needs it")
    u_cmd = mean_over(cmd.t, cmd.col("u_cmd"), windows.t_start, windows.t_end, hold=True)
    u_odo = mean_over(odom.t, odom.col("u_odo"), windows.t_start, windows.t_end)
    return np.abs(u_cmd - u_odo), u_cmd, u_odo


def _quat_gravity(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """R^T (0, 0, g) for body-to-world quaternions (N, 4) as x, y, z, w."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    # Third row of the rotation matrix R(q) = R^T e_z.
    r2 = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
    return GRAVITY * r2


def _lowpass(a: NDArray[np.float64], fs: float, cutoff: float) -> NDArray[np.float64]:
    from scipy.signal import butter, sosfiltfilt

    wn = min(cutoff / (fs / 2), 0.99)
    sos = butter(2, wn, output="sos")
    if a.shape[0] <= 3 * (2 * sos.shape[0] + 1):
        return np.broadcast_to(a.mean(axis=0), a.shape).copy()
    out: NDArray[np.float64] = sosfiltfilt(sos, a, axis=0)
    return out


def compensate_gravity(
    imu: Series, *, mode: str = "auto", fs: float | None = None, lowpass_hz: float = 0.3
) -> tuple[NDArray[np.float64], str]:
    """Gravity-compensated acceleration (N, 3) at the IMU samples and the method used.

    ``mode``: ``auto`` (orientation when the series has qx..qw, else low-pass), ``orientation``,
    ``lowpass`` or ``none``. The low-pass estimate runs on the samples as given at rate ``fs``
    (the median rate when None).

    Raises:
        SignalError: ``orientation`` was asked for but the IMU has no valid orientation.
    """
    a = imu.cols("ax", "ay", "az")
    has_q = all(imu.has(c) for c in ("qx", "qy", "qz", "qw"))
    if mode == "none":
        return a.copy(), "none"
    if mode == "orientation" or (mode == "auto" and has_q):
        if not has_q:
            raise SignalError("gravity = 'orientation' needs a valid IMU orientation; the IMU has none")
        return a - _quat_gravity(imu.cols("qx", "qy", "qz", "qw")), "orientation"
    rate = fs if fs is not None else imu.rate_hz
    return a - _lowpass(a, rate, lowpass_hz), f"lowpass {lowpass_hz:g} Hz"


def _band_power(
    acc: NDArray[np.float64], n_seg: int, nperseg: int, hop: int, win: NDArray[np.float64],
    weights: NDArray[np.float64], detrend: str,
) -> NDArray[np.float64]:  # fmt: skip
    """Band power of each of ``n_seg`` Welch segments of ``acc`` (segment j starts at j * hop)."""
    ramp = np.arange(nperseg) - (nperseg - 1) / 2.0
    ramp_ss = float(np.sum(ramp * ramp))
    band = np.zeros(n_seg)
    chunk = 4096
    for s0 in range(0, n_seg, chunk):
        s1 = min(n_seg, s0 + chunk)
        idx = (np.arange(s0, s1) * hop)[:, None] + np.arange(nperseg)[None, :]
        for k in range(3):
            seg = acc[idx, k]
            seg = seg - seg.mean(axis=1, keepdims=True)
            if detrend == "linear":
                seg = seg - (seg @ ramp / ramp_ss)[:, None] * ramp[None, :]
            spec = np.fft.rfft(seg * win[None, :], axis=1)
            band[s0:s1] += np.sum((spec.real**2 + spec.imag**2) * weights, axis=1)
    return band


def _auto_nperseg(n_samples: NDArray[np.float64], cap: int) -> int:
    n_min = float(np.percentile(n_samples, 5)) if n_samples.size else float(cap)
    target = max(n_min / 2.0, 8.0)
    return int(min(cap, 2 ** int(np.floor(np.log2(target)))))


def vibration_metric(
    imu: Series,
    windows: Windows,
    *,
    band_hz: tuple[float, float] = (1.0, 30.0),
    gravity: str = "auto",
    gravity_lowpass_hz: float = 0.3,
    resample_hz: float | None = None,
    nperseg: int = 0,
    nperseg_max: int = 256,
    detrend: str = "linear",
    block_s: float = 300.0,
) -> tuple[NDArray[np.float64], VibrationInfo]:
    """Welch band power of the gravity-compensated acceleration per window ((m/s^2)^2).

    ``detrend`` per segment: ``linear`` (default; keeps slow body motion out of the band
    with the short segments a distance window allows) or ``constant`` (scipy's default).
    Windows too short for one Welch segment get NaN (reported in ``info.notes``).

    The samples are resampled onto one grid from the first IMU sample and its Welch segments
    are computed ``block_s`` seconds at a time, reading only the IMU rows of that block
    (:meth:`Series.rows`; a spilled series reads them from disk): memory follows the block,
    the result does not depend on it (a low-pass gravity estimate runs over the block plus a
    margin of 20 time constants of the filter on each side).
    """
    from scipy.signal import get_window

    fs = float(resample_hz) if resample_hz else imu.rate_hz
    if not np.isfinite(fs) or fs <= 0 or len(imu) < 8:
        raise SignalError(f"the IMU has too few samples ({len(imu)}) for a vibration spectrum")
    notes: list[str] = []
    t0 = float(imu.t[0])
    n = int(np.floor((imu.t[-1] - t0) * fs)) + 1
    if gravity == "auto" and not all(imu.has(c) for c in ("qx", "qy", "qz", "qw")):
        gravity = "lowpass"
    if gravity in ("orientation", "auto"):
        method = "orientation"  # compensate_gravity refuses an IMU without orientation
    elif gravity == "lowpass":
        method = f"lowpass {gravity_lowpass_hz:g} Hz"
    else:
        method = "none"
    if nperseg <= 0:
        nperseg = _auto_nperseg(windows.duration * fs, nperseg_max)
    nperseg = int(min(nperseg, n))
    hop = max(nperseg // 2, 1)
    f_lo, f_hi = band_hz
    nyq = fs / 2
    if f_hi > nyq:
        notes.append(f"band upper edge {f_hi:g} Hz above Nyquist {nyq:g} Hz of the {fs:g} Hz IMU: capped")
        f_hi = nyq
    freqs = np.fft.rfftfreq(nperseg, 1.0 / fs)
    df = fs / nperseg
    in_band = (freqs >= f_lo) & (freqs <= f_hi)
    if not in_band.any():
        raise SignalError(
            f"no PSD bin in the band [{f_lo:g}, {f_hi:g}] Hz at {fs:g} Hz with nperseg = {nperseg}; "
            "widen the band or lengthen the window"
        )
    win = get_window("hann", nperseg)
    scale = 1.0 / (fs * float(np.sum(win * win)))
    one_sided = np.full(freqs.shape, 2.0)
    one_sided[0] = 1.0
    if nperseg % 2 == 0:
        one_sided[-1] = 1.0
    weights = (one_sided * scale * df * in_band)[None, :]
    if detrend not in ("linear", "constant"):
        raise SignalError(f"detrend must be 'linear' or 'constant', got {detrend!r}")
    n_seg = (n - nperseg) // hop + 1
    band = np.zeros(n_seg)
    seg_per_block = max(1, int(block_s * fs) // hop)
    margin = int(np.ceil(20.0 / (2 * np.pi * gravity_lowpass_hz) * fs)) if method.startswith("lowpass") else 0
    for s_lo in range(0, n_seg, seg_per_block):
        s_hi = min(n_seg, s_lo + seg_per_block)
        g_lo, g_hi = s_lo * hop, (s_hi - 1) * hop + nperseg  # grid samples the block's segments use
        e_lo, e_hi = max(0, g_lo - margin), min(n, g_hi + margin)
        tg = t0 + np.arange(e_lo, e_hi) / fs
        i0 = max(int(np.searchsorted(imu.t, tg[0], side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(imu.t, tg[-1], side="left")) + 1, len(imu))
        rows = imu.rows(i0, i1)
        if method == "orientation":
            a_c, _ = compensate_gravity(rows, mode="orientation")
        else:
            a_c = rows.cols("ax", "ay", "az")
        acc = np.stack([np.interp(tg, rows.t, a_c[:, k]) for k in range(3)], axis=1)
        if method.startswith("lowpass"):
            acc = acc - _lowpass(acc, fs, gravity_lowpass_hz)
        acc = acc[g_lo - e_lo : g_hi - e_lo]
        band[s_lo:s_hi] = _band_power(acc, s_hi - s_lo, nperseg, hop, win, weights, detrend)
    csum = np.concatenate([[0.0], np.cumsum(band)])
    # Segments lying inside each window; windows shorter than that use the segments centred in them.
    a_pos = (windows.t_start - t0) * fs
    b_pos = (windows.t_end - t0) * fs
    j0 = np.ceil(a_pos / hop - 1e-9).astype(np.int64)
    j1 = np.floor((b_pos - nperseg) / hop + 1e-9).astype(np.int64)
    short = j1 < j0
    c0 = np.ceil((a_pos - nperseg / 2) / hop - 1e-9).astype(np.int64)
    c1 = np.floor((b_pos - nperseg / 2) / hop + 1e-9).astype(np.int64)
    j0 = np.where(short, c0, j0)
    j1 = np.where(short, c1, j1)
    j0 = np.clip(j0, 0, n_seg)
    j1 = np.clip(j1, -1, n_seg - 1)
    count = j1 - j0 + 1
    ok = count > 0
    vib = np.full(len(windows), np.nan)
    vib[ok] = (csum[j1[ok] + 1] - csum[j0[ok]]) / count[ok]
    if (~ok).any():
        notes.append(f"{int((~ok).sum())} window(s) shorter than one Welch segment ({nperseg / fs:.3f} s)")
    return vib, VibrationInfo(fs, nperseg, (f_lo, f_hi), method, notes)
