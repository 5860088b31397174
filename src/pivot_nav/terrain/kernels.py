"""Numba kernels of the geometric terrain assessment (compiled on first call, cached on disk).

Every kernel is a single pass over points or cells; the pipeline in
:mod:`pivot_nav.terrain.geometry` calls them in order. Grids are flattened row-major
(cell = i * width + j, row i along y, column j along x).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "accumulate_moments",
    "bin_points",
    "fit_planes",
    "fuse_cells",
    "max_step",
    "transform_finite",
]

# Moment slots per cell: n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz.
N_MOMENTS = 10


@njit(cache=True)
def transform_finite(
    xyz: NDArray[np.float32], matrix: NDArray[np.float64]
) -> tuple[NDArray[np.float32], int]:
    """``R p + t`` of the finite points; returns (M, 3) float32 points and the non-finite count."""
    n = xyz.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    m = 0
    r00, r01, r02, tx = matrix[0, 0], matrix[0, 1], matrix[0, 2], matrix[0, 3]
    r10, r11, r12, ty = matrix[1, 0], matrix[1, 1], matrix[1, 2], matrix[1, 3]
    r20, r21, r22, tz = matrix[2, 0], matrix[2, 1], matrix[2, 2], matrix[2, 3]
    for k in range(n):
        x = np.float64(xyz[k, 0])
        y = np.float64(xyz[k, 1])
        z = np.float64(xyz[k, 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        out[m, 0] = r00 * x + r01 * y + r02 * z + tx
        out[m, 1] = r10 * x + r11 * y + r12 * z + ty
        out[m, 2] = r20 * x + r21 * y + r22 * z + tz
        m += 1
    return out[:m], n - m


@njit(cache=True)
def bin_points(
    pts: NDArray[np.float32],
    sensor: NDArray[np.float64],
    min_range: float,
    max_range: float,
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
) -> tuple[NDArray[np.int32], NDArray[np.float64], int]:
    """Cell of each point (-1: outside the range limits or the grid) and per-cell minimum z.

    Returns (cell (M,) int32, zmin (H*W,) float64 with +inf in empty cells, points kept).
    """
    n = pts.shape[0]
    cell = np.empty(n, dtype=np.int32)
    zmin = np.full(height * width, np.inf)
    r2_lo = min_range * min_range
    r2_hi = max_range * max_range
    inv = 1.0 / resolution
    kept = 0
    for k in range(n):
        x = np.float64(pts[k, 0])
        y = np.float64(pts[k, 1])
        z = np.float64(pts[k, 2])
        dx = x - sensor[0]
        dy = y - sensor[1]
        dz = z - sensor[2]
        r2 = dx * dx + dy * dy + dz * dz
        if r2 < r2_lo or r2 > r2_hi:
            cell[k] = -1
            continue
        fj = math.floor((x - origin_x) * inv)
        fi = math.floor((y - origin_y) * inv)
        if fi < 0 or fj < 0 or fi >= height or fj >= width:
            cell[k] = -1
            continue
        c = np.int32(fi) * width + np.int32(fj)
        cell[k] = c
        kept += 1
        if z < zmin[c]:
            zmin[c] = z
    return cell, zmin, kept


@njit(cache=True)
def accumulate_moments(
    pts: NDArray[np.float32],
    cell: NDArray[np.int32],
    ground: NDArray[np.float64],
    ref: NDArray[np.float64],
    ground_band: float,
    band_top: float,
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32], NDArray[np.float64]]:
    """One pass: plane moments of ground-band points, clearance-band and overhang counts, top z.

    A point at height ``h = z - ground[cell]`` is ground when ``h <= ground_band``, in the
    clearance band when ``ground_band < h <= band_top`` and an overhang above. Moments use
    coordinates relative to ``ref`` (the sensor position), in float64, so that neighbouring
    cells' moments add up directly.

    Returns (moments (H*W, 10), band count (H*W,), overhang count (H*W,), top z of the
    non-overhang points (H*W,), -inf where none).
    """
    ncell = ground.shape[0]
    mom = np.zeros((ncell, N_MOMENTS))
    band = np.zeros(ncell, dtype=np.int32)
    over = np.zeros(ncell, dtype=np.int32)
    top = np.full(ncell, -np.inf)
    rx, ry, rz = ref[0], ref[1], ref[2]
    for k in range(pts.shape[0]):
        c = cell[k]
        if c < 0:
            continue
        z = np.float64(pts[k, 2])
        h = z - ground[c]
        if h > band_top:
            over[c] += 1
            continue
        if z > top[c]:
            top[c] = z
        if h > ground_band:
            band[c] += 1
            continue
        x = np.float64(pts[k, 0]) - rx
        y = np.float64(pts[k, 1]) - ry
        z -= rz
        mom[c, 0] += 1.0
        mom[c, 1] += x
        mom[c, 2] += y
        mom[c, 3] += z
        mom[c, 4] += x * x
        mom[c, 5] += x * y
        mom[c, 6] += x * z
        mom[c, 7] += y * y
        mom[c, 8] += y * z
        mom[c, 9] += z * z
    return mom, band, over, top


@njit(cache=True)
def _smallest_eigen(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> tuple[float, float, float, float, float]:
    """Smallest eigenpair and the middle eigenvalue of a symmetric 3x3 matrix (closed form).

    Eigenvalues by the trigonometric method; the eigenvector of the smallest from the widest
    cross product of two rows of ``A - l I``; the eigenvalue is then refined by the Rayleigh
    quotient ``n^T A n``, which is exact to rounding even for nearly flat cells where the
    trigonometric value loses digits. Returns (l_min, l_mid, nx, ny, nz).
    """
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    q = (a00 + a11 + a22) / 3.0
    b00 = a00 - q
    b11 = a11 - q
    b22 = a22 - q
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1
    if p2 <= 1e-300:
        return q, q, 0.0, 0.0, 1.0
    p = math.sqrt(p2 / 6.0)
    inv = 1.0 / p
    c00 = b00 * inv
    c11 = b11 * inv
    c22 = b22 * inv
    c01 = a01 * inv
    c02 = a02 * inv
    c12 = a12 * inv
    det = c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02)
    r = min(1.0, max(-1.0, 0.5 * det))
    phi = math.acos(r) / 3.0
    l_max = q + 2.0 * p * math.cos(phi)
    l_min = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
    l_mid = 3.0 * q - l_max - l_min
    # Rows of A - l_min I; their cross products are parallel to the eigenvector.
    r0x, r0y, r0z = a00 - l_min, a01, a02
    r1x, r1y, r1z = a01, a11 - l_min, a12
    r2x, r2y, r2z = a02, a12, a22 - l_min
    ax, ay, az = r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x
    bx, by, bz = r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x
    cx, cy, cz = r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x
    na = ax * ax + ay * ay + az * az
    nb = bx * bx + by * by + bz * bz
    nc = cx * cx + cy * cy + cz * cz
    if na >= nb and na >= nc:
        vx, vy, vz, nn = ax, ay, az, na
    elif nb >= nc:
        vx, vy, vz, nn = bx, by, bz, nb
    else:
        vx, vy, vz, nn = cx, cy, cz, nc
    if nn <= 1e-300:
        # Two smallest eigenvalues coincide (points on a line or a point): no unique normal.
        return l_min, l_mid, 0.0, 0.0, 1.0
    s = 1.0 / math.sqrt(nn)
    vx *= s
    vy *= s
    vz *= s
    if vz < 0.0:
        vx, vy, vz = -vx, -vy, -vz
    rayleigh = (
        a00 * vx * vx + a11 * vy * vy + a22 * vz * vz + 2.0 * (a01 * vx * vy + a02 * vx * vz + a12 * vy * vz)
    )
    return max(rayleigh, 0.0), l_mid, vx, vy, vz


@njit(cache=True)
def fit_planes(
    own: NDArray[np.float64],
    height: int,
    width: int,
    radius: int,
    centres: NDArray[np.float64],
    min_points: int,
    min_spread: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Per-cell PCA plane of the ground-band points from their moments.

    The plane is fitted on the summed moments of the cell and its neighbours within
    ``radius`` cells (the block); it needs ``min_points`` points whose horizontal spread
    (std along the narrower horizontal principal axis) is at least ``min_spread``,
    otherwise the points lie on a line (one scan ring) and the normal is undefined. The
    roughness is the RMS distance of the cell's ``own`` points to that plane, the surface
    height is the plane through the own points' centroid evaluated at the cell centre
    (``centres`` (H*W, 2), same reference as the moments).

    Returns (slope rad, roughness m, surface z, plane-valid mask); slope and roughness are
    NaN without a valid plane, the surface is then the own points' mean z.
    """
    ncell = own.shape[0]
    slope = np.full(ncell, np.nan)
    rough = np.full(ncell, np.nan)
    surf = np.full(ncell, np.nan)
    valid = np.zeros(ncell, dtype=np.bool_)
    spread2 = min_spread * min_spread
    b = np.empty(N_MOMENTS)
    for c in range(ncell):
        n = own[c, 0]
        if n <= 0.0:
            continue
        inv = 1.0 / n
        ox = own[c, 1] * inv
        oy = own[c, 2] * inv
        oz = own[c, 3] * inv
        surf[c] = oz
        i = c // width
        j = c - i * width
        b[:] = 0.0
        for ii in range(max(0, i - radius), min(height, i + radius + 1)):
            for jj in range(max(0, j - radius), min(width, j + radius + 1)):
                src = ii * width + jj
                if own[src, 0] > 0.0:
                    for q in range(N_MOMENTS):
                        b[q] += own[src, q]
        nb = b[0]
        if nb < min_points:
            continue
        binv = 1.0 / nb
        mx = b[1] * binv
        my = b[2] * binv
        mz = b[3] * binv
        cxx = b[4] * binv - mx * mx
        cxy = b[5] * binv - mx * my
        cxz = b[6] * binv - mx * mz
        cyy = b[7] * binv - my * my
        cyz = b[8] * binv - my * mz
        czz = b[9] * binv - mz * mz
        # The points must cover an area, not a line (one scan ring): smaller xy eigenvalue.
        half = 0.5 * (cxx - cyy)
        if 0.5 * (cxx + cyy) - math.sqrt(half * half + cxy * cxy) < spread2:
            continue
        _lmin, _lmid, nx, ny, nz = _smallest_eigen(cxx, cxy, cxz, cyy, cyz, czz)
        if nz <= 1e-6:
            continue
        valid[c] = True
        slope[c] = math.acos(min(1.0, nz))
        # Own points about the block plane: n^T C_own n + (n . (m_own - m_block))^2.
        vxx = own[c, 4] * inv - ox * ox
        vxy = own[c, 5] * inv - ox * oy
        vxz = own[c, 6] * inv - ox * oz
        vyy = own[c, 7] * inv - oy * oy
        vyz = own[c, 8] * inv - oy * oz
        vzz = own[c, 9] * inv - oz * oz
        var = (
            nx * nx * vxx
            + ny * ny * vyy
            + nz * nz * vzz
            + 2.0 * (nx * ny * vxy + nx * nz * vxz + ny * nz * vyz)
        )
        off = nx * (ox - mx) + ny * (oy - my) + nz * (oz - mz)
        rough[c] = math.sqrt(max(var, 0.0) + off * off)
        surf[c] = oz + (nx * (ox - centres[c, 0]) + ny * (oy - centres[c, 1])) / nz
    return slope, rough, surf, valid


