"""Numba kernels of the geometric terrain assessment (compiled on first call, cached on disk).

The pipeline in :mod:`pivot_nav.terrain.geometry` calls them in order: two passes over the
points (:func:`bin_scan`, :func:`classify_points`) and passes over the observed cells only
(:func:`fit_planes`, :func:`fuse_cells`), with the ground opening (:func:`grey_opening`) on
the grid in between. Grids are flattened row-major (cell = i * width + j, row i along y,
column j along x). Observed cells get a compact *slot* (0..K-1, in order of first hit), so
the per-cell accumulators hold K rows instead of one per grid cell.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "add_moments",
    "bin_scan",
    "cell_of",
    "classify_points",
    "fit_planes",
    "fuse_cells",
    "grey_opening",
    "in_range",
    "odom_point",
    "pose_rows",
    "transform_finite",
]

# Moment slots per cell: n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz.
N_MOMENTS = 10


@njit(cache=True, inline="always")
def pose_rows(matrix: NDArray[np.float64]) -> tuple[float, ...]:
    """The 12 numbers of a 4x4 pose's upper rows (R row-major, t after each row), for :func:`odom_point`."""
    return (
        matrix[0, 0], matrix[0, 1], matrix[0, 2], matrix[0, 3],
        matrix[1, 0], matrix[1, 1], matrix[1, 2], matrix[1, 3],
        matrix[2, 0], matrix[2, 1], matrix[2, 2], matrix[2, 3],
    )  # fmt: skip


@njit(cache=True, inline="always")
def odom_point(rt: tuple[float, ...], px: float, py: float, pz: float) -> tuple[Any, Any, Any]:
    """``R p + t`` (``rt`` from :func:`pose_rows`) rounded to float32, the cloud's precision."""
    xf = np.float32(rt[0] * px + rt[1] * py + rt[2] * pz + rt[3])
    yf = np.float32(rt[4] * px + rt[5] * py + rt[6] * pz + rt[7])
    zf = np.float32(rt[8] * px + rt[9] * py + rt[10] * pz + rt[11])
    return xf, yf, zf


@njit(cache=True, inline="always")
def in_range(
    x: float, y: float, z: float, sx: float, sy: float, sz: float, r2_lo: float, r2_hi: float
) -> bool:
    """Whether the point's squared distance to the sensor at (sx, sy, sz) lies within [r2_lo, r2_hi]."""
    dx = x - sx
    dy = y - sy
    dz = z - sz
    r2 = dx * dx + dy * dy + dz * dz
    return not (r2 < r2_lo or r2 > r2_hi)


@njit(cache=True, inline="always")
def cell_of(x: float, y: float, origin_x: float, origin_y: float, inv: float, height: int, width: int) -> int:
    """Flat cell index ``i * width + j`` of the point (``inv`` = 1 / resolution), -1 outside the grid."""
    fj = math.floor((x - origin_x) * inv)
    fi = math.floor((y - origin_y) * inv)
    if fi < 0 or fj < 0 or fi >= height or fj >= width:
        return -1
    return fi * width + fj


