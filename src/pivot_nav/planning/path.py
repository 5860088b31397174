"""The taught path in curvilinear form: p = arc length along it, q = lateral offset (+q left).

The path is resampled densely (``spacing``); position is linear between samples and the
heading is a smoothed, unwrapped angle also linear between samples, so the map
``(p, q) -> r(p) + q n(p)`` is continuous and its inverse is computed exactly (Newton steps on
the nearest chord). Beyond either end the path continues straight.

Folding: where ``|q|`` exceeds the local turning radius on the inside of a bend, offset curves
would fold over each other. There the lateral offset is clamped to ``0.8`` times the local
radius (a smooth per-p limit on the inner side only), so the map never folds: points farther
inside than the limit collapse onto it. Such (p, q) do not round-trip; every (x, y) still maps
to a (p, q) whose image is the nearest reachable point.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.planning.errors import PlanningError

__all__ = ["TaughtPath"]

_FOLD_FRACTION = 0.8
_NO_LIMIT = 1.0e6


class TaughtPath:
    """A taught path with vectorised (p, q) <-> (x, y) transforms.

    Build with :meth:`from_points` or :meth:`from_csv`.

    Attributes:
        array: (K, 6) float64 rows (p, x, y, heading, q_limit_left, q_limit_right) of the
            dense resampling used by the planner's kernels.
        points: the distinct input points (N, 2).
        length: total arc length (m).
    """

    def __init__(self, array: NDArray[np.float64], points: NDArray[np.float64], spacing: float) -> None:
        self.array = np.ascontiguousarray(array, dtype=np.float64)
        self.points = points
        self.spacing = float(spacing)
        self.length = float(array[-1, 0])

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_points(cls, points: Any, *, spacing: float = 0.1, heading_smoothing: float = 0.3) -> TaughtPath:
        """Build from a polyline of positions (N, 2) or poses (N, 3) in the odometry frame.

        A yaw column is accepted and ignored: p is pure arc length and the heading comes from
        the geometry. Consecutive duplicates are dropped.

        Args:
            points: (N, 2) x, y or (N, 3) x, y, yaw (m, rad).
            spacing: resampling step along p (m).
            heading_smoothing: Gaussian smoothing of the heading along p (m); turns a sharp
                polyline corner into a bend of finite radius.

        Raises:
            PlanningError: wrong shape, NaN/inf values, or fewer than two distinct points.
        """
        try:
            pts = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise PlanningError("taught path must be numbers shaped (N, 2) or (N, 3)") from None
        if pts.ndim != 2 or pts.shape[1] not in (2, 3):
            raise PlanningError(f"taught path must be shaped (N, 2) x,y or (N, 3) x,y,yaw, got {pts.shape}")
        if not np.isfinite(pts).all():
            bad = int(np.argwhere(~np.isfinite(pts))[0, 0])
            raise PlanningError(
                f"taught path has a NaN or infinite value (row {bad}); all values must be finite"
            )
        if not (
            np.isfinite(spacing) and spacing > 0 and np.isfinite(heading_smoothing) and heading_smoothing >= 0
        ):
            raise PlanningError("spacing must be > 0 and heading_smoothing >= 0")
        xy = pts[:, :2]
        keep = np.ones(len(xy), bool)
        if len(xy) > 1:
            keep[1:] = np.hypot(*(np.diff(xy, axis=0).T)) > 1e-6
        xy = xy[keep]
        if len(xy) < 2:
            raise PlanningError(f"taught path needs at least two distinct points, got {len(xy)}")
        seg = np.hypot(*(np.diff(xy, axis=0).T))
        s = np.concatenate([[0.0], np.cumsum(seg)])
        total = float(s[-1])
        n = max(2, math.ceil(total / spacing) + 1)
        p = np.linspace(0.0, total, n)
        x = np.interp(p, s, xy[:, 0])
        y = np.interp(p, s, xy[:, 1])
        # Resampling can land two samples within a hair of each other at a corner; keep p
        # strictly increasing by the resampled arc length itself.
        chord = np.hypot(np.diff(x), np.diff(y))
        good = np.concatenate([[True], chord > 1e-9])
        x, y = x[good], y[good]
        chord = np.hypot(np.diff(x), np.diff(y))
        p = np.concatenate([[0.0], np.cumsum(chord)])
        seg_heading = np.unwrap(np.arctan2(np.diff(y), np.diff(x)))
        heading = np.empty(len(p))
        heading[0] = seg_heading[0]
        heading[-1] = seg_heading[-1]
        heading[1:-1] = 0.5 * (seg_heading[:-1] + seg_heading[1:])
        sigma = heading_smoothing / spacing
        if sigma > 0 and len(p) > 2:
            heading = ndimage.gaussian_filter1d(heading, sigma, mode="nearest")
        lim_left, lim_right = _fold_limits(p, heading, seg_heading, spacing)
        array = np.stack([p, x, y, heading, lim_left, lim_right], axis=1)
        return cls(array, xy, spacing)

    @classmethod
    def from_csv(cls, path: str | Path, **kwargs: Any) -> TaughtPath:
        """Read ``x,y[,yaw]`` rows from a CSV file (a header row naming x, y[, yaw] is optional).

        Raises:
            PlanningError: the file is missing, has no numeric rows, or fails :meth:`from_points`.
        """
        p = Path(path)
        if not p.is_file():
            raise PlanningError(f"taught path file {p} does not exist")
        try:
            rows = list(csv.reader(p.read_text(encoding="utf-8").splitlines()))
        except (OSError, UnicodeDecodeError) as exc:
            raise PlanningError(f"taught path file {p} cannot be read: {exc}") from None
        rows = [r for r in rows if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
        if not rows:
            raise PlanningError(f"taught path file {p} is empty; expected rows x,y[,yaw]")
        cols = [0, 1, 2]
        header = [c.strip().lower() for c in rows[0]]
        if not _is_number(header[0]):
            if "x" not in header or "y" not in header:
                raise PlanningError(f"taught path file {p}: header {rows[0]} must name columns x and y")
            cols = [header.index("x"), header.index("y")] + ([header.index("yaw")] if "yaw" in header else [])
            rows = rows[1:]
        else:
            cols = cols[: min(3, len(rows[0]))]
        try:
            data = [[float(r[c]) for c in cols] for r in rows]
        except (ValueError, IndexError):
            raise PlanningError(
                f"taught path file {p} has a non-numeric or short row; expected x,y[,yaw]"
            ) from None
        if not data or len(cols) < 2:
            raise PlanningError(f"taught path file {p} has no x,y rows")
        try:
            return cls.from_points(np.asarray(data), **kwargs)
        except PlanningError as exc:
            raise PlanningError(f"taught path file {p}: {exc}") from None

    # ------------------------------------------------------------------ transforms
    def to_xy(self, p: Any, q: Any = 0.0) -> NDArray[np.float64]:
        """World points (N, 2) of curvilinear coordinates (arrays broadcast together)."""
        from pivot_nav.planning._kernels import map_pq

        pp, qq = np.broadcast_arrays(np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64))
        pq = np.ascontiguousarray(np.stack([pp.ravel(), qq.ravel()], axis=1))
        return np.asarray(map_pq(self.array, pq)[:, :2])

    def heading(self, p: Any) -> NDArray[np.float64]:
        """Heading (rad, wrapped to [-pi, pi)) of the path at arc lengths ``p``."""
        h = np.interp(np.asarray(p, dtype=np.float64).ravel(), self.array[:, 0], self.array[:, 3])
        return np.asarray((h + np.pi) % (2 * np.pi) - np.pi)

    def to_pq(
        self, xy: Any, *, p_hint: float | None = None, window: float | None = None
    ) -> NDArray[np.float64]:
        """Curvilinear coordinates (N, 2) of world points (N, 2).

        Args:
            xy: world points.
            p_hint: search only the path within ``window`` of this arc length (so a path that
                crosses itself is resolved by where the robot is along it).
            window: half-width of the search (m, default 5).
        """
        from pivot_nav.planning._kernels import pq_from_xy

        pts = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        if not np.isfinite(pts).all():
            raise PlanningError("points to project must be finite")
        if p_hint is None:
            lo, hi = 0, len(self.array) - 1
        else:
            w = 5.0 if window is None else float(window)
            lo, hi = self._segment_range(p_hint - w, p_hint + w)
        return np.asarray(pq_from_xy(self.array, pts, lo, hi)[:, :2])

    def project(
        self, x: float, y: float, *, last_p: float | None = None, ahead: float = 5.0, behind: float = 1.0
    ) -> tuple[float, float]:
        """(p, q) of the robot at (x, y).

        With ``last_p`` only [last_p - behind, last_p + ahead] is searched, so a path that
        loops back or crosses itself does not make the projection jump.
        """
        from pivot_nav.planning._kernels import pq_from_xy

        if not (math.isfinite(x) and math.isfinite(y)):
            raise PlanningError(f"robot position must be finite, got ({x}, {y})")
        if last_p is None:
            lo, hi = 0, len(self.array) - 1
        else:
            lo, hi = self._segment_range(last_p - behind, last_p + ahead)
        r = pq_from_xy(self.array, np.array([[x, y]], dtype=np.float64), lo, hi)
        return float(r[0, 0]), float(r[0, 1])

    def pose_at(self, p: float) -> tuple[float, float, float]:
        """(x, y, yaw) on the path at arc length ``p`` (clamped to [0, length])."""
        pc = min(max(float(p), 0.0), self.length)
        xy = self.to_xy(pc, 0.0)[0]
        return float(xy[0]), float(xy[1]), float(self.heading(pc)[0])

    def lateral_limits(self, p: Any) -> NDArray[np.float64]:
        """(N, 2) anti-folding limits (left, right) of |q| at arc lengths ``p`` (m)."""
        pp = np.asarray(p, dtype=np.float64).ravel()
        a = self.array
        return np.stack([np.interp(pp, a[:, 0], a[:, 4]), np.interp(pp, a[:, 0], a[:, 5])], axis=1)

    def _segment_range(self, p_lo: float, p_hi: float) -> tuple[int, int]:
        P = self.array[:, 0]
        lo = int(np.searchsorted(P, p_lo, side="right")) - 1
        hi = int(np.searchsorted(P, p_hi, side="left")) + 1
        return max(0, lo), min(len(P) - 1, max(hi, lo + 2))

    def __repr__(self) -> str:
        return f"TaughtPath(length={self.length:.2f} m, samples={len(self.array)})"


def _fold_limits(
    p: NDArray[np.float64], heading: NDArray[np.float64], seg_heading: NDArray[np.float64], spacing: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-sample limits of +q and -q that keep the offset map from folding."""
    dp = np.diff(p)
    kappa = np.diff(heading) / dp
    # Chord direction vs smoothed heading: the map's tangential speed is cos(dev) - q*kappa.
    cos_dev = np.minimum(np.cos(heading[:-1] - seg_heading), np.cos(heading[1:] - seg_heading))
    cos_dev = np.clip(cos_dev, 0.05, 1.0)
    with np.errstate(divide="ignore"):
        lim_seg = np.where(np.abs(kappa) > 1e-9, _FOLD_FRACTION * cos_dev / np.abs(kappa), _NO_LIMIT)
    left_seg = np.where(kappa > 0, lim_seg, _NO_LIMIT)
    right_seg = np.where(kappa < 0, lim_seg, _NO_LIMIT)
    left = np.minimum(np.concatenate([left_seg[:1], left_seg]), np.concatenate([left_seg, left_seg[-1:]]))
    right = np.minimum(
        np.concatenate([right_seg[:1], right_seg]), np.concatenate([right_seg, right_seg[-1:]])
    )
    size = 2 * max(1, round(0.5 / spacing)) + 1
    left = ndimage.minimum_filter1d(left, size, mode="nearest")
    right = ndimage.minimum_filter1d(right, size, mode="nearest")
    return np.minimum(left, _NO_LIMIT), np.minimum(right, _NO_LIMIT)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
