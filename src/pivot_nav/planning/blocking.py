"""The cells that cut the corridor (a ``NoPath``'s blocking region) and their region polygons.

The corridor is rasterised in (p, q); free raster nodes reachable from the robot form region
R. Inflated-obstacle components (8-connected, in the raster) that touch R and also touch
another free region (larger than ``_MIN_POCKET_M2``) or the window end are the ones that cut
the corridor; the blocking cells are the UN-inflated lethal cells inside the corridor that
belong to those components. Many small blobs (vegetation) whose inflated union cuts the
corridor form one such component, so all their lethal cells are reported. Regions group the
blocking cells by the inflated component they belong to (blobs closer than the footprint's
diameter form one region, as the robot cannot pass between them).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.costmap import Costmap
from pivot_nav.planning.field import Field, GridReach, Raster
from pivot_nav.planning.path import TaughtPath

__all__ = ["blocking_cells", "regions_from_cells"]

#: Free pockets smaller than this (m^2 in (p, q)) beyond an obstacle do not make it a cut: a
#: sliver between two inflated blobs is not somewhere the robot could go.
_MIN_POCKET_M2 = 0.5
_EIGHT = np.ones((3, 3), bool)


def blocking_cells(
    path: TaughtPath,
    field: Field,
    raster: Raster,
    *,
    p_lo: float,
    p_hi: float,
    q_max: float,
    p_hint: float,
    margin: float = 0.0,
) -> NDArray[np.bool_]:
    """(H, W) mask of the un-inflated lethal cells in the corridor that separate robot and window end.

    Cells inside the corridor come first. Only when none of them qualifies are cells up to
    ``margin`` (the footprint inflation) beyond the window end or the corridor's sides taken:
    their inflation alone can close the corridor's edge, and the caller still needs a region.
    """
    bounds = (p_lo, p_hi, q_max)
    mask = _cut_cells(path, field, raster, bounds, p_hint, 0.0)
    if margin > 0.0 and not mask.any():
        mask = _cut_cells(path, field, raster, bounds, p_hint, margin)
    return mask


def _cut_cells(
    path: TaughtPath,
    field: Field,
    raster: Raster,
    bounds: tuple[float, float, float],
    p_hint: float,
    margin: float,
) -> NDArray[np.bool_]:
    """:func:`blocking_cells` for one margin; ``bounds`` is (p_lo, p_hi, q_max)."""
    p_lo, p_hi, q_max = bounds
    reach = raster.reachable
    blocked = ~raster.free
    lab_b, n_b = ndimage.label(blocked, structure=_EIGHT)
    mask = np.zeros(field.raw.shape, bool)
    if n_b == 0:
        return mask
    other = raster.free & ~reach
    lab_f, n_f = ndimage.label(other)  # 4-connected, like the corner-free raster search
    cell_area = (raster.pp[1] - raster.pp[0]) * (raster.qq[1] - raster.qq[0])
    sizes = np.bincount(lab_f.ravel(), minlength=n_f + 1)
    big = sizes * cell_area >= _MIN_POCKET_M2
    big[0] = False
    touches_far = np.zeros(n_f + 1, bool)
    if n_f:
        touches_far[np.unique(lab_f[-1][lab_f[-1] > 0])] = True
    significant = big | touches_far
    sig_other = significant[lab_f] & other
    near_r = ndimage.binary_dilation(reach, structure=_EIGHT)
    near_o = ndimage.binary_dilation(sig_other, structure=_EIGHT)
    ids = np.arange(n_b + 1)
    touch_r = np.isin(ids, np.unique(lab_b[blocked & near_r]))
    touch_o = np.isin(ids, np.unique(lab_b[blocked & near_o]))
    touch_end = np.isin(ids, np.unique(lab_b[-1][lab_b[-1] > 0]))
    qualifying = touch_r & (touch_o | touch_end)
    qualifying[0] = False
    if not qualifying.any():
        return mask
    # Un-inflated lethal cells whose centre lies inside the corridor window.
    _x0, _x1, _y0, _y1 = field.costmap.extent
    xy_all = raster.xy.reshape(-1, 2)
    pad = 2 * field.costmap.resolution + margin
    lo = xy_all.min(axis=0) - pad
    hi = xy_all.max(axis=0) + pad
    ii, jj = np.nonzero(field.raw)
    if len(ii) == 0:
        return mask
    centres = field.costmap.cell_to_world(ii, jj)
    box = (
        (centres[:, 0] >= lo[0])
        & (centres[:, 0] <= hi[0])
        & (centres[:, 1] >= lo[1])
        & (centres[:, 1] <= hi[1])
    )
    ii, jj, centres = ii[box], jj[box], centres[box]
    if len(ii) == 0:
        return mask
    window = max(p_hi - p_lo, 1.0) + 2.0 + margin
    pq = path.to_pq(centres, p_hint=p_hint, window=window)
    tol = 1e-6
    inside = (
        (pq[:, 0] >= p_lo - tol)
        & (pq[:, 0] <= p_hi + margin + tol)
        & (np.abs(pq[:, 1]) <= q_max + margin + tol)
    )
    # Consistency: the cell must round-trip (not in a folded/clamped part of the corridor).
    back = path.to_xy(pq[:, 0], pq[:, 1])
    inside &= np.hypot(*(back - centres).T) < 1e-3
    ii, jj, pq = ii[inside], jj[inside], pq[inside]
    if len(ii) == 0:
        return mask
    dp = raster.pp[1] - raster.pp[0]
    dq = raster.qq[1] - raster.qq[0]
    a = np.clip(np.rint((pq[:, 0] - raster.pp[0]) / dp).astype(int), 0, len(raster.pp) - 1)
    b = np.clip(np.rint((pq[:, 1] - raster.qq[0]) / dq).astype(int), 0, len(raster.qq) - 1)
    lab = lab_b[a, b]
    # A raw cell whose nearest node is free (tiny inflation): take any blocked neighbour's label.
    for k in np.nonzero(lab == 0)[0]:
        for da in (-1, 0, 1):
            for db in (-1, 0, 1):
                aa, bb = a[k] + da, b[k] + db
                if 0 <= aa < lab_b.shape[0] and 0 <= bb < lab_b.shape[1] and lab_b[aa, bb]:
                    lab[k] = lab_b[aa, bb]
    sel = qualifying[lab]
    if not sel.any() and raster.grid is not None and not raster.grid.end_reachable:
        sel = _grid_cut(raster.grid, ii, jj, pq[:, 0] >= p_hint - 1e-6)
    mask[ii[sel], jj[sel]] = True
    return mask


def _grid_cut(
    grid: GridReach, ii: NDArray[np.intp], jj: NDArray[np.intp], ahead: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Lethal cells (given by costmap index) of the blocked corridor components that border the
    robot's free component on the grid: the boundary that encloses it, ahead of the robot."""
    blocked = grid.corridor & ~grid.free
    lab, n = ndimage.label(blocked, structure=_EIGHT)
    if n == 0 or grid.robot_label == 0:
        return np.zeros(len(ii), bool)
    near = ndimage.binary_dilation(grid.label == grid.robot_label, structure=_EIGHT)
    ids = np.zeros(n + 1, bool)
    ids[np.unique(lab[blocked & near])] = True
    ids[0] = False
    li, lj = ii - grid.i0, jj - grid.j0
    h, w = lab.shape
    ok = (li >= 0) & (li < h) & (lj >= 0) & (lj < w)
    out = np.zeros(len(ii), bool)
    out[ok] = ids[lab[li[ok], lj[ok]]]
    return out & ahead


