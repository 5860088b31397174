"""numba kernels of the BIT* search: vertex expansion, admissible node bounds, ordering estimate.

Node arrays are those of :class:`~pivot_nav.planning.tree.NodeTree` (state 0 dead, 1 sample,
2 vertex).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["expand_vertex", "node_bounds", "order_estimate"]


@njit(cache=True)
def expand_vertex(
    v: int,
    nb: np.ndarray,
    state: np.ndarray,
    xy: np.ndarray,
    pq: np.ndarray,
    cost_from_root: np.ndarray,
    lb_from_root: np.ndarray,
    lb_to_robot: np.ndarray,
    order_to_robot: np.ndarray,
    parent: np.ndarray,
    rewire: bool,
    c_best: float,
    alpha: float,
) -> tuple[np.ndarray, np.ndarray]:
    """BIT* vertex expansion: the (key, neighbour) pairs worth queueing from vertex ``v``,
    sorted by key then neighbour.

    Samples qualify when the admissible estimate through them beats ``c_best``; with
    ``rewire`` also tree vertices that ``v`` could reach more cheaply. Keys order by
    g(v) + length * mean(1 + alpha q^2) + ordering heuristic.
    """
    m = nb.shape[0]
    keys = np.empty(m)
    out = np.empty(m, np.int64)
    k = 0
    gv = cost_from_root[v]
    ghv = lb_from_root[v]
    qa = pq[v, 1]
    pv = parent[v]
    for a in range(m):
        x = nb[a]
        st = state[x]
        if st == 0 or x == v:
            continue
        d = math.hypot(xy[x, 0] - xy[v, 0], xy[x, 1] - xy[v, 1])
        if ghv + d + lb_to_robot[x] >= c_best:
            continue
        if st == 2 and (not rewire or parent[x] == v or x == pv or gv + d >= cost_from_root[x]):
            continue
        qb = pq[x, 1]
        keys[k] = gv + d * (1.0 + alpha * (qa * qa + qa * qb + qb * qb) / 3.0) + order_to_robot[x]
        out[k] = x
        k += 1
    keys = keys[:k]
    out = out[:k]
    # Sorted by (key, neighbour), the order a heap of (key, v, x) tuples pops them in.
    order = np.argsort(out, kind="mergesort")
    order = order[np.argsort(keys[order], kind="mergesort")]
    return keys[order], out[order]


@njit(cache=True)
def node_bounds(
    xy: np.ndarray,
    q: np.ndarray,
    root_xy: np.ndarray,
    root_q: np.ndarray,
    robot_x: float,
    robot_y: float,
    robot_q: float,
    alpha: float,
    with_roots: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Admissible bounds of nodes (N,): cost from the nearest root and cost to the robot.

    Each is the Euclidean distance of the x,y images plus the lateral bound
    ``alpha |qb^3 - qa^3| / 3`` (ds >= |dq|); the first is inf when not ``with_roots``.
    """
    n = xy.shape[0]
    from_root = np.full(n, np.inf)
    to_robot = np.empty(n)
    rq3 = math.pow(robot_q, 3.0)
    m = root_xy.shape[0]
    root_q3 = np.empty(m)
    for r in range(m):
        root_q3[r] = math.pow(root_q[r], 3.0)
    for i in range(n):
        x = xy[i, 0]
        y = xy[i, 1]
        q3 = math.pow(q[i], 3.0)
        to_robot[i] = math.hypot(x - robot_x, y - robot_y) + alpha * abs(rq3 - q3) / 3.0
        if with_roots:
            best = np.inf
            for r in range(m):
                d = math.hypot(x - root_xy[r, 0], y - root_xy[r, 1]) + alpha * abs(root_q3[r] - q3) / 3.0
                if d < best:
                    best = d
            from_root[i] = best
    return from_root, to_robot


@njit(cache=True)
def order_estimate(
    pq: np.ndarray, lower: np.ndarray, pp0: float, dp: float, qq0: float, dq: float, dist: np.ndarray
) -> np.ndarray:
    """Ordering estimate of the cost to the robot: the least raster Dijkstra distance of the 4
    raster nodes around each point, never below its admissible ``lower`` bound (inf: ``lower``)."""
    n = pq.shape[0]
    n_p, n_q = dist.shape
    out = np.empty(n)
    for i in range(n):
        a = (pq[i, 0] - pp0) / dp
        b = (pq[i, 1] - qq0) / dq
        best = np.inf
        for ia in (math.floor(a), math.ceil(a)):
            ia = min(max(ia, 0), n_p - 1)
            for ib in (math.floor(b), math.ceil(b)):
                ib = min(max(ib, 0), n_q - 1)
                if dist[ia, ib] < best:
                    best = dist[ia, ib]
        out[i] = max(best, lower[i]) if math.isfinite(best) else lower[i]
    return out
