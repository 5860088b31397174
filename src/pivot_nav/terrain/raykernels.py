"""Numba kernels of the rolling local map (compiled on first call, cached on disk).

:mod:`pivot_nav.terrain.localmap` calls them on each scan: :func:`prefilter` (odom transform,
range and grid filter), :func:`voxel_centroids` (a keyframe's bounded copy),
:func:`trace_rays` (hits and pass-throughs per voxel of the clearance band, cell-exact),
:func:`ray_layers` (the solid factor from them) and :func:`clear_mask` (remembered points a
ray has since passed through). Grids are flattened row-major (cell = i * width + j, row i
along y, column j along x), as in :mod:`pivot_nav.terrain.kernels`.

Two cuts of the clearance band of a cell (``ground + band_lo`` .. ``ground + band_hi``):

- *voxels* ``solid_h`` high (at most 32), each with its own hit and pass-through counters:
  the solid factor is read per voxel, so that rays passing over a low obstacle, through the
  empty voxels above it, say nothing about it;
- *pass bits*: slices ``bin_h`` high; a ray that crosses the cell sets the bits of the slices
  its chord spans, a return that ends in the band sets the bit of its slice. They are what
  clearing reads: what a ray says is free is the slices it crossed, not the column.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

# Shared with kernels.bin_scan (numba inlines them). A change there does not invalidate this
# module's on-disk cache: clear __pycache__ after editing them.
from pivot_nav.terrain.kernels import N_MOMENTS, add_moments, cell_of, in_range, odom_point, pose_rows

__all__ = [
    "band_cells",
    "band_slices",
    "band_voxels",
    "bin_points",
    "classify_voxels",
    "clear_mask",
    "clear_mask_binned",
    "compact",
    "crop_rows",
    "in_grid",
    "mark_seen",
    "prefilter",
    "ray_layers",
    "select_rows",
    "trace_rays",
    "trace_rays_threaded",
    "voxel_centroids",
]

MAX_BITS = 32
_BLOCK = 64  # rays a thread walks in a row (neighbours in a scan share cells)
_SLOT_BITS = 24  # a packed voxel-table entry: the key above these bits, the slot in them


@njit(cache=True)
def prefilter(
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
) -> tuple[NDArray[np.float32], NDArray[np.float32], int]:
    """``R p + t`` of the finite points within [min_range, max_range] of ``sensor`` (odom), in one
    pass: returns them (M, 3) float32 (the rays), those of them inside the grid (L, 3) float32
    (the points binned), in their order, and the non-finite count. Rounding as
    :func:`pivot_nav.terrain.kernels.bin_scan`."""
    n = xyz.shape[0]
    out = np.empty((n, 3), dtype=np.float32)
    grid = np.empty((n, 3), dtype=np.float32)
    rt = pose_rows(matrix)
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    r2_lo = min_range * min_range
    r2_hi = max_range * max_range
    inv = 1.0 / resolution
    m = 0
    g = 0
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
        out[m, 0] = xf
        out[m, 1] = yf
        out[m, 2] = zf
        m += 1
        if cell_of(x, y, origin_x, origin_y, inv, height, width) >= 0:
            grid[g, 0] = xf
            grid[g, 1] = yf
            grid[g, 2] = zf
            g += 1
    return out[:m], grid[:g], nonfinite


@njit(cache=True)
def _voxel_slots(pts: NDArray[np.float32], voxel: float) -> tuple[NDArray[np.int64], int]:
    """The voxel (``voxel``-edged cube) of each point as a slot 0..K-1, numbered in order of
    first appearance (an open-addressing hash, O(N)), and K.

    Each voxel's key is its index in the box of voxels the points span. Where that box has
    fewer than 2**39 voxels and there are fewer than 2**24 points (a scan at any voxel edge a
    map uses), a table entry is one int64, the key and the slot packed: half the table of a
    (key, slot) pair, which is what a probe's cache misses scale with. Otherwise the entries
    are pairs and the key packs 21 bits an axis (voxel indices within 2**20 of 0)."""
    n = pts.shape[0]
    slot = np.empty(n, dtype=np.int64)
    keys = np.empty(n, dtype=np.int64)
    inv = 1.0 / voxel
    lo = np.full(3, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(3, np.iinfo(np.int64).min, dtype=np.int64)
    for k in range(n):
        for a in range(3):
            q = np.int64(math.floor(np.float64(pts[k, a]) * inv))
            lo[a] = min(lo[a], q)
            hi[a] = max(hi[a], q)
    ny = hi[1] - lo[1] + 1
    nz = hi[2] - lo[2] + 1
    span = float(hi[0] - lo[0] + 1) * float(ny) * float(nz)
    packed = n > 0 and span < 2.0 ** (63 - _SLOT_BITS) and n < (1 << _SLOT_BITS)
    off = 1 << 20
    for k in range(n):
        ix = np.int64(math.floor(np.float64(pts[k, 0]) * inv))
        iy = np.int64(math.floor(np.float64(pts[k, 1]) * inv))
        iz = np.int64(math.floor(np.float64(pts[k, 2]) * inv))
        if packed:
            keys[k] = ((ix - lo[0]) * ny + (iy - lo[1])) * nz + (iz - lo[2])
        else:
            keys[k] = ((ix + off) << 42) | ((iy + off) << 21) | (iz + off)
    size = 1
    while size < n + n // 2:  # load factor under 2/3 even if every point is its own voxel
        size *= 2
    mask = size - 1
    wide = 1 if packed else 2  # int64 words an entry
    table = np.full(wide * size, -1, dtype=np.int64)
    slot_mask = (np.int64(1) << _SLOT_BITS) - 1
    used = 0
    last_key = np.int64(-1)
    last_slot = np.int64(0)
    for k in range(n):
        key = keys[k]
        if key != last_key:  # neighbours in a scan line often share a voxel: no probe
            h = ((key * np.int64(-7046029254386353131)) >> np.int64(20)) & mask
            while True:
                e = table[wide * h]
                if e < 0:
                    if packed:
                        table[h] = (key << _SLOT_BITS) | used
                    else:
                        table[2 * h] = key
                        table[2 * h + 1] = used
                    last_slot = np.int64(used)
                    used += 1
                    break
                if packed:
                    if (e >> _SLOT_BITS) == key:
                        last_slot = e & slot_mask
                        break
                elif e == key:
                    last_slot = table[2 * h + 1]
                    break
                h = (h + 1) & mask
            last_key = key
        slot[k] = last_slot
    return slot, used


@njit(cache=True)
def voxel_centroids(
    pts: NDArray[np.float32], voxel: float
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Centroid of the points in each ``voxel``-edged cube (:func:`_voxel_slots`, O(N)) and
    how many points each merged.

    The same centroids as :func:`pivot_nav.terrain.geometry.voxel_downsample` up to their
    order, without a sort."""
    n = pts.shape[0]
    if n == 0 or voxel <= 0.0:
        return pts.copy(), np.ones(n, dtype=np.float32)
    slot, used = _voxel_slots(pts, voxel)
    sums = np.zeros((used, 4))  # x, y, z sums and the count: one cache line a voxel
    for k in range(n):
        s = slot[k]
        sums[s, 0] += pts[k, 0]
        sums[s, 1] += pts[k, 1]
        sums[s, 2] += pts[k, 2]
        sums[s, 3] += 1.0
    out = np.empty((used, 3), dtype=np.float32)
    w = np.empty(used, dtype=np.float32)
    for s in range(used):
        c = 1.0 / sums[s, 3]
        out[s, 0] = sums[s, 0] * c
        out[s, 1] = sums[s, 1] * c
        out[s, 2] = sums[s, 2] * c
        w[s] = sums[s, 3]
    return out, w