@njit(cache=True)
def transform_finite(
    xyz: NDArray[np.float32], matrix: NDArray[np.float64]
) -> tuple[NDArray[np.float32], int]:
    """``R p + t`` of the finite points; returns (M, 3) float32 points and the non-finite count."""
    n = xyz.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    m = 0
    rt = pose_rows(matrix)
    for k in range(n):
        x = np.float64(xyz[k, 0])
        y = np.float64(xyz[k, 1])
        z = np.float64(xyz[k, 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        out[m, 0], out[m, 1], out[m, 2] = odom_point(rt, x, y, z)
        m += 1
    return out[:m], n - m


@njit(cache=True)
def bin_scan(
    xyz: NDArray[np.float32],
    matrix: NDArray[np.float64],
    sensor: NDArray[np.float64],
    min_range: float,
    max_range: float,
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
) -> tuple[
    NDArray[np.float32], NDArray[np.int32], NDArray[np.int32], NDArray[np.int32], NDArray[np.float32], int
]:
    """One pass: transform to odom, drop non-finite points, range filter, bin, lowest point per cell.

    Points are rounded to float32 after ``R p + t`` (the cloud's precision). A point is kept
    when it is finite, its distance to ``sensor`` lies within [min_range, max_range] and it
    falls inside the grid.

    Returns (kept points (M, 3) float32 in odom, their slots (M,) int32, the slot of each
    grid cell (H*W,) int32 with -1 where empty, the cell of each slot (K,) int32, lowest z per
    grid cell (H*W,) float32 with +inf where empty, the non-finite count).
    """
    n = xyz.shape[0]
    ncell = height * width
    pts = np.empty((n, 3), dtype=np.float32)
    slot = np.empty(n, dtype=np.int32)
    slot_of = np.full(ncell, -1, dtype=np.int32)
    cells = np.empty(min(n, ncell), dtype=np.int32)
    zmin = np.full(ncell, np.inf, dtype=np.float32)
    rt = pose_rows(matrix)
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    r2_lo = min_range * min_range
    r2_hi = max_range * max_range
    inv = 1.0 / resolution
    m = 0
    k_slots = 0
    nonfinite = 0
    for k in range(n):
        px = np.float64(xyz[k, 0])
        py = np.float64(xyz[k, 1])
        pz = np.float64(xyz[k, 2])
        if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
            nonfinite += 1
            continue
        xf, yf, zf = odom_point(rt, px, py, pz)
        x = np.float64(xf)
        y = np.float64(yf)
        if not in_range(x, y, np.float64(zf), sx, sy, sz, r2_lo, r2_hi):
            continue
        c = cell_of(x, y, origin_x, origin_y, inv, height, width)
        if c < 0:
            continue
        s = slot_of[c]
        if s < 0:
            s = k_slots
            slot_of[c] = s
            cells[s] = c
            k_slots += 1
        pts[m, 0] = xf
        pts[m, 1] = yf
        pts[m, 2] = zf
        slot[m] = s
        m += 1
        zc = zmin[c]
        zmin[c] = zf if zf < zc else zc  # branch-free: the order of z within a cell is random
    return pts[:m], slot[:m], slot_of, cells[:k_slots], zmin, nonfinite


@njit(cache=True)
def _filter_rows(src: NDArray[Any], radius: int, out: NDArray[Any], use_max: bool) -> None:
    """``out[i] = min (max) of src[i - radius .. i + radius]`` over rows, window clipped at the edges."""
    h, w = src.shape
    for i in range(h):
        row = out[i]
        row[:] = src[i]
        for ii in range(max(0, i - radius), min(h, i + radius + 1)):
            if ii == i:
                continue
            other = src[ii]
            if use_max:
                for j in range(w):
                    a, b = other[j], row[j]
                    row[j] = a if a > b else b
            else:
                for j in range(w):
                    a, b = other[j], row[j]
                    row[j] = a if a < b else b


@njit(cache=True)
def _filter_cols(src: NDArray[Any], radius: int, out: NDArray[Any], use_max: bool) -> None:
    """``out[:, j] = min (max) of src[:, j - radius .. j + radius]``, window clipped at the edges."""
    h, w = src.shape
    for i in range(h):
        row = out[i]
        s = src[i]
        row[:] = s
        for d in range(1, radius + 1):
            if use_max:
                for j in range(w - d):
                    a, b = s[j + d], row[j]
                    row[j] = a if a > b else b
                for j in range(d, w):
                    a, b = s[j - d], row[j]
                    row[j] = a if a > b else b
            else:
                for j in range(w - d):
                    a, b = s[j + d], row[j]
                    row[j] = a if a < b else b
                for j in range(d, w):
                    a, b = s[j - d], row[j]
                    row[j] = a if a < b else b


@njit(cache=True)
def grey_opening(zmin: NDArray[np.floating[Any]], window: int) -> NDArray[np.float64]:
    """Ground opening of the per-cell lowest point (H, W), +inf in empty cells.

    A ``window`` x ``window`` minimum filter (outside the grid counts as +inf), then the
    empty cells set to -inf (only observed cells' minima spread), then a maximum filter
    (outside = -inf); both separable and exact, in the input's precision (float32 from
    :func:`bin_scan`), with branch-free inner loops that vectorise. Returns (H, W) float64,
    NaN where no observed cell lies within the window.
    """
    h, w = zmin.shape
    r = window // 2
    a = np.empty_like(zmin)
    b = np.empty_like(zmin)
    _filter_rows(zmin, r, a, False)
    _filter_cols(a, r, b, False)
    for i in range(h):
        for j in range(w):
            if not zmin[i, j] < np.inf:
                b[i, j] = -np.inf
    _filter_rows(b, r, a, True)
    _filter_cols(a, r, b, True)
    out = np.empty((h, w))
    for i in range(h):
        for j in range(w):
            v = np.float64(b[i, j])
            out[i, j] = v if (v > -np.inf and v < np.inf) else np.nan
    return out


@njit(cache=True, inline="always")
def add_moments(mom: NDArray[np.float64], s: int, x: float, y: float, z: float) -> None:
    """Add one ground point, (x, y, z) from the reference, to slot ``s``'s plane moments
    (count, the three sums, the six products: :data:`N_MOMENTS`)."""
    mom[s, 0] += 1.0
    mom[s, 1] += x
    mom[s, 2] += y
    mom[s, 3] += z
    mom[s, 4] += x * x
    mom[s, 5] += x * y
    mom[s, 6] += x * z
    mom[s, 7] += y * y
    mom[s, 8] += y * z
    mom[s, 9] += z * z


@njit(cache=True)
def classify_points(
    pts: NDArray[np.float32],
    slot: NDArray[np.int32],
    cells: NDArray[np.int32],
    ground: NDArray[np.float64],
    ref: NDArray[np.float64],
    ground_band: float,
    band_top: float,
) -> tuple[NDArray[np.float64], NDArray[np.int32], NDArray[np.int32], NDArray[np.float64]]:
    """Second pass: plane moments of ground-band points, clearance-band and overhang counts, top z.

    A point at height ``h = z - ground[cell]`` (``ground`` flattened (H*W,)) is ground when
    ``h <= ground_band``, in the clearance band when ``ground_band < h <= band_top`` and an
    overhang above. Moments use coordinates relative to ``ref`` (the sensor position), in
    float64, so that neighbouring cells' moments add up directly.

    Returns, per slot: (moments (K, 10), band count (K,), overhang count (K,), top z of the
    non-overhang points (K,), -inf where none).
    """
    ns = cells.shape[0]
    gs = np.empty(ns)
    for s in range(ns):
        gs[s] = ground[cells[s]]
    mom = np.zeros((ns, N_MOMENTS))
    band = np.zeros(ns, dtype=np.int32)
    over = np.zeros(ns, dtype=np.int32)
    top = np.full(ns, -np.inf)
    rx, ry, rz = ref[0], ref[1], ref[2]
    for k in range(pts.shape[0]):
        s = slot[k]
        z = np.float64(pts[k, 2])
        h = z - gs[s]
        if h > band_top:
            over[s] += 1
            continue
        if z > top[s]:
            top[s] = z
        if h > ground_band:
            band[s] += 1
            continue
        add_moments(mom, s, np.float64(pts[k, 0]) - rx, np.float64(pts[k, 1]) - ry, z - rz)
    return mom, band, over, top


@njit(cache=True, inline="always")
def _null_vector(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float, lam: float
) -> tuple[bool, float, float, float, float]:
    """The unit eigenvector of a symmetric 3x3 matrix for its eigenvalue ``lam`` (z >= 0), from
    the widest cross product of two rows of ``A - lam I``, and its Rayleigh quotient ``n^T A n``
    (exact to rounding even where ``lam`` lost digits). (False, ...) where every cross product
    vanishes: ``lam`` is a double eigenvalue and the vector is not unique."""
    r0x, r0y, r0z = a00 - lam, a01, a02
    r1x, r1y, r1z = a01, a11 - lam, a12
    r2x, r2y, r2z = a02, a12, a22 - lam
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
        return False, lam, 0.0, 0.0, 1.0
    s = 1.0 / math.sqrt(nn)
    vx *= s
    vy *= s
    vz *= s
    if vz < 0.0:
        vx, vy, vz = -vx, -vy, -vz
    rayleigh = (
        a00 * vx * vx + a11 * vy * vy + a22 * vz * vz + 2.0 * (a01 * vx * vy + a02 * vx * vz + a12 * vy * vz)
    )
    return True, max(rayleigh, 0.0), vx, vy, vz


# Newton steps on the characteristic polynomial before the closed form takes over (a double
# smallest eigenvalue converges linearly; a simple one needs 2-5 from zero on a ground patch).
_NEWTON_STEPS = 16


@njit(cache=True)
def _smallest_eigen(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> tuple[float, float, float, float]:
    """Smallest eigenpair of a symmetric positive semi-definite 3x3 matrix (a covariance):
    (l_min, nx, ny, nz), the unit vector with nz >= 0.

    The eigenvalue is the smallest root of ``det(l I - A) = l^3 - c2 l^2 + c1 l - c0``, found
    by Newton's method from 0: below the smallest root the cubic is increasing and concave
    (its inflection lies at trace / 3, above the smallest eigenvalue), so every step lands
    between the last one and the root, and the steps shrink quadratically. No trigonometric
    function is evaluated, which is most of what the closed form (:func:`_smallest_eigen_trig`)
    costs; where Newton does not settle (a double smallest eigenvalue) the closed form answers.
    The eigenvector is the widest cross product of two rows of ``A - l I`` and the eigenvalue
    returned its Rayleigh quotient (:func:`_null_vector`). Both agree with the closed form to
    rounding (normals within about 1e-14 rad).
    """
    c2 = a00 + a11 + a22
    c1 = a00 * a11 + a00 * a22 + a11 * a22 - a01 * a01 - a02 * a02 - a12 * a12
    c0 = a00 * (a11 * a22 - a12 * a12) - a01 * (a01 * a22 - a12 * a02) + a02 * (a01 * a12 - a11 * a02)
    tol = 1e-15 * abs(c2)
    lam = 0.0
    for _ in range(_NEWTON_STEPS):
        dp = (3.0 * lam - 2.0 * c2) * lam + c1
        if not dp > 0.0:
            break  # at or past a double root (or no positive spread at all)
        step = (((lam - c2) * lam + c1) * lam - c0) / dp
        lam -= step
        if abs(step) <= tol:
            ok, rayleigh, vx, vy, vz = _null_vector(a00, a01, a02, a11, a12, a22, lam)
            if ok:
                return rayleigh, vx, vy, vz
            break
    l_min, _l_mid, vx, vy, vz = _smallest_eigen_trig(a00, a01, a02, a11, a12, a22)
    return l_min, vx, vy, vz


@njit(cache=True)
def _smallest_eigen_trig(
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
    ok, rayleigh, vx, vy, vz = _null_vector(a00, a01, a02, a11, a12, a22, l_min)
    if not ok:
        # Two smallest eigenvalues coincide (points on a line or a point): no unique normal.
        return l_min, l_mid, 0.0, 0.0, 1.0
    return rayleigh, l_mid, vx, vy, vz


@njit(cache=True)
def fit_planes(
    mom: NDArray[np.float64],
    cells: NDArray[np.int32],
    slot_of: NDArray[np.int32],
    height: int,
    width: int,
    radius: int,
    centre_x0: float,
    centre_y0: float,
    resolution: float,
    min_points: int,
    min_spread: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Per observed cell (slot), the PCA plane of the ground-band points from their moments.

    The plane is fitted on the summed moments of the cell and its neighbours within
    ``radius`` cells (the block); it needs ``min_points`` points whose horizontal spread
    (std along the narrower horizontal principal axis) is at least ``min_spread``,
    otherwise the points lie on a line (one scan ring) and the normal is undefined. The
    roughness is the RMS distance of the cell's own points to that plane, the surface
    height is the plane through the own points' centroid evaluated at the cell centre
    (``centre_x0 + (j + 0.5) * resolution``, ``centre_y0 + (i + 0.5) * resolution``, same
    reference as the moments).

    Returns per slot (slope rad, roughness m, surface z, plane-valid mask); slope and
    roughness are NaN without a valid plane, the surface is then the own points' mean z
    (NaN without ground points).
    """
    ns = cells.shape[0]
    slope = np.full(ns, np.nan)
    rough = np.full(ns, np.nan)
    surf = np.full(ns, np.nan)
    valid = np.zeros(ns, dtype=np.bool_)
    spread2 = min_spread * min_spread
    for s in range(ns):
        n = mom[s, 0]
        if n <= 0.0:
            continue
        inv = 1.0 / n
        ox = mom[s, 1] * inv
        oy = mom[s, 2] * inv
        oz = mom[s, 3] * inv
        surf[s] = oz
        c = cells[s]
        i = c // width
        j = c - i * width
        # The block's sums in ten scalars (registers; an array would be loaded and stored per
        # neighbour), added in the same order.
        b0 = b1 = b2 = b3 = b4 = b5 = b6 = b7 = b8 = b9 = 0.0
        for ii in range(max(0, i - radius), min(height, i + radius + 1)):
            row = ii * width
            for jj in range(max(0, j - radius), min(width, j + radius + 1)):
                src = slot_of[row + jj]
                if src >= 0:  # cells without ground points add exact zeros
                    b0 += mom[src, 0]
                    b1 += mom[src, 1]
                    b2 += mom[src, 2]
                    b3 += mom[src, 3]
                    b4 += mom[src, 4]
                    b5 += mom[src, 5]
                    b6 += mom[src, 6]
                    b7 += mom[src, 7]
                    b8 += mom[src, 8]
                    b9 += mom[src, 9]
        if b0 < min_points:
            continue
        binv = 1.0 / b0
        mx = b1 * binv
        my = b2 * binv
        mz = b3 * binv
        cxx = b4 * binv - mx * mx
        cxy = b5 * binv - mx * my
        cxz = b6 * binv - mx * mz
        cyy = b7 * binv - my * my
        cyz = b8 * binv - my * mz
        czz = b9 * binv - mz * mz
        # The points must cover an area, not a line (one scan ring): smaller xy eigenvalue.
        half = 0.5 * (cxx - cyy)
        if 0.5 * (cxx + cyy) - math.sqrt(half * half + cxy * cxy) < spread2:
            continue
        _lmin, nx, ny, nz = _smallest_eigen(cxx, cxy, cxz, cyy, cyz, czz)
        if nz <= 1e-6:
            continue
        valid[s] = True
        slope[s] = math.acos(min(1.0, nz))
        # Own points about the block plane: n^T C_own n + (n . (m_own - m_block))^2.
        vxx = mom[s, 4] * inv - ox * ox
        vxy = mom[s, 5] * inv - ox * oy
        vxz = mom[s, 6] * inv - ox * oz
        vyy = mom[s, 7] * inv - oy * oy
        vyz = mom[s, 8] * inv - oy * oz
        vzz = mom[s, 9] * inv - oz * oz
        var = (
            nx * nx * vxx
            + ny * ny * vyy
            + nz * nz * vzz
            + 2.0 * (nx * ny * vxy + nx * nz * vxz + ny * nz * vyz)
        )
        off = nx * (ox - mx) + ny * (oy - my) + nz * (oz - mz)
        rough[s] = math.sqrt(max(var, 0.0) + off * off)
        cx = centre_x0 + (j + 0.5) * resolution
        cy = centre_y0 + (i + 0.5) * resolution
        surf[s] = oz + (nx * (ox - cx) + ny * (oy - cy)) / nz
    return slope, rough, surf, valid


@njit(cache=True)
def fuse_cells(
    n_ground: NDArray[np.float64],
    band: NDArray[np.int32],
    top: NDArray[np.float64],
    cells: NDArray[np.int32],
    ground: NDArray[np.float64],
    surf: NDArray[np.float64],
    slope: NDArray[np.float64],
    rough: NDArray[np.float64],
    valid: NDArray[np.bool_],
    height: int,
    width: int,
    params: NDArray[np.float64],
) -> tuple[
    NDArray[np.float32],
    NDArray[np.bool_],
    NDArray[np.bool_],
    NDArray[np.float32],
    NDArray[np.float32],
    NDArray[np.float32],
    NDArray[np.float32],
    NDArray[np.float32],
]:
    """Step, occupied band, lethal limits and the weighted cost; the (H, W) output layers.

    Inputs are per slot except ``ground`` (H*W,). ``surf`` is relative to ``params[11]``
    (the reference z). The step is the largest absolute difference of a cell's surface
    height to its 8 neighbours'. ``params`` = (min_obstacle_height, min_band_points,
    max_slope rad, max_step, max_roughness, slope_weight, roughness_weight, step_weight,
    sparse_penalty, unknown_cost, cell area, reference z, slope_support cells). A slope over
    the limit is lethal only where the surface also rises more than max_step within
    +-slope_support cells: a steep plane fitted across a low, climbable edge such as a curb
    is a step (judged by max_step), not a slope. Band points count only where the
    cell's highest point also rises ``min_obstacle_height`` above the fitted ground surface
    (own, else the highest neighbouring one, never below the opening).

    Returns (cost, lethal, unknown, density, height, slope, roughness, step), float32
    layers NaN where undefined; cells without ground or band points are unknown.
    """
    min_obst, min_band, max_slope, max_step, max_rough = (
        params[0],
        params[1],
        params[2],
        params[3],
        params[4],
    )
    ws, wr, wst, sparse, unknown_cost, area, ref_z = (
        params[5],
        params[6],
        params[7],
        params[8],
        params[9],
        params[10],
        params[11],
    )
    support = int(params[12])
    total = ws + wr + wst
    if total <= 0.0:
        total = 1.0
    ncell = height * width
    ns = cells.shape[0]
    surface = np.full(ncell, np.nan)
    for s in range(ns):
        surface[cells[s]] = surf[s] + ref_z
    cost = np.full(ncell, unknown_cost, dtype=np.float32)
    lethal = np.zeros(ncell, dtype=np.bool_)
    unknown = np.ones(ncell, dtype=np.bool_)
    density = np.full(ncell, np.nan, dtype=np.float32)
    rel_height = np.full(ncell, np.nan, dtype=np.float32)
    slope_out = np.full(ncell, np.nan, dtype=np.float32)
    rough_out = np.full(ncell, np.nan, dtype=np.float32)
    step_out = np.full(ncell, np.nan, dtype=np.float32)
    for s in range(ns):
        c = cells[s]
        i = c // width
        j = c - i * width
        z = surface[c]
        # Lowest and highest surface of the 3x3 neighbourhood (the cell's own included; cells
        # without a surface are left out): the step, and the occupancy reference below.
        lo_n, hi_n = np.inf, -np.inf
        for ii in range(max(0, i - 1), min(height, i + 2)):
            for jj in range(max(0, j - 1), min(width, j + 2)):
                sn = surface[ii * width + jj]
                if math.isfinite(sn):
                    lo_n = sn if sn < lo_n else lo_n
                    hi_n = sn if sn > hi_n else hi_n
        st = max(hi_n - z, z - lo_n) if math.isfinite(z) else np.nan
        sl = slope[s]
        r = rough[s]
        slope_out[c] = sl
        rough_out[c] = r
        step_out[c] = st
        n = n_ground[s] + band[s]
        if n <= 0:
            continue
        unknown[c] = False
        density[c] = n / area
        rel_height[c] = top[s] - ground[c]
        occupied = False
        if band[s] >= min_band:
            # A cell's own plane fit takes the lower points of an obstacle's face as ground and
            # rises with them: measure from the lowest surface around it (the ground in front of
            # a log or a kerb). A cell without a surface of its own is measured from the highest
            # one around it, so a slope seen only by its upper points is not an obstacle.
            ref = lo_n if math.isfinite(z) else hi_n
            ref = max(ref, ground[c])
            occupied = top[s] - ref > min_obst
        cc = 0.0
        if math.isfinite(sl):
            cc += ws * min(1.0, sl / max_slope)
        if math.isfinite(r):
            cc += wr * min(1.0, r / max_rough)
        if math.isfinite(st):
            cc += wst * min(1.0, st / max_step)
        cc /= total
        if not valid[s]:
            cc += sparse
        steep = False
        if math.isfinite(sl) and sl > max_slope and math.isfinite(z):
            lo = z
            hi = z
            for ii in range(max(0, i - support), min(height, i + support + 1)):
                for jj in range(max(0, j - support), min(width, j + support + 1)):
                    sn = surface[ii * width + jj]
                    if math.isfinite(sn):
                        lo = sn if sn < lo else lo
                        hi = sn if sn > hi else hi
            steep = hi - lo > max_step
        if occupied or steep or (math.isfinite(st) and st > max_step):
            lethal[c] = True
            cc = 1.0
        cost[c] = min(1.0, max(0.0, cc))
    shape = (height, width)
    return (
        cost.reshape(shape),
        lethal.reshape(shape),
        unknown.reshape(shape),
        density.reshape(shape),
        rel_height.reshape(shape),
        slope_out.reshape(shape),
        rough_out.reshape(shape),
        step_out.reshape(shape),
    )
