"""numba kernels for the world raster lookups the robot makes every physics step."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

__all__ = ["posed_cells", "raster_cells"]


@numba.njit(cache=True)
def raster_cells(p: Any, ox: float, oy: float, res: float, h: int, w: int) -> tuple[Any, Any, Any]:
    """Row, column (clipped to the raster) and in-bounds flag of each (x, y) point of ``p`` (N, 2)."""
    n = p.shape[0]
    ii = np.empty(n, dtype=np.intp)
    jj = np.empty(n, dtype=np.intp)
    inside = np.empty(n, dtype=np.bool_)
    for k in range(n):
        j = math.floor((p[k, 0] - ox) / res)
        i = math.floor((p[k, 1] - oy) / res)
        inside[k] = 0 <= i < h and 0 <= j < w
        ii[k] = min(max(i, 0), h - 1)
        jj[k] = min(max(j, 0), w - 1)
    return ii, jj, inside


@numba.njit(cache=True)
def posed_cells(
    body: Any, x: float, y: float, yaw: float, ox: float, oy: float, res: float, h: int, w: int
) -> tuple[Any, Any, Any]:
    """:func:`raster_cells` of body-frame points (N, 2) placed at the pose (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    n = body.shape[0]
    p = np.empty((n, 2))
    for k in range(n):
        p[k, 0] = x + c * body[k, 0] - s * body[k, 1]
        p[k, 1] = y + s * body[k, 0] + c * body[k, 1]
    return raster_cells(p, ox, oy, res, h, w)