@njit(cache=True, inline="always")
def _slice_bits(zl: float, zh: float, lo: float, inv_bin: float, nbits: int) -> np.uint32:
    """Bits of the band slices (``1 / inv_bin`` high) that [zl, zh] (clipped to the band) spans."""
    b0 = min(max(int((zl - lo) * inv_bin), 0), nbits - 1)
    b1 = min(max(int((zh - lo) * inv_bin), 0), nbits - 1)
    upto = (np.uint64(1) << np.uint64(b1 + 1)) - np.uint64(1)
    below = (np.uint64(1) << np.uint64(b0)) - np.uint64(1)
    return np.uint32(upto & ~below)


@njit(cache=True, inline="always")
def _nbits(band_lo: float, band_hi: float, bin_h: float) -> int:
    """How many ``bin_h`` slices the band (band_lo, band_hi] is cut into (1..MAX_BITS)."""
    return max(1, min(MAX_BITS, math.ceil((band_hi - band_lo) / bin_h - 1e-9)))


@njit(cache=True)
def band_slices(band_lo: float, band_hi: float, slice_h: float) -> int:
    """How many ``slice_h`` slices (at most 32) the band (band_lo, band_hi] is cut into: the solid
    factor's voxels per cell (:func:`trace_rays`)."""
    return _nbits(band_lo, band_hi, slice_h)


@njit(cache=True, inline="always")
def _in_band(z: float, g: float, band_lo: float, band_hi: float) -> bool:
    """Whether height ``z`` lies in the clearance band of a cell whose ground is ``g`` (False for NaN)."""
    h = z - g
    return h > band_lo and h <= band_hi


@njit(cache=True, inline="always")
def _cleared(
    z: float,
    g: float,
    passed: np.uint32,
    hit: np.uint32,
    band_lo: float,
    band_hi: float,
    inv_bin: float,
    nbits: int,
) -> bool:
    """The rule of :func:`clear_mask` for one remembered point at height ``z`` in a cell with
    ground ``g``, pass bits ``passed`` and hit bits ``hit`` (scalars: an array argument would
    cost a reference count per point)."""
    fb = passed & ~hit
    if fb == 0:
        return False
    if hit == 0 and (passed & np.uint32(1)):
        fb = np.uint32(0xFFFFFFFF)
    if not math.isfinite(g):
        return False
    h = z - g
    if h <= band_lo or h > band_hi:
        return False
    b = min(max(int((h - band_lo) * inv_bin), 0), nbits - 1)
    return bool((fb >> np.uint32(b)) & np.uint32(1))


# Fast-math flags for the tracer: reassociation and contraction only. NaN and inf stay meaningful
# (a cell without ground is NaN, a cell without an obstacle top -inf), so no "nnan"/"ninf".
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True)
def band_cells(
    pts: NDArray[np.float32],
    ground: NDArray[np.float64],
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
    band_lo: float,
    band_hi: float,
) -> NDArray[np.bool_]:
    """The cells holding one of ``pts`` in their clearance band (h in (band_lo, band_hi]): those
    where :func:`clear_mask` may drop a point, so the only ones whose pass bits it reads."""
    out = np.zeros(height * width, dtype=np.bool_)
    inv = 1.0 / resolution
    for k in range(pts.shape[0]):
        c = cell_of(np.float64(pts[k, 0]), np.float64(pts[k, 1]), origin_x, origin_y, inv, height, width)
        if c >= 0 and _in_band(np.float64(pts[k, 2]), ground[c], band_lo, band_hi):
            out[c] = True
    return out


@njit(cache=True, inline="always")
def _slice_of(z: float, lo: float, inv_h: float, nslices: int) -> int:
    """The solid-factor slice (``1 / inv_h`` high, from ``lo``) holding height ``z`` (clipped)."""
    return min(max(int((z - lo) * inv_h), 0), nslices - 1)


@njit(cache=True, inline="always")
def _dda_start(
    dx: float,
    dy: float,
    ci: int,
    cj: int,
    sx: float,
    sy: float,
    origin_x: float,
    origin_y: float,
    resolution: float,
    width: int,
) -> tuple[int, int, int, float, float, float, float]:
    """Amanatides-Woo set-up of a ray (dx, dy) from a sensor at (``sx``, ``sy``), in cell (row
    ``ci``, column ``cj``) of the grid: the column, row and flat-index steps, and the ray
    parameter between column / row boundaries and at the cell's next ones."""
    step_j = 1 if dx > 0 else -1
    step_i = 1 if dy > 0 else -1
    step_c = width if dy > 0 else -width
    if dx != 0.0:
        t_dx = resolution / abs(dx)
        t_mx = (origin_x + (cj + (1 if dx > 0 else 0)) * resolution - sx) / dx
    else:
        t_dx = np.inf
        t_mx = np.inf
    if dy != 0.0:
        t_dy = resolution / abs(dy)
        t_my = (origin_y + (ci + (1 if dy > 0 else 0)) * resolution - sy) / dy
    else:
        t_dy = np.inf
        t_my = np.inf
    return step_j, step_i, step_c, t_dx, t_dy, t_mx, t_my


@njit(cache=True, inline="always")
def _dda_step(
    c: int,
    ci: int,
    cj: int,
    t_mx: float,
    t_my: float,
    t_dx: float,
    t_dy: float,
    step_j: int,
    step_i: int,
    step_c: int,
    height: int,
    width: int,
) -> tuple[bool, int, int, int, float, float]:
    """One Amanatides-Woo step into the next cell across the nearer boundary (the row boundary
    on a tie): (still inside the grid, cell, row, column, the next boundaries' ray parameters)."""
    if t_mx < t_my:
        cj += step_j
        if cj < 0 or cj >= width:
            return False, c, ci, cj, t_mx, t_my
        return True, c + step_j, ci, cj, t_mx + t_dx, t_my
    ci += step_i
    if ci < 0 or ci >= height:
        return False, c, ci, cj, t_mx, t_my
    return True, c + step_c, ci, cj, t_mx, t_my + t_dy


