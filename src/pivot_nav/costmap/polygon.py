"""Small 2-D polygon helpers shared by the costmap, planner and semantic parts."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.errors import CostmapError

__all__ = ["as_polygon", "points_in_polygon"]


def as_polygon(polygon: Any) -> NDArray[np.float64]:
    """Validate a polygon given as a sequence of (x, y) vertices; return (K, 2) float64.

    Raises:
        CostmapError: fewer than three vertices or non-finite coordinates.
    """
    poly = np.asarray(polygon, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise CostmapError(f"a polygon needs at least three (x, y) vertices, got shape {poly.shape}")
    if not np.isfinite(poly).all():
        raise CostmapError("polygon vertices must be finite")
    return poly


def points_in_polygon(points: NDArray[Any], polygon: Any) -> NDArray[np.bool_]:
    """Even-odd test of (N, 2) points against a polygon; vectorised over points and edges."""
    poly = as_polygon(polygon)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    x = pts[:, 0:1]
    y = pts[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    inside = np.logical_and(crosses, x < x_at)
    return np.asarray(np.count_nonzero(inside, axis=1) % 2 == 1)
