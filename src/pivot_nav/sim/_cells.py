"""numba kernels for the world raster lookups the robot makes every physics step."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

__all__ = ["footprint_blocked", "footprint_surface", "posed_cells", "posed_ground_heights", "raster_cells"]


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


@numba.njit(cache=True)
def posed_ground_heights(
    body: Any, x: float, y: float, yaw: float, ox: float, oy: float, res: float, ground_z: Any
) -> Any:
    """Ground height (N,) under body-frame points (N, 2) placed at the pose; 0 outside the raster."""
    h, w = ground_z.shape
    ii, jj, inside = posed_cells(body, x, y, yaw, ox, oy, res, h, w)
    out = np.zeros(body.shape[0])
    for k in range(body.shape[0]):
        if inside[k]:
            out[k] = ground_z[ii[k], jj[k]]
    return out


@numba.njit(cache=True)
def footprint_surface(
    body: Any,
    x: float,
    y: float,
    yaw: float,
    ox: float,
    oy: float,
    res: float,
    obj_mat: Any,
    ground_mat: Any,
    default_material: int,
    no_material: int,
    traversable: Any,
    props: Any,
    drag: Any,
) -> tuple[int, Any, float]:
    """What the wheels touch under body-frame points (N, 2) placed at the pose (x, y, yaw).

    At each point the material is the object's where a traversable object (vegetation, a curb)
    lies there, else the ground's (``default_material`` off the raster). Returns the most common
    material (the lowest id on a tie), the mean of each column of ``props`` (materials x K) over
    the points, and the mean vegetation drag (0 where the wheels touch bare ground).
    """
    h, w = obj_mat.shape
    ii, jj, inside = posed_cells(body, x, y, yaw, ox, oy, res, h, w)
    n = body.shape[0]
    k = props.shape[1]
    counts = np.zeros(props.shape[0], np.int64)
    sums = np.zeros(k)
    veg = 0.0
    for q in range(n):
        m = default_material
        if inside[q]:
            m = ground_mat[ii[q], jj[q]]
            o = obj_mat[ii[q], jj[q]]
            if o != no_material and traversable[o]:
                m = o
                veg += drag[o]
        counts[m] += 1
        for c in range(k):
            sums[c] += props[m, c]
    best = 0
    for m in range(counts.shape[0]):
        if counts[m] > counts[best]:
            best = m
    return best, sums / n, veg / n


@numba.njit(cache=True)
def footprint_blocked(
    body: Any,
    x: float,
    y: float,
    yaw: float,
    ox: float,
    oy: float,
    res: float,
    obj_mat: Any,
    obj_top: Any,
    obj_bottom: Any,
    ground_z: Any,
    no_material: int,
    traversable: Any,
    clearance: float,
    height: float,
) -> bool:
    """True when a body-frame point at the pose lies on a non-traversable object in the band.

    The band is [clearance, height] above the ground of the cell, as in ``World.blocking_in``.
    """
    h, w = obj_mat.shape
    ii, jj, inside = posed_cells(body, x, y, yaw, ox, oy, res, h, w)
    for q in range(body.shape[0]):
        if not inside[q]:
            continue
        i, j = ii[q], jj[q]
        o = obj_mat[i, j]
        if o == no_material or traversable[o]:
            continue
        g = ground_z[i, j]
        if obj_top[i, j] - g > clearance and obj_bottom[i, j] - g < height:
            return True
    return False