@njit(cache=True, fastmath=_FAST)
def trace_rays(
    pts: NDArray[np.float32],
    sensor: NDArray[np.float64],
    ground: NDArray[np.float64],
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
    band_lo: float,
    band_hi: float,
    bin_h: float,
    solid_h: float,
    vtop: NDArray[np.float32],
    hits: NDArray[np.float32],
    passes: NDArray[np.float32],
    weight: NDArray[np.float32],
    need_bits: NDArray[np.bool_],
    bundle_m: float = 0.0,
    bundle_voxel: float = 0.1,
) -> tuple[NDArray[np.uint32], NDArray[np.uint32], NDArray[np.bool_], int, int]:
    """Trace every return from the sensor through the grid (Amanatides-Woo, cell-exact).

    The clearance band of each cell (heights above its ground in (band_lo, band_hi]) is cut
    into ``nslices = band_slices(band_lo, band_hi, solid_h)`` voxels ``solid_h`` high. A return
    whose height lies in its cell's band is a *hit* of its voxel; each voxel a ray's chord
    crosses on the way is a *pass-through* of that voxel (in the return's own cell, those its
    chord crosses besides the hit's). Where the chord's lowest point in a voxel lies at or above
    that voxel's top (``vtop``: the highest point the map holds in it, raised here by this
    scan's hits; -inf where none), it does not count: a ray over an obstacle says nothing
    about it, in whichever voxel its top lies. So the rays that pass over a low obstacle add
    to the empty voxels above it and to none of the obstacle's (see :func:`ray_layers` for the
    cell's value). A ground return's own cell counts the voxels its ray came down through.

    The ray stops where it leaves the band: below its cell's band while descending (it meets
    the ground), above its cell's band while rising and above every band top of the cells
    farther out (above its own cell's band only, it may still meet ground rising ahead); or
    where it leaves the grid (a return beyond the grid is traced to its edge). Cells without
    a ground estimate take the last one met along the ray (the return's own cell's first),
    and a ray with none at all is skipped.

    Each return stands for ``weight[k]`` rays (the returns a voxel centroid merged; the rays
    of one voxel cross the same cells). With ``bundle_m`` and ``bundle_voxel`` > 0, the rays
    whose return lies farther than ``bundle_m`` (horizontally, plus a cell's diagonal) are
    walked up to the cylinder of
    that radius round the sensor in bundles, one per ``bundle_voxel`` cube they cross it in,
    and each on its own beyond it (see :func:`_walks`); a bundle is used only where every cell
    it crosses has a ground estimate (:func:`_grounded`), and its rays are otherwise walked
    whole. ``hits`` and ``passes`` (H*W*nslices,), cell-major, are incremented in place;
    ``vtop`` is raised in place. The scan's pass-throughs are summed apart and added to
    ``passes`` once per voxel: with whole-number weights (counts, as the map's are) those sums
    are exact, so :func:`trace_rays_threaded`, whose threads each sum their share apart, gives
    the same counters bit for bit. Returns (pass bits, hit bits,
    observed mask, bundles walked, cells walked: every cell a walk entered, the return's own
    included):
    each mask (H*W,), the clearing slices (``bin_h`` high) crossed by rays (set only where
    ``need_bits``, the cells :func:`clear_mask` reads: see :func:`band_cells`) / holding this
    scan's hits, and the cells any ray reached in their band.
    """
    ncell = height * width
    if not _sensor_inside(sensor, origin_x, origin_y, resolution, height, width):
        return np.zeros(ncell, np.uint32), np.zeros(ncell, np.uint32), np.zeros(ncell, np.bool_), 0, 0
    scan = _trace_setup(
        pts,
        sensor,
        ground,
        origin_x,
        origin_y,
        resolution,
        height,
        width,
        band_lo,
        band_hi,
        bin_h,
        solid_h,
        vtop,
        hits,
        weight,
        need_bits,
        bundle_m,
        bundle_voxel,
        1,
    )
    pass_bits, hit_bits, seen, ends, walks, sensor_t, lattice, band, shared, bufs = scan
    gnd, cap, vtop_, need, occ = shared
    arrays = (gnd, cap, vtop_, bufs[0][0], pass_bits, seen, need, occ)
    part = (np.int64(0), np.int64(1))  # the parallel walks' types: one compile serves both
    walked = 0
    for kind in range(3):
        walked += _walk_kind(kind, ends, walks, sensor_t, lattice, band, bundle_m, arrays, part)
    _add_scan(passes, pass_bits, seen, bufs)
    return pass_bits, hit_bits, seen, int(walks[1][1].sum()), walked


def trace_rays_threaded(
    pts: NDArray[np.float32],
    sensor: NDArray[np.float64],
    ground: NDArray[np.float64],
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
    band_lo: float,
    band_hi: float,
    bin_h: float,
    solid_h: float,
    vtop: NDArray[np.float32],
    hits: NDArray[np.float32],
    passes: NDArray[np.float32],
    weight: NDArray[np.float32],
    need_bits: NDArray[np.bool_],
    bundle_m: float = 0.0,
    bundle_voxel: float = 0.1,
    threads: int = 2,
) -> tuple[NDArray[np.uint32], NDArray[np.uint32], NDArray[np.bool_], int, int]:
    """:func:`trace_rays` with the walks on ``threads`` threads (a numba ``prange``; one
    thread: :func:`trace_rays` itself). Each thread walks every ``threads``-th block of
    :data:`_BLOCK` rays (bundles) into pass-through sums of its own, which are then added once
    per voxel, so the result is the same as :func:`trace_rays`'s, bit for bit. The parallel
    kernel compiles on the first call (not with :func:`trace_rays`), and numba's threading
    layer must not be entered from two Python threads at once (the caller serialises)."""
    # The arguments trace_rays and _trace_setup share, spelled once (the setup takes no passes).
    common = (
        pts, sensor, ground, origin_x, origin_y, resolution, height, width,
        band_lo, band_hi, bin_h, solid_h, vtop, hits,
    )  # fmt: skip
    if threads <= 1:
        return trace_rays(*common, passes, weight, need_bits, bundle_m, bundle_voxel)
    ncell = height * width
    if not _sensor_inside(sensor, origin_x, origin_y, resolution, height, width):
        return np.zeros(ncell, np.uint32), np.zeros(ncell, np.uint32), np.zeros(ncell, np.bool_), 0, 0
    scan = _trace_setup(*common, weight, need_bits, bundle_m, bundle_voxel, threads)
    pass_bits, hit_bits, seen, ends, walks, sensor_t, lattice, band, shared, bufs = scan
    # The bundles' walks set the flags the split rays' read: one parallel pass per kind.
    walked = 0
    for kind in range(3):
        walked += _walks_parallel(kind, ends, walks, sensor_t, lattice, band, bundle_m, shared, bufs)
    _add_scan(passes, pass_bits, seen, bufs)
    return pass_bits, hit_bits, seen, int(walks[1][1].sum()), walked


@njit(cache=True)
def _sensor_inside(
    sensor: NDArray[np.float64], origin_x: float, origin_y: float, resolution: float, height: int, width: int
) -> bool:
    """Whether the sensor lies over the grid (no ray is traced otherwise)."""
    inv = 1.0 / resolution
    ci0 = math.floor((sensor[1] - origin_y) * inv)
    cj0 = math.floor((sensor[0] - origin_x) * inv)
    return not (ci0 < 0 or cj0 < 0 or ci0 >= height or cj0 >= width)