@njit(cache=True)
def max_step(surface: NDArray[np.float64]) -> NDArray[np.float64]:
    """Largest absolute height difference of each cell to its 8 neighbours (NaN ignored)."""
    h, w = surface.shape
    out = np.full((h, w), np.nan)
    for i in range(h):
        for j in range(w):
            z = surface[i, j]
            if not math.isfinite(z):
                continue
            best = 0.0
            for di in range(-1, 2):
                ii = i + di
                if ii < 0 or ii >= h:
                    continue
                for dj in range(-1, 2):
                    jj = j + dj
                    if jj < 0 or jj >= w:
                        continue
                    zn = surface[ii, jj]
                    if math.isfinite(zn):
                        d = abs(zn - z)
                        if d > best:
                            best = d
            out[i, j] = best
    return out


@njit(cache=True)
def fuse_cells(
    n_ground: NDArray[np.float64],
    band: NDArray[np.int32],
    top: NDArray[np.float64],
    ground: NDArray[np.float64],
    surface: NDArray[np.float64],
    slope: NDArray[np.float64],
    rough: NDArray[np.float64],
    step: NDArray[np.float64],
    valid: NDArray[np.bool_],
    params: NDArray[np.float64],
) -> tuple[
    NDArray[np.float32], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float32], NDArray[np.float32]
]:
    """Per cell (H, W): occupied band, lethal limits and the weighted cost.

    ``params`` = (min_obstacle_height, min_band_points, max_slope rad, max_step, max_roughness,
    slope_weight, roughness_weight, step_weight, sparse_penalty, unknown_cost, cell area).
    Band points count only where the cell's highest point also rises ``min_obstacle_height``
    above the fitted ground surface (own, else the highest neighbouring one, never below the
    opening). Returns (cost, lethal, unknown, density, height).
    """
    h, w = n_ground.shape
    min_obst, min_band, max_slope, max_step_, max_rough = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
    )
    ws, wr, wst, sparse, unknown_cost, area = (
        params[5],
        params[6],
        params[7],
        params[8],
        params[9],
        params[10],
    )
    total = ws + wr + wst
    if total <= 0.0:
        total = 1.0
    cost = np.empty((h, w), dtype=np.float32)
    lethal = np.zeros((h, w), dtype=np.bool_)
    unknown = np.zeros((h, w), dtype=np.bool_)
    density = np.full((h, w), np.nan, dtype=np.float32)
    height = np.full((h, w), np.nan, dtype=np.float32)
    for i in range(h):
        for j in range(w):
            n = n_ground[i, j] + band[i, j]
            if n <= 0:
                unknown[i, j] = True
                cost[i, j] = unknown_cost
                continue
            density[i, j] = n / area
            height[i, j] = top[i, j] - ground[i, j]
            occupied = False
            if band[i, j] >= min_band:
                ref = surface[i, j]
                if not math.isfinite(ref):
                    ref = -np.inf
                    for ii in range(max(0, i - 1), min(h, i + 2)):
                        for jj in range(max(0, j - 1), min(w, j + 2)):
                            s = surface[ii, jj]
                            if math.isfinite(s) and s > ref:
                                ref = s
                ref = max(ref, ground[i, j])
                occupied = top[i, j] - ref > min_obst
            c = 0.0
            s = slope[i, j]
            if math.isfinite(s):
                c += ws * min(1.0, s / max_slope)
            r = rough[i, j]
            if math.isfinite(r):
                c += wr * min(1.0, r / max_rough)
            st = step[i, j]
            if math.isfinite(st):
                c += wst * min(1.0, st / max_step_)
            c /= total
            if not valid[i, j]:
                c += sparse
            if occupied or (math.isfinite(s) and s > max_slope) or (math.isfinite(st) and st > max_step_):
                lethal[i, j] = True
                c = 1.0
            cost[i, j] = min(1.0, max(0.0, c))
    return cost, lethal, unknown, density, height
