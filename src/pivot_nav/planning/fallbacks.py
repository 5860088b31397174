"""Plans for when BIT* found none within its budget though the corridor is connected.

Tried in order by the facade, each returns a :class:`~pivot_nav.planning.results.Plan` whose
every edge passed the exact edge check, or None:

1. :func:`guide_plan`: the corridor raster's Dijkstra path (``source = "guide"``).
2. :func:`grid_plan`: the centres of the robot's free grid component, shortcut greedily
   (``source = "grid"``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from pivot_nav.planning import field as fld
from pivot_nav.planning.path import TaughtPath
from pivot_nav.planning.results import CallStats, Plan, PlanSource, assemble_plan, densify

__all__ = ["grid_plan", "guide_plan"]

#: Offset of the four probe points around a raster node, in raster steps: a node is kept
#: free only if they are too, so the exact chord check does not fail on a node that sits on
#: the edge of a blocked cell.
_GUIDE_PROBE = 0.3
#: Nodes ahead tried per greedy shortcut of the grid path (longest first): 24 cells is a few
#: metres at 0.1-0.2 m cells, enough to straighten the staircase of cell centres.
_SHORTCUT_REACH = 24


def _edge_cost(path: TaughtPath, f: fld.Field, a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    from pivot_nav.planning._kernels import edge_cost

    return float(edge_cost(path.array, f.blocked, f.cost, f.prm, a[0], a[1], b[0], b[1]))


def guide_plan(
    path: TaughtPath, problem: fld.Problem, robot_pq: NDArray[np.float64], stats: CallStats
) -> Plan | None:
    """The raster guide path from ``robot_pq`` to the window end, if every edge checks out exactly."""
    from pivot_nav.planning._raster_kernels import dijkstra_raster

    r0 = problem.raster
    f = problem.field
    h = _GUIDE_PROBE * (r0.pp[1] - r0.pp[0])
    free = r0.free.copy()
    xy = r0.xy.reshape(-1, 2)
    for dx, dy in ((h, h), (h, -h), (-h, h), (-h, -h)):
        free &= ~f.blocked_at(xy + np.array([dx, dy])).reshape(free.shape)
    a0, b0 = r0.start
    free[a0, b0] = True
    dist = dijkstra_raster(free, r0.weight, float(r0.pp[1] - r0.pp[0]), float(r0.qq[1] - r0.qq[0]), a0, b0)
    if not np.isfinite(dist[-1]).any():
        return None
    r = replace(r0, free=free, dist=dist)
    nodes = fld.guide_nodes(r, (len(r.pp) - 1, int(np.argmin(dist[-1]))))[::-1]
    pq = np.stack([r.pp[nodes[:, 0]], r.qq[nodes[:, 1]]], axis=1)
    pq[0] = robot_pq
    total = 0.0
    for a, b in itertools.pairwise(pq):
        c = _edge_cost(path, f, a, b)
        stats.evals += 1
        if not math.isfinite(c):
            return None
        total += c
    stats.mark_first()
    pq_d, xy_d = densify(path, f.prm, pq)
    return assemble_plan(path, pq_d, xy_d, cost=total, stats=stats, source=PlanSource.GUIDE)


def grid_plan(
    path: TaughtPath, problem: fld.Problem, robot_pq: NDArray[np.float64], *, beta: float, stats: CallStats
) -> Plan | None:
    """A path through the centres of the robot's free grid component (the cells the
    connectivity test found connected), weighted by ``1 + beta c``, shortcut greedily, every
    edge checked exactly."""
    from pivot_nav.planning._raster_kernels import dijkstra_raster

    r = problem.raster
    g = r.grid
    if g is None or not g.end_reachable:
        return None
    f = problem.field
    cm = f.costmap
    comp = g.label == g.robot_label
    h, w = comp.shape
    H, W = f.cost.shape
    rows, cols = np.arange(h) + g.i0, np.arange(w) + g.j0
    inside = ((rows >= 0) & (rows < H))[:, None] & ((cols >= 0) & (cols < W))[None, :]
    local = f.cost[np.ix_(np.clip(rows, 0, H - 1), np.clip(cols, 0, W - 1))]
    c_loc = np.where(inside, local, f.prm[4])
    res = cm.resolution
    dist = dijkstra_raster(comp, 1.0 + beta * c_loc.astype(np.float64), res, res, g.robot[0], g.robot[1])
    ends = g.node_cells[-1][g.reach_nodes[-1]]
    d_end = dist[ends[:, 0], ends[:, 1]]
    if not np.isfinite(d_end).any():
        return None
    k = int(np.argmin(d_end))
    cells = fld.descend(dist, g.robot, (int(ends[k, 0]), int(ends[k, 1])))[::-1]
    x0, y0 = cm.origin
    centres = np.stack([x0 + (cells[:, 1] + g.j0 + 0.5) * res, y0 + (cells[:, 0] + g.i0 + 0.5) * res], axis=1)
    p_r = float(robot_pq[0])
    pq = path.to_pq(centres, p_hint=p_r, window=problem.p_hi - p_r + 2.0)
    pq[0] = robot_pq
    last = np.nonzero(g.reach_nodes[-1] & (g.node_cells[-1] == ends[k]).all(axis=1))[0]
    if len(last):
        pq = np.concatenate([pq, [[r.pp[-1], r.qq[int(last[0])]]]])
    keep, total = [0], 0.0
    a = 0
    while a < len(pq) - 1:
        for b in range(min(a + _SHORTCUT_REACH, len(pq) - 1), a, -1):
            c = _edge_cost(path, f, pq[a], pq[b])
            stats.evals += 1
            if math.isfinite(c):
                break
        else:
            return None
        keep.append(b)
        total += c
        a = b
    stats.mark_first()
    pq_d, xy_d = densify(path, f.prm, pq[keep])
    return assemble_plan(path, pq_d, xy_d, cost=total, stats=stats, source=PlanSource.GRID)