@njit(cache=True, fastmath=_FAST)
def _trace_setup(
    pts: NDArray[np.float32],
    sensor: NDArray[np.float64],
    ground: NDArray[np.float64],
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
    band_lo: float,
    band_hi: float,
    bin_h: float,
    solid_h: float,
    vtop: NDArray[np.float32],
    hits: NDArray[np.float32],
    weight: NDArray[np.float32],
    need_bits: NDArray[np.bool_],
    bundle_m: float,
    bundle_voxel: float,
    threads: int,
) -> tuple[Any, ...]:
    """What the walks of :func:`trace_rays` start from (the sensor lies over the grid): the
    float32 ground and the band tops' caps, this scan's hits (added to ``hits`` and ``vtop``
    here), each return's cell and slice, the bundles and which rays are walked whole, and
    zeroed pass-through sums for ``threads`` threads."""
    ncell = height * width
    nbits = _nbits(band_lo, band_hi, bin_h)
    ns = _nbits(band_lo, band_hi, solid_h)
    pass_bits = np.zeros(ncell, dtype=np.uint32)
    hit_bits = np.zeros(ncell, dtype=np.uint32)
    seen = np.zeros(ncell, dtype=np.bool_)
    inv = 1.0 / resolution
    inv_bin = 1.0 / bin_h
    inv_h = 1.0 / solid_h
    sx, sy, sz = sensor[0], sensor[1], sensor[2]
    ci0 = math.floor((sy - origin_y) * inv)
    cj0 = math.floor((sx - origin_x) * inv)
    # The ground per cell as float32 (exact: a minimum of float32 points; NaN without one), so
    # that the walk's table stays in a core's cache. The band limits are added in float64.
    # A rising ray above its cell's band may still meet ground rising ahead. cap[r] is the
    # highest band top of the cells that reach within r cells' distance of the sensor or beyond
    # (a suffix maximum over rings): a rising ray at horizontal distance d above
    # cap[floor(d / resolution) - 2] never comes back into a band (every cell it crosses later
    # holds a point farther than d, so its nearest point is farther than d - sqrt(2) cells).
    gnd = np.empty(ncell, dtype=np.float32)
    # The cells whose band holds a point (a voxel top; every cell clear_mask reads holds one).
    # Elsewhere each voxel a chord spans counts it, with no top to test and no pass bit to set.
    occ = np.zeros(ncell, dtype=np.bool_)
    nring = int(math.hypot(height, width)) + 3
    cap = np.full(nring, -np.inf)
    fy = (sy - origin_y) * inv
    fx = (sx - origin_x) * inv
    for i in range(height):
        # nearest distance (in cells) from the sensor to cell row i / column j, along each axis
        ny = max(0.0, max(i - fy, fy - (i + 1)))
        for j in range(width):
            c = i * width + j
            gc = ground[c]
            gnd[c] = np.float32(gc)
            held = need_bits[c]
            for v in range(c * ns, (c + 1) * ns):
                if vtop[v] != -np.inf:
                    held = True
            occ[c] = held
            if gc == gc:
                nx = max(0.0, max(j - fx, fx - (j + 1)))
                r = int(math.sqrt(nx * nx + ny * ny))
                if gc + band_hi > cap[r]:
                    cap[r] = gc + band_hi
    for r in range(nring - 2, -1, -1):
        if cap[r + 1] > cap[r]:
            cap[r] = cap[r + 1]
    n = pts.shape[0]
    end_cell = np.empty(n, dtype=np.int64)
    end_slice = np.empty(n, dtype=np.int64)
    for k in range(n):
        px = np.float64(pts[k, 0])
        py = np.float64(pts[k, 1])
        pz = np.float64(pts[k, 2])
        c = cell_of(px, py, origin_x, origin_y, inv, height, width)
        end_cell[k] = c
        end_slice[k] = -1
        if c < 0:
            continue
        g = ground[c]
        if _in_band(pz, g, band_lo, band_hi):
            s = _slice_of(pz, g + band_lo, inv_h, ns)
            end_slice[k] = s
            hits[c * ns + s] += weight[k]
            if pz > vtop[c * ns + s]:
                vtop[c * ns + s] = pz
            hit_bits[c] |= _slice_bits(pz, pz, g + band_lo, inv_bin, nbits)
            seen[c] = True
            occ[c] = True
    # A ray is split at the cylinder of radius bundle_m round the sensor when its return lies
    # farther than that plus a cell's diagonal (so that neither its cell on the cylinder nor
    # any bundle's is its return's own).
    split_m = bundle_m + resolution * math.sqrt(2.0)
    sensor_t = (sx, sy, sz)
    lattice = (origin_x, origin_y, resolution, height, width, ci0, cj0)
    band = (band_lo, band_hi, inv_bin, nbits, inv_h, ns)
    # This scan's pass-throughs, per thread; the pass bits and the observed mask per thread
    # too where there are several (one thread writes the outputs themselves).
    nt = max(1, threads)
    scan_pass = np.zeros((nt, ncell * ns), dtype=np.float32)
    scan_bits = np.zeros((nt if nt > 1 else 0, ncell), dtype=np.uint32)
    scan_seen = np.zeros((nt if nt > 1 else 0, ncell), dtype=np.bool_)
    shared = (gnd, cap, vtop, need_bits, occ)
    bufs = (scan_pass, scan_bits, scan_seen)
    ends = (pts, weight, end_cell, end_slice)
    # Three kinds of walk: the rays walked whole, from the sensor to their return; the
    # bundles (see _bundles), from the sensor through every cell entered before the cylinder
    # (the last one's chord whole); the split rays, from the cell after the one they cross the
    # cylinder in to their return. A bundle stands for its rays only where every cell it
    # crosses has a ground estimate of its own (a cell without one takes each ray's last
    # one met, which differs from ray to ray); the rays of the others are walked whole. A
    # split ray's own part is walked only where its bundle reached the cylinder (a bundle that
    # met the ground or rose clear of every band stops its rays there, as each would).
    # Without bundles every ray is walked whole.
    if bundle_m > 0.0 and bundle_voxel > 0.0:
        dirs, member = _bundles(pts, weight, sx, sy, sz, bundle_m, split_m, bundle_voxel)
    else:
        dirs = np.empty((0, 4), dtype=np.float64)
        member = np.full(n, -1, dtype=np.int64)
    grounded = _grounded(dirs, gnd, sensor_t, lattice)
    whole = np.empty(n, dtype=np.bool_)
    for k in range(n):
        whole[k] = member[k] < 0 or not grounded[member[k]]
    reached = np.zeros(dirs.shape[0], dtype=np.bool_)
    walks = (whole, (dirs, grounded, reached), (member, reached))
    return pass_bits, hit_bits, seen, ends, walks, sensor_t, lattice, band, shared, bufs


@njit(cache=True, parallel=True)
def _walks_parallel(
    kind: int,
    ends: tuple[Any, ...],
    walks: tuple[Any, ...],
    sensor: tuple[float, float, float],
    lattice: tuple[Any, ...],
    band: tuple[Any, ...],
    bundle_m: float,
    shared: tuple[Any, ...],
    bufs: tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.bool_]],
) -> int:
    """One kind of :func:`_walks` (0: whole rays, 1: bundles, 2: split rays) on as many
    threads as ``bufs`` has rows, each walking its share into sums of its own (the walks read
    the tables in ``shared`` and write nothing else but a bundle's own ``reached`` flag),
    through the same :func:`_walk_kind` and compiled walks as :func:`trace_rays`."""
    gnd, cap, vtop, need_bits, occ = shared
    scan_pass, scan_bits, scan_seen = bufs
    whole, bundles, far = walks  # (a nested tuple cannot enter the parallel loop whole)
    nt = scan_pass.shape[0]
    walked = np.zeros(nt, dtype=np.int64)
    for t in prange(nt):
        arrays = (gnd, cap, vtop, scan_pass[t], scan_bits[t], scan_seen[t], need_bits, occ)
        part = (np.int64(t), np.int64(nt))
        walked[t] = _walk_kind(
            kind, ends, (whole, bundles, far), sensor, lattice, band, bundle_m, arrays, part
        )
    return int(walked.sum())


@njit(cache=True)
def _walk_kind(
    kind: int,
    ends: tuple[Any, ...],
    walks: tuple[Any, ...],
    sensor: tuple[float, float, float],
    lattice: tuple[Any, ...],
    band: tuple[Any, ...],
    bundle_m: float,
    arrays: tuple[Any, ...],
    part: tuple[np.int64, np.int64],
) -> int:
    """The walks of one kind (0: whole rays, 1: bundles, 2: split rays; ``walks`` as
    :func:`_trace_setup` returns them) into ``arrays``, the share ``part`` of one thread: the
    one place that hands each kind its arguments (see :func:`_walks`)."""
    whole, bundles, far = walks
    if kind == 0:
        return _walks(ends, None, None, whole, sensor, lattice, band, bundle_m, arrays, part)
    if kind == 1:
        return _walks(ends, bundles, None, None, sensor, lattice, band, bundle_m, arrays, part)
    return _walks(ends, None, far, None, sensor, lattice, band, bundle_m, arrays, part)