def regions_from_cells(
    mask: NDArray[np.bool_],
    costmap: Costmap,
    robot_xy: tuple[float, float],
    *,
    blocked: NDArray[np.bool_] | NDArray[np.uint8] | None = None,
) -> list[NDArray[np.float64]]:
    """Polygons (convex hulls of clusters of cells, CCW), nearest to the robot first.

    Cells cluster 8-connected; with ``blocked`` (the inflated grid), cells whose inflated
    components are the same form one cluster (blobs the footprint cannot pass between).
    """
    from scipy.spatial import ConvexHull

    if blocked is not None:
        both = (np.asarray(blocked) != 0) | mask
        lab_all, _ = ndimage.label(both, structure=_EIGHT)
        lab, n = ndimage.label(mask, structure=_EIGHT)
        # Renumber the mask's clusters by the inflated component that holds them.
        ids = np.unique(lab_all[mask])
        remap = np.zeros(int(lab_all.max()) + 1, np.int64)
        remap[ids] = np.arange(1, len(ids) + 1)
        lab = np.where(mask, remap[lab_all], 0)
        n = len(ids)
    else:
        lab, n = ndimage.label(mask, structure=_EIGHT)
    out: list[tuple[float, NDArray[np.float64]]] = []
    res = costmap.resolution
    x0, y0 = costmap.origin
    for k in range(1, n + 1):
        ii, jj = np.nonzero(lab == k)
        corners = np.concatenate(
            [np.stack([x0 + (jj + dx) * res, y0 + (ii + dy) * res], axis=1) for dx in (0, 1) for dy in (0, 1)]
        )
        hull = ConvexHull(corners)
        poly = corners[hull.vertices]
        centres = costmap.cell_to_world(ii, jj)
        d = float(np.min(np.hypot(centres[:, 0] - robot_xy[0], centres[:, 1] - robot_xy[1])))
        out.append((d, poly))
    out.sort(key=lambda t: t[0])
    return [p for _, p in out]
