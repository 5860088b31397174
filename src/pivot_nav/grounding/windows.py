"""Distance windows (paper section III-C): D_k = [d_k - dd/2, d_k + dd/2] and their times W_k.

The travelled distance d(t) accumulates odometry displacements; a move shorter than
``min_step_m`` from the last counted position is not counted, so odometry jitter while the
robot stands still does not grow d. The window boundary times t_k-, t_k+ are the first times d
reaches the boundaries (linear interpolation between odometry samples), so stationary time
creates no window. A window is skipped, with its reason, when the robot is slower than
``min_speed_mps`` across it or stands still inside it for longer than ``max_stop_s``, when
it touches a gap longer than ``max_gap_s`` in a signal, or when it lies outside a signal's
time span.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.errors import InsufficientDataError, SignalError
from pivot_nav.grounding.signals import Series

__all__ = ["SkippedWindow", "Windows", "find_gaps", "make_windows", "travelled_distance"]


@dataclass(frozen=True)
class SkippedWindow:
    """A window that was not evaluated: its centre (m), time span (s) and why."""

    d: float
    t_start: float
    t_end: float
    reason: str


@dataclass
class Windows:
    """The evaluated windows: centres and boundaries in distance (m) and time (s), (K,) each."""

    d: NDArray[np.float64]
    d_start: NDArray[np.float64]
    d_end: NDArray[np.float64]
    t_start: NDArray[np.float64]
    t_end: NDArray[np.float64]
    skipped: list[SkippedWindow] = field(default_factory=list)
    total_distance_m: float = 0.0

    def __len__(self) -> int:
        return int(self.d.shape[0])

    @property
    def duration(self) -> NDArray[np.float64]:
        """Delta t_k (s)."""
        return self.t_end - self.t_start

    def select(self, keep: NDArray[np.bool_], reasons: list[str] | None = None) -> Windows:
        """Keep the windows where ``keep``; the others join ``skipped`` with ``reasons[k]``."""
        skipped = list(self.skipped)
        for k in np.flatnonzero(~keep):
            why = reasons[k] if reasons is not None else "dropped"
            skipped.append(SkippedWindow(float(self.d[k]), float(self.t_start[k]), float(self.t_end[k]), why))
        skipped.sort(key=lambda s: s.d)
        return Windows(
            self.d[keep], self.d_start[keep], self.d_end[keep], self.t_start[keep], self.t_end[keep],
            skipped, self.total_distance_m,
        )  # fmt: skip


def _hysteresis_distance(xyz: NDArray[np.float64], min_step: float) -> NDArray[np.float64]:
    from numba import njit

    global _HYST
    if _HYST is None:

        @njit(cache=True)  # type: ignore[misc]
        def _run(p: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
            n = p.shape[0]
            d = np.zeros(n)
            ref = p[0].copy()
            acc = 0.0
            for i in range(1, n):
                s = 0.0
                for k in range(p.shape[1]):
                    s += (p[i, k] - ref[k]) ** 2
                s = np.sqrt(s)
                if s >= eps:
                    acc += s
                    ref[:] = p[i]
                d[i] = acc
            return d

        _HYST = _run
    out: NDArray[np.float64] = _HYST(np.ascontiguousarray(xyz, dtype=np.float64), float(min_step))
    return out


_HYST: Any = None


def travelled_distance(xyz: NDArray[Any], *, min_step_m: float = 0.0) -> NDArray[np.float64]:
    """Cumulative distance d (N,) along positions (N, 2|3); moves < ``min_step_m`` are not counted."""
    p = np.asarray(xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] == 0:
        raise SignalError(f"positions must be a non-empty (N, 2|3) array, got shape {p.shape}")
    if min_step_m <= 0:
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(step)])
    return _hysteresis_distance(p, min_step_m)


def _time_at(d: NDArray[np.float64], t: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """First time at which the non-decreasing d reaches each value of b (interpolated)."""
    i = np.clip(np.searchsorted(d, b, side="left"), 1, len(d) - 1)
    d0, d1 = d[i - 1], d[i]
    frac = np.where(d1 > d0, (b - d0) / np.where(d1 > d0, d1 - d0, 1.0), 0.0)
    return t[i - 1] + np.clip(frac, 0.0, 1.0) * (t[i] - t[i - 1])


def find_gaps(t: NDArray[np.float64], max_gap_s: float) -> NDArray[np.float64]:
    """(G, 2) start/end times of the intervals between samples longer than ``max_gap_s``."""
    dt = np.diff(t)
    k = np.flatnonzero(dt > max_gap_s)
    return np.stack([t[k], t[k + 1]], axis=1) if k.size else np.zeros((0, 2))


def make_windows(
    odom: Series,
    *,
    window_m: float,
    stride_m: float,
    min_step_m: float = 0.02,
    min_speed_mps: float = 0.05,
    max_stop_s: float = 2.0,
    max_gap_s: float = 0.5,
    signals: Mapping[str, Series] | None = None,
) -> Windows:
    """Windows along the odometry track, with skipped ones and their reasons.

    Args:
        odom: odometry positions (columns x, y, optional z).
        window_m: window length dd (m); stride_m: distance between centres (m).
        signals: other signals whose gaps and time spans invalidate windows (name -> series).

    Raises:
        InsufficientDataError: the drive is shorter than one window.
    """
    xyz = odom.cols("x", "y", "z") if odom.has("z") else odom.cols("x", "y")
    d = travelled_distance(xyz, min_step_m=min_step_m)
    total = float(d[-1]) if len(d) else 0.0
    if total < window_m:
        raise InsufficientDataError(
            f"the drive covers {total:.2f} m of odometry, less than one {window_m} m window; "
            "use a longer log or a shorter window (grounding.window_m / --window)"
        )
    n = int(np.floor((total - window_m) / stride_m + 1e-9)) + 1
    centre = window_m / 2 + stride_m * np.arange(n, dtype=np.float64)
    d0, d1 = centre - window_m / 2, centre + window_m / 2
    t0, t1 = _time_at(d, odom.t, d0), _time_at(d, odom.t, d1)
    win = Windows(centre, d0, d1, t0, t1, [], total)
    reasons = [""] * n
    keep = np.ones(n, dtype=bool)
    dur = t1 - t0
    speed = np.where(dur > 0, window_m / np.where(dur > 0, dur, 1.0), 0.0)
    for k in np.flatnonzero(speed < min_speed_mps):
        keep[k] = False
        reasons[k] = f"stationary: mean speed {speed[k]:.3f} m/s below min_speed_mps = {min_speed_mps}"
    # Standstills inside a window: no counted move for longer than max_stop_s.
    moved = np.flatnonzero(np.diff(d) > 0) + 1
    t_moves = odom.t[np.concatenate([[0], moved])]
    stops = np.flatnonzero(np.diff(t_moves) > max_stop_s)
    for s0, s1 in zip(t_moves[stops], t_moves[stops + 1], strict=True):
        # The last standstill sample is where the robot starts again: strict overlap only.
        hit = keep & (t0 < s1 - 1e-6) & (t1 > s0 + 1e-6) & (t1 - t0 > max_stop_s)
        for k in np.flatnonzero(hit):
            keep[k] = False
            reasons[k] = (
                f"stationary: a {s1 - s0:.1f} s standstill at t = {s0:.3f} s (max_stop_s = {max_stop_s})"
            )
    streams: dict[str, Series] = {"odom": odom, **dict(signals or {})}
    for name, s in streams.items():
        lo, hi = s.span
        out = keep & ((t0 < lo - 1e-6) | (t1 > hi + 1e-6))  # sub-microsecond: clock arithmetic
        for k in np.flatnonzero(out):
            keep[k] = False
            reasons[k] = f"outside the {name} signal's time span [{lo:.3f}, {hi:.3f}] s"
        gaps = find_gaps(s.t, max_gap_s)
        if gaps.size:
            # A window touches a gap when the gap interval overlaps [t0, t1].
            j = np.searchsorted(gaps[:, 1], t0, side="right")
            jj = np.clip(j, 0, len(gaps) - 1)
            hit = keep & (j < len(gaps)) & (gaps[jj, 0] < t1)
            for k in np.flatnonzero(hit):
                g0, g1 = gaps[jj[k]]
                keep[k] = False
                reasons[k] = f"{name} gap of {g1 - g0:.3f} s at t = {g0:.3f} s (max_gap_s = {max_gap_s})"
    return win.select(keep, reasons)