@njit(cache=True)
def _add_scan(
    passes: NDArray[np.float32],
    pass_bits: NDArray[np.uint32],
    seen: NDArray[np.bool_],
    bufs: tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.bool_]],
) -> None:
    """Add the scan's pass-throughs to the counters (one addition a voxel) and merge the
    threads' pass bits and observed masks into the outputs (their rows exist only where there
    are several threads)."""
    scan_pass, scan_bits, scan_seen = bufs
    nt = scan_pass.shape[0]
    for v in range(passes.shape[0]):
        total = scan_pass[0, v]
        for t in range(1, nt):
            total += scan_pass[t, v]  # whole numbers: exact, in any order
        passes[v] += total
    for t in range(scan_bits.shape[0]):
        for c in range(pass_bits.shape[0]):
            pass_bits[c] |= scan_bits[t, c]
            seen[c] = seen[c] or scan_seen[t, c]


@njit(cache=True)
def _grounded(
    dirs: NDArray[np.float64],
    gnd: NDArray[np.float32],
    sensor: tuple[float, float, float],
    lattice: tuple[Any, ...],
) -> NDArray[np.bool_]:
    """Whether every cell each bundle (``dirs``, :func:`_bundles`) crosses up to the cylinder
    has a ground estimate of its own (the cell walk of :func:`_walks`, nothing counted)."""
    sx, sy, _sz = sensor
    origin_x, origin_y, resolution, height, width, ci0, cj0 = lattice
    nb = dirs.shape[0]
    out = np.zeros(nb, dtype=np.bool_)
    for b in range(nb):
        ci, cj, c = ci0, cj0, ci0 * width + cj0
        step_j, step_i, step_c, t_dx, t_dy, t_mx, t_my = _dda_start(
            dirs[b, 0], dirs[b, 1], ci, cj, sx, sy, origin_x, origin_y, resolution, width
        )
        while True:
            if gnd[c] != gnd[c]:
                break
            if (t_mx if t_mx < t_my else t_my) >= 1.0:
                out[b] = True
                break
            inside, c, ci, cj, t_mx, t_my = _dda_step(
                c, ci, cj, t_mx, t_my, t_dx, t_dy, step_j, step_i, step_c, height, width
            )
            if not inside:
                break
    return out


