"""The planning grid (footprint-inflated costmap) and the corridor raster used for connectivity.

Footprint: lethal cells (plus unknown cells when ``unknown_is_lethal``) are dilated by a disk
of the footprint inflation radius and the robot is planned as a point on the result; cells
within the circumscribed radius may get a minimum cost (``circumscribed_cost``) as a soft
margin for the footprint's corners.

Connectivity is decided on the planning grid itself (:func:`grid_reach`): the corridor's cells
(every cell holding a raster node; outside the map follows the unknown policy) are split into
4-connected free components, which is exactly what the planner's cell-by-cell chord check
can cross (a path may not pass between two blocked cells that touch at a corner). A raster
node is reachable when its cell lies in the robot's component. The cells that cut the
corridor when it is not connected come from :mod:`pivot_nav.planning.blocking`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap import Costmap
from pivot_nav.planning.path import TaughtPath

__all__ = [
    "Field",
    "GridReach",
    "Problem",
    "Raster",
    "build_field",
    "descend",
    "dilate_disk",
    "disk_widths",
    "grid_reach",
    "guide_nodes",
    "rasterise",
]

#: Raster nodes searched each way for a free start node when the robot's nearest one is
#: blocked (its own point is free): with a step of at most half a cell, 2 nodes reach the
#: neighbouring cell.
_START_SEARCH = 2


@dataclass
class Field:
    """The grid the planner checks against (all arrays (H, W), costmap frame)."""

    blocked: NDArray[np.uint8]
    raw: NDArray[np.bool_]
    cost: NDArray[np.float32]
    prm: NDArray[np.float64]
    costmap: Costmap
    escaped: int = 0

    def blocked_at(self, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether world points (N, 2) fall in blocked cells (outside = the unknown policy)."""
        i, j = self.costmap.world_to_cell(xy)
        inside = self.costmap.in_bounds(i, j)
        out = np.full(len(i), bool(self.prm[3] > 0.5))
        out[inside] = self.blocked[i[inside], j[inside]] != 0
        return out

    def raw_at(self, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether world points (N, 2) fall in un-inflated lethal cells (outside: unknown policy)."""
        i, j = self.costmap.world_to_cell(xy)
        inside = self.costmap.in_bounds(i, j)
        out = np.full(len(i), bool(self.prm[3] > 0.5))
        out[inside] = self.raw[i[inside], j[inside]]
        return out

    def cost_at(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        """Planning cost at world points (N, 2)."""
        i, j = self.costmap.world_to_cell(xy)
        inside = self.costmap.in_bounds(i, j)
        out = np.full(len(i), float(self.prm[4]))
        out[inside] = self.cost[i[inside], j[inside]]
        return out


def _disk(radius: float, res: float) -> NDArray[np.bool_] | None:
    r = int(np.floor(radius / res + 1e-9))
    if r <= 0:
        return None
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.asarray((xx**2 + yy**2) <= (radius / res) ** 2 + 1e-9)


@functools.lru_cache(maxsize=64)
def disk_widths(radius: float, res: float) -> NDArray[np.int64]:
    """Half-widths per row of the disk of ``radius`` (m) on cells of ``res`` (a cell is in it when
    its centre offset is within the radius), for ``_grid_kernels.dilate_rows``; empty when the
    disk is a single cell. Read-only and cached: every planning call asks for the same few."""
    disk = _disk(radius, res)
    if disk is None:
        widths = np.zeros(0, np.int64)
    else:
        cols = np.abs(np.arange(disk.shape[1]) - disk.shape[1] // 2)
        widths = np.where(disk.any(axis=1), np.where(disk, cols[None, :], -1).max(axis=1), -1)
    out = np.asarray(widths, dtype=np.int64)
    out.flags.writeable = False
    return out


def dilate_disk(mask: NDArray[np.bool_], radius: float, res: float) -> NDArray[np.bool_]:
    """``mask`` dilated by the disk of ``radius`` (m) on cells of ``res`` (as
    ``scipy.ndimage.binary_dilation`` with that disk)."""
    from pivot_nav.planning._grid_kernels import dilate_rows

    widths = disk_widths(radius, res)
    if len(widths) == 0 or not mask.any():
        return mask.copy()
    return np.asarray(dilate_rows(np.ascontiguousarray(mask), widths))


def build_field(
    costmap: Costmap,
    *,
    inflation: float,
    circumscribed: float,
    circumscribed_cost: float,
    unknown_is_lethal: bool,
    unknown_cost: float,
    alpha: float,
    beta: float,
    edge_step: float,
    start_xy: tuple[float, float],
) -> Field:
    """Inflate the costmap for a point robot; free an escape disk if the start is only inflated."""
    from pivot_nav.planning._grid_kernels import planning_grid

    res = costmap.resolution
    ring = np.zeros(0, np.int64)
    if circumscribed_cost > 0 and circumscribed > inflation:
        ring = disk_widths(circumscribed, res)
    raw, blocked_u8, cost = planning_grid(
        np.ascontiguousarray(costmap.lethal), np.ascontiguousarray(costmap.unknown),
        np.ascontiguousarray(costmap.cost, dtype=np.float32), unknown_is_lethal, unknown_cost,
        disk_widths(inflation, res), ring, circumscribed_cost,
    )  # fmt: skip
    escaped = 0
    i0, j0 = costmap.world_to_cell(np.array([start_xy]))
    if costmap.in_bounds(i0, j0)[0] and blocked_u8[i0[0], j0[0]] and not raw[i0[0], j0[0]]:
        # The robot sits in the inflation of an obstacle (noise, a new return close by): let it
        # leave. Inflated-only cells within the inflation radius of the robot become free at
        # the highest cost, so the plan leaves them by the shortest way.
        X, Y = costmap.cell_centers()
        near = (X - start_xy[0]) ** 2 + (Y - start_xy[1]) ** 2 <= (inflation + res) ** 2
        free_now = near & (blocked_u8 != 0) & ~raw
        escaped = int(free_now.sum())
        blocked_u8 = np.where(free_now, np.uint8(0), blocked_u8).astype(np.uint8)
        cost = np.where(free_now, np.float32(1.0), cost).astype(np.float32)
    x0, y0 = costmap.origin
    prm = np.array(
        [x0, y0, res, 1.0 if unknown_is_lethal else 0.0, unknown_cost, alpha, beta, edge_step],
        dtype=np.float64,
    )
    return Field(
        blocked=np.ascontiguousarray(blocked_u8),
        raw=raw,
        cost=np.ascontiguousarray(cost),
        prm=prm,
        costmap=costmap,
        escaped=escaped,
    )


@dataclass
class Raster:
    """The corridor sampled on a (p, q) lattice: node (a, b) is (pp[a], qq[b])."""

    pp: NDArray[np.float64]
    qq: NDArray[np.float64]
    xy: NDArray[np.float64]
    free: NDArray[np.bool_]
    weight: NDArray[np.float64]
    dist: NDArray[np.float64]
    start: tuple[int, int]
    grid: GridReach | None = None

    @property
    def reachable(self) -> NDArray[np.bool_]:
        """Free nodes connected to the robot (on the grid when :func:`grid_reach` has run)."""
        if self.grid is not None:
            return self.grid.reach_nodes
        return np.asarray(np.isfinite(self.dist))


@dataclass
class GridReach:
    """Connectivity of the corridor on the planning grid (a local window of it).

    Attributes:
        i0, j0: costmap cell of local cell (0, 0) (the window may reach outside the map).
        free: (h, w) corridor cells that are not blocked.
        corridor: (h, w) cells holding a raster node (and the robot's cell).
        label: (h, w) 1 on the robot's 4-connected component of ``free``, 0 elsewhere.
        robot: local cell of the robot; ``robot_label`` its label (1, or 0 when blocked).
        node_cells: (n_p, n_q, 2) local cell of each raster node.
        reach_nodes: (n_p, n_q) raster nodes whose cell is in the robot's component.
    """

    i0: int
    j0: int
    free: NDArray[np.bool_]
    label: NDArray[np.int32]
    corridor: NDArray[np.bool_]
    robot: tuple[int, int]
    robot_label: int
    node_cells: NDArray[np.int64]
    reach_nodes: NDArray[np.bool_]

    @property
    def end_reachable(self) -> bool:
        """Whether a cell of the window end is in the robot's component."""
        return bool(self.reach_nodes[-1].any())


def grid_reach(
    field: Field,
    raster: Raster,
    robot_xy: tuple[float, float],
    *,
    node_cells: NDArray[np.int64] | None = None,
) -> GridReach:
    """The robot's 4-connected component of the corridor's free grid cells (see the module doc);
    ``node_cells`` (N, 2) are the raster nodes' cells when already known."""
    from pivot_nav.planning._grid_kernels import robot_component

    cm = field.costmap
    n_p, n_q = raster.free.shape
    if node_cells is None:
        ii, jj = cm.world_to_cell(raster.xy.reshape(-1, 2))
        node_cells = np.stack([ii, jj], axis=1)
    ri, rj = cm.world_to_cell(np.array([robot_xy], dtype=np.float64))
    cells = np.ascontiguousarray(node_cells, dtype=np.int64)
    i0, j0, free, corridor, comp, reach = robot_component(
        field.blocked, bool(field.prm[3] > 0.5), cells, int(ri[0]), int(rj[0])
    )
    robot = (int(ri[0]) - i0, int(rj[0]) - j0)
    robot_label = int(comp[robot])
    local = cells - np.array([i0, j0], dtype=np.int64)
    return GridReach(
        i0=int(i0),
        j0=int(j0),
        free=free,
        corridor=corridor,
        label=comp.astype(np.int32),
        robot=robot,
        robot_label=robot_label,
        node_cells=local.reshape(n_p, n_q, 2),
        reach_nodes=reach.reshape(n_p, n_q),
    )


def rasterise(
    path: TaughtPath,
    field: Field,
    *,
    p_lo: float,
    p_hi: float,
    q_max: float,
    step: float,
    start_pq: tuple[float, float],
    alpha: float,
    beta: float,
    robot_xy: tuple[float, float] | None = None,
) -> Raster:
    """Sample the corridor, run Dijkstra from the robot's node (8-connected), then decide
    connectivity on the grid (:func:`grid_reach`; the robot at ``robot_xy``, default the
    image of ``start_pq``)."""
    from pivot_nav.planning._grid_kernels import sample_corridor
    from pivot_nav.planning._kernels import map_pq
    from pivot_nav.planning._raster_kernels import dijkstra_raster

    n_p = max(2, int(np.ceil((p_hi - p_lo) / step - 1e-9)) + 1)
    n_q = max(3, 2 * int(np.ceil(q_max / step - 1e-9)) + 1)
    pp = np.linspace(p_lo, p_hi, n_p)
    qq = np.linspace(-q_max, q_max, n_q)
    prm = field.prm.copy()
    prm[5], prm[6] = alpha, beta
    xy, free, weight, cells = sample_corridor(path.array, pp, qq, field.blocked, field.cost, prm)
    a = int(np.clip(round((start_pq[0] - p_lo) / (pp[1] - pp[0])), 0, n_p - 1))
    b = int(np.clip(round((start_pq[1] + q_max) / (qq[1] - qq[0])), 0, n_q - 1))
    if not free[a, b]:
        # The robot's own point is free (checked by the caller); its nearest node may not be.
        best = None
        for da in range(-_START_SEARCH, _START_SEARCH + 1):
            for db in range(-_START_SEARCH, _START_SEARCH + 1):
                aa, bb = a + da, b + db
                if 0 <= aa < n_p and 0 <= bb < n_q and free[aa, bb]:
                    d = da * da + db * db
                    if best is None or d < best[0]:
                        best = (d, aa, bb)
        if best is not None:
            a, b = best[1], best[2]
    dist = dijkstra_raster(free, weight, float(pp[1] - pp[0]), float(qq[1] - qq[0]), a, b)
    raster = Raster(pp=pp, qq=qq, xy=xy, free=free, weight=weight, dist=dist, start=(a, b))
    if robot_xy is None:
        rxy = map_pq(path.array, np.array([[start_pq[0], start_pq[1]]]))[0, :2]
        robot_xy = (float(rxy[0]), float(rxy[1]))
    raster.grid = grid_reach(field, raster, robot_xy, node_cells=cells.reshape(-1, 2))
    return raster


def guide_nodes(raster: Raster, end: tuple[int, int]) -> NDArray[np.int64]:
    """Raster nodes (M, 2) of the steepest-descent path from ``end`` back to the robot's node."""
    return descend(raster.dist, raster.start, end)


def descend(dist: NDArray[np.float64], start: tuple[int, int], end: tuple[int, int]) -> NDArray[np.int64]:
    """Steepest descent (8-neighbours) on a distance field from ``end`` back to ``start``."""
    from pivot_nav.planning._raster_kernels import descend as descend_kernel

    return np.asarray(descend_kernel(dist, start[0], start[1], end[0], end[1]))


@dataclass
class Problem:
    """The planning problem of one call: the grid, the corridor raster and the window in p."""

    field: Field
    raster: Raster
    p_lo: float
    p_hi: float