@njit(cache=True, fastmath=_FAST)
def _walks(
    ends: tuple[Any, ...],
    bundles: tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_]] | None,
    far: tuple[NDArray[np.int64], NDArray[np.bool_]] | None,
    whole: NDArray[np.bool_] | None,
    sensor: tuple[float, float, float],
    lattice: tuple[Any, ...],
    band: tuple[Any, ...],
    bundle_m: float,
    arrays: tuple[Any, ...],
    part: tuple[np.int64, np.int64],
) -> int:
    """The walks of :func:`trace_rays` of one kind (``bundles`` and ``far`` are None or not at
    each call, so that each kind compiles to its own loop): with neither, the rays walked whole
    (those of ``whole``; every ray where it is None), from the sensor to their return; with
    ``bundles`` (their directions and weights, :func:`_bundles`, whether each is walked,
    :func:`_grounded`, and whether each reached the cylinder, set here), the bundles, from
    the sensor through every cell entered before the cylinder, the last one's chord whole;
    with ``far`` (each ray's bundle, -1 for none, and the bundles' ``reached``), the split
    rays whose bundle reached the cylinder, from the cell after the one they cross it in to
    their return.

    Each cell's chord (clipped at the return) adds its pass-throughs; a walk ends after the
    cell the ray leaves at t >= 1 (t = 1 at the return, or on the cylinder for a bundle), where
    the ray leaves the band or the grid, or in the return's own cell. ``part`` = (p, P): only
    the rays (bundles) of every P-th block of :data:`_BLOCK`, from the p-th, are walked (the
    share of one of P threads). Returns the cells entered (each walk's cells, the return's own
    included)."""
    pts, weight, end_cell, end_slice = ends
    sx, sy, sz = sensor
    origin_x, origin_y, resolution, height, width, ci0, cj0 = lattice
    band_lo, band_hi, inv_bin, nbits, inv_h, ns = band
    gnd, cap, vtop, passes, pass_bits, seen, need_bits, occ = arrays
    inv = 1.0 / resolution
    c0 = ci0 * width + cj0
    walked = 0
    n = pts.shape[0]
    if bundles is not None:
        n = bundles[0].shape[0]
    p_id, n_part = part
    for it in range(n):
        if n_part > 1 and (it // _BLOCK) % n_part != p_id:
            continue  # another thread's block
        if far is not None:
            k = it
            member, reached = far
            if member[k] < 0 or not reached[member[k]]:
                continue
            pz = np.float64(pts[k, 2])
            dx = np.float64(pts[k, 0]) - sx
            dy = np.float64(pts[k, 1]) - sy
            dz = pz - sz
            dxy = math.sqrt(dx * dx + dy * dy)
            t0 = bundle_m / dxy
            ci = math.floor((sy + t0 * dy - origin_y) * inv)
            cj = math.floor((sx + t0 * dx - origin_x) * inv)
            if ci < 0 or cj < 0 or ci >= height or cj >= width:
                continue  # the cylinder reaches out of the grid: the bundle went as far as the ray
            ce = end_cell[k]
            se = end_slice[k]
            wk = weight[k]
            g_last = np.float64(gnd[ce if ce >= 0 else c0])
            t_clip = 1.0
            c = ci * width + cj
            step_j, step_i, step_c, t_dx, t_dy, t_mx, t_my = _dda_start(
                dx, dy, ci, cj, sx, sy, origin_x, origin_y, resolution, width
            )
            # out of the cell on the cylinder (its bundle's walk counted it)
            za = sz + (t_mx if t_mx < t_my else t_my) * dz
            inside, c, ci, cj, t_mx, t_my = _dda_step(
                c, ci, cj, t_mx, t_my, t_dx, t_dy, step_j, step_i, step_c, height, width
            )
            if not inside:
                continue
        elif bundles is not None:
            b = it
            if not bundles[1][b]:
                continue
            dirs = bundles[0]
            wk = np.float32(dirs[b, 3])
            dx = dirs[b, 0]
            dy = dirs[b, 1]
            dz = dirs[b, 2]
            dxy = bundle_m
            ce = -1
            se = -1
            pz = np.float64(0.0)
            t_clip = np.inf
            cb = cell_of(sx + dx, sy + dy, origin_x, origin_y, inv, height, width)
            g_last = np.float64(gnd[cb]) if cb >= 0 else np.float64(np.nan)
            if g_last != g_last:
                g_last = np.float64(gnd[c0])
            ci, cj, c = ci0, cj0, c0
            step_j, step_i, step_c, t_dx, t_dy, t_mx, t_my = _dda_start(
                dx, dy, ci, cj, sx, sy, origin_x, origin_y, resolution, width
            )
            za = np.float64(sz)
        else:
            k = it
            pz = np.float64(pts[k, 2])
            dx = np.float64(pts[k, 0]) - sx
            dy = np.float64(pts[k, 1]) - sy
            dz = pz - sz
            dxy = math.sqrt(dx * dx + dy * dy)
            if whole is not None:  # noqa: SIM102 (numba prunes a test of None only on its own)
                if not whole[k]:
                    continue
            ce = end_cell[k]
            se = end_slice[k]
            wk = weight[k]
            g_last = np.float64(gnd[ce if ce >= 0 else c0])
            t_clip = 1.0
            ci, cj, c = ci0, cj0, c0
            step_j, step_i, step_c, t_dx, t_dy, t_mx, t_my = _dda_start(
                dx, dy, ci, cj, sx, sy, origin_x, origin_y, resolution, width
            )
            za = np.float64(sz)
        # The walk: each cell's chord (clipped at t_clip) adds its pass-throughs; it ends
        # after the cell the ray leaves at t >= 1, where the ray leaves the band or the grid,
        # or in the return's own cell ce.
        through = False
        if dz < 0.0:
            # Descending (nearly every ray in band): the chord runs from za down to zb.
            while c != ce:
                walked += 1
                tm = t_mx if t_mx < t_my else t_my
                t1 = tm if tm < t_clip else t_clip
                g = np.float64(gnd[c])
                if g != g:
                    g = g_last
                g_last = g
                zb = sz + t1 * dz
                if g == g:
                    lo = g + band_lo
                    if za <= lo:
                        break  # under the band: the ray meets the ground
                    hi = g + band_hi
                    if zb < hi:
                        # (written out in each loop: an inlined helper with its voxel loop doubled
                        # the walk's time)
                        seen[c] = True
                        zl = max(zb, lo)
                        zh = min(za, hi)
                        s0 = _slice_of(zl, lo, inv_h, ns)
                        s1 = _slice_of(zh, lo, inv_h, ns)
                        v0 = c * ns + s0
                        if not occ[c]:  # no point in the band: every voxel spanned counts
                            passes[v0] += wk
                        else:
                            if need_bits[c]:
                                pass_bits[c] |= _slice_bits(zl, zh, lo, inv_bin, nbits)
                            if zl < vtop[v0] or vtop[v0] == -np.inf:
                                passes[v0] += wk  # under the voxel's top (or into one holding no point)
                        for s in range(s0 + 1, s1 + 1):
                            passes[c * ns + s] += wk
                if tm >= 1.0:
                    through = True
                    break
                inside, c, ci, cj, t_mx, t_my = _dda_step(
                    c, ci, cj, t_mx, t_my, t_dx, t_dy, step_j, step_i, step_c, height, width
                )
                if not inside:
                    break
                za = zb
        else:
            level = dz == 0.0
            while c != ce:
                walked += 1
                tm = t_mx if t_mx < t_my else t_my
                t1 = tm if tm < t_clip else t_clip
                g = np.float64(gnd[c])
                if g != g:
                    g = g_last
                g_last = g
                zb = sz + t1 * dz
                if g == g:
                    lo = g + band_lo
                    hi = g + band_hi
                    zl = za if za < zb else zb
                    zh = zb if za < zb else za
                    if zh <= lo and level:
                        break  # level, under the band: the ray meets the ground
                    if zl > hi:
                        # over its cell's band, rising: done unless ground ahead rises to meet it
                        ring = int(t1 * dxy * inv) - 2
                        if zl > cap[ring if ring > 0 else 0]:
                            break
                    if zh > lo and zl < hi:
                        seen[c] = True
                        zl = max(zl, lo)
                        zh = min(zh, hi)
                        s0 = _slice_of(zl, lo, inv_h, ns)
                        s1 = _slice_of(zh, lo, inv_h, ns)
                        v0 = c * ns + s0
                        if not occ[c]:  # no point in the band: every voxel spanned counts
                            passes[v0] += wk
                        else:
                            if need_bits[c]:
                                pass_bits[c] |= _slice_bits(zl, zh, lo, inv_bin, nbits)
                            if zl < vtop[v0] or vtop[v0] == -np.inf:
                                passes[v0] += wk
                        for s in range(s0 + 1, s1 + 1):
                            passes[c * ns + s] += wk
                if tm >= 1.0:
                    through = True
                    break
                inside, c, ci, cj, t_mx, t_my = _dda_step(
                    c, ci, cj, t_mx, t_my, t_dx, t_dy, step_j, step_i, step_c, height, width
                )
                if not inside:
                    break
                za = zb
        if bundles is not None:
            bundles[2][it] = through
        if c != ce:
            continue  # the walk stopped before the return's cell
        # The return's own cell: the voxels its chord crossed besides the hit's (counted
        # above); for a ground return, those its ray came down through (grass, say).
        walked += 1
        g = np.float64(gnd[c])
        if g == g:
            lo = g + band_lo
            hi = g + band_hi
            zl = za if za < pz else pz
            zh = pz if za < pz else za
            if zh > lo and zl < hi:
                seen[c] = True
                if pz - g <= band_lo and need_bits[c]:
                    pass_bits[c] |= _slice_bits(max(zl, lo), min(zh, hi), lo, inv_bin, nbits)
                zl = max(zl, lo)
                s0 = _slice_of(zl, lo, inv_h, ns)
                s1 = _slice_of(min(zh, hi), lo, inv_h, ns)
                for s in range(s0, s1 + 1):
                    # the lowest voxel's chord counts only under that voxel's top
                    if s != se and (s > s0 or zl < vtop[c * ns + s] or vtop[c * ns + s] == -np.inf):
                        passes[c * ns + s] += wk
    return walked


@njit(cache=True)
def _bundles(
    pts: NDArray[np.float32],
    weight: NDArray[np.float32],
    sx: float,
    sy: float,
    sz: float,
    bundle_m: float,
    split_m: float,
    voxel: float,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The bundles of :func:`trace_rays`: where the rays whose return lies farther than
    ``split_m`` (horizontally) cross the cylinder of radius ``bundle_m`` round the sensor, merged
    per ``voxel``-edged cube (:func:`_voxel_slots`). Returns ((B, 4): each bundle's direction
    from the sensor, scaled to ``bundle_m`` horizontally (the weighted mean of its crossings'
    directions), and its weight (the sum of its rays'); the bundle of each ray, -1 for the
    rays not split)."""
    n = pts.shape[0]
    on_cyl = np.empty((n, 3), dtype=np.float32)
    w_cyl = np.empty(n)
    ray_of = np.empty(n, dtype=np.int64)
    member = np.full(n, -1, dtype=np.int64)
    m = 0
    for k in range(n):
        dx = np.float64(pts[k, 0]) - sx
        dy = np.float64(pts[k, 1]) - sy
        dxy = math.sqrt(dx * dx + dy * dy)
        if dxy > split_m:
            f = bundle_m / dxy
            on_cyl[m, 0] = sx + f * dx
            on_cyl[m, 1] = sy + f * dy
            on_cyl[m, 2] = sz + f * (np.float64(pts[k, 2]) - sz)
            w_cyl[m] = weight[k]
            ray_of[m] = k
            m += 1
    slot, nb = _voxel_slots(on_cyl[:m], voxel)
    sums = np.zeros((nb, 4))
    for q in range(m):
        b = slot[q]
        wq = w_cyl[q]
        sums[b, 0] += wq * (np.float64(on_cyl[q, 0]) - sx)
        sums[b, 1] += wq * (np.float64(on_cyl[q, 1]) - sy)
        sums[b, 2] += wq * (np.float64(on_cyl[q, 2]) - sz)
        sums[b, 3] += wq
    out = np.empty((nb, 4))
    index = np.full(nb, -1, dtype=np.int64)
    kept = 0
    for b in range(nb):
        dx = sums[b, 0] / sums[b, 3]
        dy = sums[b, 1] / sums[b, 3]
        dxy = math.sqrt(dx * dx + dy * dy)
        if dxy <= 0.0:
            continue
        f = bundle_m / dxy  # t = 1 on the cylinder
        out[kept, 0] = dx * f
        out[kept, 1] = dy * f
        out[kept, 2] = sums[b, 2] / sums[b, 3] * f
        out[kept, 3] = sums[b, 3]
        index[b] = kept
        kept += 1
    for q in range(m):
        member[ray_of[q]] = index[slot[q]]
    return out[:kept], member


@njit(cache=True)
def clear_mask(
    pts: NDArray[np.float32],
    ground: NDArray[np.float64],
    pass_bits: NDArray[np.uint32],
    hit_bits: NDArray[np.uint32],
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
    band_lo: float,
    band_hi: float,
    bin_h: float,
) -> NDArray[np.bool_]:
    """Which remembered points to keep: inside the grid, and not in a band slice of their cell
    that a ray of this scan crossed without a hit there. A cell whose lowest slice a ray crossed,
    with no return of this scan anywhere in its band, loses all its band points: the ray ran
    under whatever was remembered there, and nothing answered (a LiDAR rarely gets a ray
    through the slices at its own height, which only far returns cross). Ground-band points
    and overhangs are kept (a ray over the ground clears no ground)."""
    n = pts.shape[0]
    keep = np.ones(n, dtype=np.bool_)
    inv_bin = 1.0 / bin_h
    nbits = _nbits(band_lo, band_hi, bin_h)
    inv = 1.0 / resolution
    for k in range(n):
        c = cell_of(np.float64(pts[k, 0]), np.float64(pts[k, 1]), origin_x, origin_y, inv, height, width)
        if c < 0 or _cleared(
            np.float64(pts[k, 2]), ground[c], pass_bits[c], hit_bits[c], band_lo, band_hi, inv_bin, nbits
        ):
            keep[k] = False
    return keep


@njit(cache=True)
def in_grid(
    pts: NDArray[np.float32], origin_x: float, origin_y: float, resolution: float, height: int, width: int
) -> NDArray[np.bool_]:
    """Which points fall inside the grid (binned as :func:`pivot_nav.terrain.kernels.bin_scan` does)."""
    n = pts.shape[0]
    out = np.empty(n, dtype=np.bool_)
    inv = 1.0 / resolution
    for k in range(n):
        out[k] = (
            cell_of(np.float64(pts[k, 0]), np.float64(pts[k, 1]), origin_x, origin_y, inv, height, width) >= 0
        )
    return out


@njit(cache=True)
def compact(
    pts: NDArray[np.float32], slot: NDArray[np.int32], keep_old: NDArray[np.bool_], n_live: int
) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
    """The rows of (``pts``, ``slot``) to keep: the first ``n_live`` all, then those of ``keep_old``."""
    n = pts.shape[0]
    m = n_live
    for k in range(keep_old.shape[0]):
        if keep_old[k]:
            m += 1
    out = np.empty((m, 3), dtype=np.float32)
    out_slot = np.empty(m, dtype=np.int32)
    at = 0
    for k in range(n):
        if k < n_live or keep_old[k - n_live]:
            out[at, 0] = pts[k, 0]
            out[at, 1] = pts[k, 1]
            out[at, 2] = pts[k, 2]
            out_slot[at] = slot[k]
            at += 1
    return out, out_slot


@njit(cache=True)
def crop_rows(
    pts: NDArray[np.float32],
    ends: NDArray[np.int64],
    origin_x: float,
    origin_y: float,
    resolution: float,
    height: int,
    width: int,
) -> tuple[int, NDArray[np.int64]]:
    """Drop, in place, the rows from ``ends[0]`` on that fall outside the grid (the rows before it
    are kept as they are); the rest move up in order. Returns the rows left and, per part
    ``ends[p]..ends[p + 1]``, how many of its rows are left."""
    inv = 1.0 / resolution
    nparts = ends.shape[0] - 1
    kept = np.zeros(max(nparts, 0), dtype=np.int64)
    m = ends[0]
    for p in range(nparts):
        for k in range(ends[p], ends[p + 1]):
            if (
                cell_of(np.float64(pts[k, 0]), np.float64(pts[k, 1]), origin_x, origin_y, inv, height, width)
                >= 0
            ):
                if m != k:
                    pts[m, 0] = pts[k, 0]
                    pts[m, 1] = pts[k, 1]
                    pts[m, 2] = pts[k, 2]
                m += 1
                kept[p] += 1
    return m, kept


@njit(cache=True)
def select_rows(pts: NDArray[np.float32], keep: NDArray[np.bool_], start: int) -> NDArray[np.float32]:
    """The rows ``k`` of ``pts`` with ``keep[start + k]`` (``pts[keep[start:start + len(pts)]]``,
    without numpy's index array)."""
    n = pts.shape[0]
    m = 0
    for k in range(n):
        if keep[start + k]:
            m += 1
    out = np.empty((m, 3), dtype=np.float32)
    at = 0
    for k in range(n):
        if keep[start + k]:
            out[at, 0] = pts[k, 0]
            out[at, 1] = pts[k, 1]
            out[at, 2] = pts[k, 2]
            at += 1
    return out


@njit(cache=True)
def bin_points(
    pts: NDArray[np.float32], origin_x: float, origin_y: float, resolution: float, height: int, width: int
) -> tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.int32], NDArray[np.float32], bool]:
    """:func:`pivot_nav.terrain.kernels.bin_scan` of points already in odom, finite, in range and
    inside the grid (no transform, no filter, no copy): the same slots, cells and minima.

    Returns (the slot of each point (N,) int32, the slot of each grid cell (H*W,) int32 with -1
    where empty, the cell of each slot (K,) int32, lowest z per grid cell (H*W,) float32 with
    +inf where empty, whether every point was inside the grid: when not, the binning stopped at
    the first one outside and the rest is void)."""
    n = pts.shape[0]
    ncell = height * width
    slot = np.empty(n, dtype=np.int32)
    slot_of = np.full(ncell, -1, dtype=np.int32)
    cells = np.empty(min(n, ncell), dtype=np.int32)
    zmin = np.full(ncell, np.inf, dtype=np.float32)
    inv = 1.0 / resolution
    k_slots = 0
    for k in range(n):
        c = cell_of(np.float64(pts[k, 0]), np.float64(pts[k, 1]), origin_x, origin_y, inv, height, width)
        if c < 0:
            return slot, slot_of, cells[:k_slots], zmin, False
        s = slot_of[c]
        if s < 0:
            s = k_slots
            slot_of[c] = s
            cells[s] = c
            k_slots += 1
        slot[k] = s
        zf = pts[k, 2]
        zc = zmin[c]
        zmin[c] = zf if zf < zc else zc
    return slot, slot_of, cells[:k_slots], zmin, True


@njit(cache=True)
def mark_seen(
    cells: NDArray[np.int32],
    slot: NDArray[np.int32],
    n_live: int,
    seen: NDArray[np.bool_],
    seen_t: NDArray[np.float64],
    t: float,
) -> None:
    """Set ``seen_t`` to ``t`` (in place) where a ray reached (``seen``) or one of the first
    ``n_live`` points (the newest scan's) fell."""
    for c in range(seen.shape[0]):
        if seen[c]:
            seen_t[c] = t
    for k in range(n_live):
        seen_t[cells[slot[k]]] = t


@njit(cache=True)
def band_voxels(
    pts: NDArray[np.float32],
    slot: NDArray[np.int32],
    cells: NDArray[np.int32],
    start: int,
    ground: NDArray[np.float64],
    band_lo: float,
    band_hi: float,
    solid_h: float,
) -> tuple[NDArray[np.bool_], NDArray[np.float32]]:
    """What the tracer needs of the binned points (all inside the grid, each point's cell read
    from the binning, ``cells[slot[k]]``), in one pass.

    Returns (:func:`band_cells` of ``pts[start:]``: the cells holding a remembered band point,
    whose pass bits :func:`clear_mask_binned` reads; the highest z of the points in each
    solid-factor voxel (H*W*nslices,), float32, -inf where none: :func:`trace_rays`'s
    voxel tops)."""
    ncell = ground.shape[0]
    ns = _nbits(band_lo, band_hi, solid_h)
    inv_h = 1.0 / solid_h
    need = np.zeros(ncell, dtype=np.bool_)
    vtop = np.full(ncell * ns, -np.inf, dtype=np.float32)
    for k in range(pts.shape[0]):
        c = cells[slot[k]]
        g = ground[c]
        z = np.float64(pts[k, 2])
        if _in_band(z, g, band_lo, band_hi):
            v = c * ns + _slice_of(z, g + band_lo, inv_h, ns)
            if pts[k, 2] > vtop[v]:
                vtop[v] = pts[k, 2]
            if k >= start:
                need[c] = True
    return need, vtop


@njit(cache=True)
def classify_voxels(
    pts: NDArray[np.float32],
    slot: NDArray[np.int32],
    cells: NDArray[np.int32],
    start: int,
    ground: NDArray[np.float64],
    ref: NDArray[np.float64],
    band_lo: float,
    band_hi: float,
    solid_h: float,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.int32],
    NDArray[np.int32],
    NDArray[np.float64],
    NDArray[np.bool_],
    NDArray[np.float32],
]:
    """:func:`pivot_nav.terrain.kernels.classify_points` and :func:`band_voxels` in one pass,
    before the clearing, over the binned points (the newest scan's first, the remembered ones
    from ``start``).

    The clearing drops only remembered band points, so the plane moments (ground points) and
    the overhang counts are final here; :func:`clear_mask_binned` then takes each dropped
    point off its cell's band count and raises the top by the remembered band points it keeps.
    Returns (moments, band count, overhang count, top z of the ground points and of the
    newest scan's band points (-inf where none), per slot; the cells holding a remembered band
    point; the voxel tops, as :func:`band_voxels`)."""
    ncell = ground.shape[0]
    nslot = cells.shape[0]
    ns = _nbits(band_lo, band_hi, solid_h)
    inv_h = 1.0 / solid_h
    gs = np.empty(nslot)
    for q in range(nslot):
        gs[q] = ground[cells[q]]
    mom = np.zeros((nslot, N_MOMENTS))
    band = np.zeros(nslot, dtype=np.int32)
    over = np.zeros(nslot, dtype=np.int32)
    top = np.full(nslot, -np.inf)
    need = np.zeros(ncell, dtype=np.bool_)
    vtop = np.full(ncell * ns, -np.inf, dtype=np.float32)
    rx, ry, rz = ref[0], ref[1], ref[2]
    for k in range(pts.shape[0]):
        q = slot[k]
        z = np.float64(pts[k, 2])
        g = gs[q]
        h = z - g
        if h > band_hi:
            over[q] += 1
            continue
        if h > band_lo:
            band[q] += 1
            c = cells[q]
            v = c * ns + _slice_of(z, g + band_lo, inv_h, ns)
            if pts[k, 2] > vtop[v]:
                vtop[v] = pts[k, 2]
            if k >= start:
                need[c] = True
                continue  # may be cleared: its top is counted by clear_mask_binned
            if z > top[q]:
                top[q] = z
            continue
        if z > top[q]:
            top[q] = z
        add_moments(mom, q, np.float64(pts[k, 0]) - rx, np.float64(pts[k, 1]) - ry, z - rz)
    return mom, band, over, top, need, vtop


@njit(cache=True)
def clear_mask_binned(
    pts: NDArray[np.float32],
    slot: NDArray[np.int32],
    cells: NDArray[np.int32],
    start: int,
    ground: NDArray[np.float64],
    pass_bits: NDArray[np.uint32],
    hit_bits: NDArray[np.uint32],
    band_lo: float,
    band_hi: float,
    bin_h: float,
    band: NDArray[np.int32],
    top: NDArray[np.float64],
) -> NDArray[np.bool_]:
    """:func:`clear_mask` of the binned points ``pts[start:]`` (all inside the grid), their
    cells read from the binning (``cells[slot[k]]``) instead of recomputed; the mask is over
    ``pts[start:]``. The band counts and tops of :func:`classify_voxels` are finished in
    place: each dropped point is taken off its slot's ``band``, and ``top`` is raised by the
    band points kept."""
    n = pts.shape[0] - start
    keep = np.ones(n, dtype=np.bool_)
    inv_bin = 1.0 / bin_h
    nbits = _nbits(band_lo, band_hi, bin_h)
    for k in range(n):
        q = slot[start + k]
        c = cells[q]
        z = np.float64(pts[start + k, 2])
        g = ground[c]
        if _cleared(z, g, pass_bits[c], hit_bits[c], band_lo, band_hi, inv_bin, nbits):
            keep[k] = False
            band[q] -= 1
        elif _in_band(z, g, band_lo, band_hi) and z > top[q]:
            top[q] = z
    return keep


@njit(cache=True)
def ray_layers(
    hits: NDArray[np.float32],
    passes: NDArray[np.float32],
    nslices: int,
    seen_t: NDArray[np.float64],
    t: float,
    floor: float,
) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
    """The ray layers of each cell in one pass, from the per-voxel counters of
    :func:`trace_rays` (``nslices`` voxels a cell, cell-major).

    Solid factor: the hit-weighted mean over the cell's voxels of ``hits / (hits + passes)``,
    that is ``sum(h_k^2 / (h_k + p_k)) / sum(h_k)``; 0 where rays crossed the band and none
    ended in it; NaN where the cell's observations fall below ``floor``. A voxel without hits
    adds nothing: the rays over a low obstacle cross empty voxels, not the obstacle's.
    Observations: ``hits + passes`` summed over the voxels. Age: ``t - seen_t``. All float32;
    the counters of a cell below the floor are set to zero in place."""
    ncell = seen_t.shape[0]
    solid = np.empty(ncell, dtype=np.float32)
    obs = np.empty(ncell, dtype=np.float32)
    age = np.empty(ncell, dtype=np.float32)
    for c in range(ncell):
        o = 0.0
        sh = 0.0
        num = 0.0
        for s in range(c * nslices, (c + 1) * nslices):
            h = np.float64(hits[s])
            v = h + np.float64(passes[s])
            o += v
            if h > 0.0:
                sh += h
                num += h * h / v
        if o < floor:
            for s in range(c * nslices, (c + 1) * nslices):
                hits[s] = 0.0
                passes[s] = 0.0
            obs[c] = 0.0
            solid[c] = np.nan
        else:
            obs[c] = o
            solid[c] = num / sh if sh > 0.0 else 0.0
        age[c] = t - seen_t[c]
    return solid, obs, age
