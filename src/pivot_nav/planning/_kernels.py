"""numba kernels of the planner: curvilinear mapping and exact edge-cost integration.

Array layouts shared by every kernel:

* ``path`` (K, 6) float64 rows ``(p, x, y, heading, q_lim_left, q_lim_right)``: the dense
  taught path; between rows position and heading are interpolated linearly in p.
* ``blocked`` (H, W) uint8 (1 = the point robot may not enter) and ``cost`` (H, W) float32 in
  [0, 1]: the planning grid (footprint already inflated).
* ``prm`` float64 ``(origin_x, origin_y, resolution, outside_blocked, outside_cost, alpha,
  beta, edge_step)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "edge_cost",
    "edge_costs",
    "map_pq",
    "map_pq_one",
    "pq_from_xy",
    "sample_edge",
    "warm_up",
]


@njit(cache=True, inline="always")
def _segment(path: np.ndarray, p: float, k: int) -> int:
    n = path.shape[0]
    if k < 0:
        k = 0
    if k > n - 2:
        k = n - 2
    while k > 0 and p < path[k, 0]:
        k -= 1
    while k < n - 2 and p >= path[k + 1, 0]:
        k += 1
    return k


@njit(cache=True)
def map_pq_one(path: np.ndarray, p: float, q: float, k: int) -> tuple[float, float, float, int]:
    """(x, y, heading, segment) of one curvilinear point; ``k`` is a segment hint."""
    k = _segment(path, p, k)
    p0 = path[k, 0]
    p1 = path[k + 1, 0]
    t = (p - p0) / (p1 - p0)
    tc = min(max(t, 0.0), 1.0)
    rx = path[k, 1] + t * (path[k + 1, 1] - path[k, 1])
    ry = path[k, 2] + t * (path[k + 1, 2] - path[k, 2])
    th = path[k, 3] + tc * (path[k + 1, 3] - path[k, 3])
    ll = path[k, 4] + tc * (path[k + 1, 4] - path[k, 4])
    lr = path[k, 5] + tc * (path[k + 1, 5] - path[k, 5])
    qq = min(max(q, -lr), ll)
    return rx - qq * math.sin(th), ry + qq * math.cos(th), th, k


@njit(cache=True)
def map_pq(path: np.ndarray, pq: np.ndarray) -> np.ndarray:
    """(N, 2) curvilinear points -> (N, 3) rows (x, y, path heading)."""
    n = pq.shape[0]
    out = np.empty((n, 3))
    k = 0
    for i in range(n):
        x, y, th, k = map_pq_one(path, pq[i, 0], pq[i, 1], k)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = th
    return out


@njit(cache=True)
def pq_from_xy(path: np.ndarray, xy: np.ndarray, k_lo: int, k_hi: int) -> np.ndarray:
    """(N, 2) world points -> (N, 3) rows (p, q, residual) searching segments [k_lo, k_hi).

    The nearest chord of the dense path gives a start; Newton steps on
    ``(X - r(p)) . t(p) = 0`` then make the result the exact inverse of :func:`map_pq` (the
    residual is the distance between the point and the forward map of the answer).
    """
    n = xy.shape[0]
    out = np.empty((n, 3))
    kmax = path.shape[0] - 2
    k_lo = max(0, min(k_lo, kmax))
    k_hi = max(k_lo + 1, min(k_hi, kmax + 1))
    for i in range(n):
        X = xy[i, 0]
        Y = xy[i, 1]
        best = 1e300
        bk = k_lo
        bt = 0.0
        for k in range(k_lo, k_hi):
            ax = path[k, 1]
            ay = path[k, 2]
            dx = path[k + 1, 1] - ax
            dy = path[k + 1, 2] - ay
            L2 = dx * dx + dy * dy
            t = ((X - ax) * dx + (Y - ay) * dy) / L2
            if k > 0 and t < 0.0:
                t = 0.0
            if k < kmax and t > 1.0:
                t = 1.0
            ex = ax + t * dx - X
            ey = ay + t * dy - Y
            d = ex * ex + ey * ey
            if d < best:
                best = d
                bk = k
                bt = t
        p = path[bk, 0] + bt * (path[bk + 1, 0] - path[bk, 0])
        k = bk
        q = 0.0
        for _ in range(30):
            k = _segment(path, p, k)
            p0 = path[k, 0]
            p1 = path[k + 1, 0]
            dp = p1 - p0
            t = (p - p0) / dp
            tc = min(max(t, 0.0), 1.0)
            rx = path[k, 1] + t * (path[k + 1, 1] - path[k, 1])
            ry = path[k, 2] + t * (path[k + 1, 2] - path[k, 2])
            th = path[k, 3] + tc * (path[k + 1, 3] - path[k, 3])
            dth = (path[k + 1, 3] - path[k, 3]) / dp if (t >= 0.0 and t <= 1.0) else 0.0
            drx = (path[k + 1, 1] - path[k, 1]) / dp
            dry = (path[k + 1, 2] - path[k, 2]) / dp
            c = math.cos(th)
            s = math.sin(th)
            ex = X - rx
            ey = Y - ry
            f = ex * c + ey * s
            q = -ex * s + ey * c
            fp = -(drx * c + dry * s) + q * dth
            if fp > -1e-3:
                fp = -1e-3
            step = f / fp
            if step > 0.5:
                step = 0.5
            elif step < -0.5:
                step = -0.5
            p -= step
            if abs(step) < 1e-10:
                break
        x, y, _th, _k = map_pq_one(path, p, q, k)
        out[i, 0] = p
        out[i, 1] = q
        out[i, 2] = math.hypot(x - X, y - Y)
    return out


@njit(cache=True, inline="always")
def _cell(blocked: np.ndarray, cost: np.ndarray, prm: np.ndarray, i: int, j: int) -> tuple[bool, float]:
    if i < 0 or j < 0 or i >= blocked.shape[0] or j >= blocked.shape[1]:
        return prm[3] > 0.5, prm[4]
    return blocked[i, j] != 0, cost[i, j]


@njit(cache=True)
def _chord(
    blocked: np.ndarray,
    cost: np.ndarray,
    prm: np.ndarray,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    qa: float,
    qb: float,
) -> float:
    """Cost of the straight chord (x0,y0)->(x1,y1), q linear qa->qb; inf if it enters a blocked cell.

    Walks every grid cell the chord passes (Amanatides-Woo) and integrates exactly per cell.
    """
    ox = prm[0]
    oy = prm[1]
    res = prm[2]
    alpha = prm[5]
    beta = prm[6]
    dx = x1 - x0
    dy = y1 - y0
    L = math.hypot(dx, dy)
    j = math.floor((x0 - ox) / res)
    i = math.floor((y0 - oy) / res)
    if L <= 0.0:
        b, _c = _cell(blocked, cost, prm, i, j)
        return math.inf if b else 0.0
    if dx > 0:
        sj = 1
        tmx = ((j + 1) * res + ox - x0) / dx
        tdx = res / dx
    elif dx < 0:
        sj = -1
        tmx = (j * res + ox - x0) / dx
        tdx = -res / dx
    else:
        sj = 0
        tmx = math.inf
        tdx = math.inf
    if dy > 0:
        si = 1
        tmy = ((i + 1) * res + oy - y0) / dy
        tdy = res / dy
    elif dy < 0:
        si = -1
        tmy = (i * res + oy - y0) / dy
        tdy = -res / dy
    else:
        si = 0
        tmy = math.inf
        tdy = math.inf
    t = 0.0
    total = 0.0
    dq = qb - qa
    while True:
        tn = min(tmx, tmy, 1.0)
        b, c = _cell(blocked, cost, prm, i, j)
        if b:
            return math.inf
        qm = qa + 0.5 * (t + tn) * dq
        total += (tn - t) * L * (1.0 + alpha * qm * qm + beta * c)
        if tn >= 1.0:
            break
        if tmx < tmy:
            j += sj
            t = tmx
            tmx += tdx
        else:
            i += si
            t = tmy
            tmy += tdy
    return float(total)


@njit(cache=True)
def edge_cost(
    path: np.ndarray,
    blocked: np.ndarray,
    cost: np.ndarray,
    prm: np.ndarray,
    p0: float,
    q0: float,
    p1: float,
    q1: float,
) -> float:
    """Cost of the (p,q)-straight edge, mapped to x,y as chords of at most ``edge_step``."""
    n = math.ceil(math.hypot(p1 - p0, q1 - q0) / prm[7])
    if n < 1:
        n = 1
    x, y, _th, k = map_pq_one(path, p0, q0, 0)
    total = 0.0
    qa = q0
    for s in range(1, n + 1):
        f = s / n
        qb = q0 + f * (q1 - q0)
        xn, yn, _th, k = map_pq_one(path, p0 + f * (p1 - p0), qb, k)
        c = _chord(blocked, cost, prm, x, y, xn, yn, qa, qb)
        if c == math.inf:
            return math.inf
        total += c
        x = xn
        y = yn
        qa = qb
    return total


@njit(cache=True)
def edge_costs(
    path: np.ndarray, blocked: np.ndarray, cost: np.ndarray, prm: np.ndarray, edges: np.ndarray
) -> np.ndarray:
    """Costs of many edges, rows (p0, q0, p1, q1)."""
    out = np.empty(edges.shape[0])
    for e in range(edges.shape[0]):
        out[e] = edge_cost(path, blocked, cost, prm, edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3])
    return out


@njit(cache=True)
def sample_edge(path: np.ndarray, prm: np.ndarray, p0: float, q0: float, p1: float, q1: float) -> np.ndarray:
    """The chord vertices of an edge exactly as :func:`edge_cost` checks them: rows (p, q, x, y)."""
    n = math.ceil(math.hypot(p1 - p0, q1 - q0) / prm[7])
    if n < 1:
        n = 1
    out = np.empty((n + 1, 4))
    k = 0
    for s in range(n + 1):
        f = s / n
        p = p0 + f * (p1 - p0)
        q = q0 + f * (q1 - q0)
        x, y, _th, k = map_pq_one(path, p, q, k)
        out[s, 0] = p
        out[s, 1] = q
        out[s, 2] = x
        out[s, 3] = y
    return out


def warm_up(path: np.ndarray) -> None:
    """Load (or compile) every kernel of the planner now, so the first plan's budget is not
    spent on it (each call matches the argument types the planner uses)."""
    from pivot_nav.planning import _grid_kernels as g
    from pivot_nav.planning import _raster_kernels as rk
    from pivot_nav.planning import _search_kernels as sk

    blocked = np.zeros((2, 2), np.uint8)
    cost = np.zeros((2, 2), np.float32)
    prm = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    z = np.zeros(2)
    edge_cost(path, blocked, cost, prm, 0.0, 0.0, 0.1, 0.0)
    edge_costs(path, blocked, cost, prm, np.zeros((1, 4)))
    sample_edge(path, prm, 0.0, 0.0, 0.1, 0.0)
    map_pq(path, np.zeros((1, 2)))
    pq_from_xy(path, np.zeros((1, 2)), 0, 1)
    rk.dijkstra_raster(np.ones((2, 2), np.bool_), np.ones((2, 2)), 0.1, 0.1, 0, 0)
    g.dilate_rows(np.ones((2, 2), np.bool_), np.array([0, 1, 0]))
    rk.descend(np.zeros((2, 2)), 0, 0, 1, 1)
    g.neighbour_csr(np.zeros((2, 2)), np.array([0, 1]), 2, 1.0)
    g.sample_corridor(path, z, z, blocked, cost, prm)
    g.robot_component(blocked, False, np.zeros((1, 2), np.int64), 0, 0)
    flags = np.zeros((2, 2), np.bool_)
    g.planning_grid(flags, flags, cost, False, 0.5, np.array([0, 1, 0]), np.zeros(0, np.int64), 0.5)
    sk.node_bounds(np.zeros((1, 2)), np.zeros(1), np.zeros((1, 2)), np.zeros(1), 0.0, 0.0, 0.0, 0.0, True)
    sk.order_estimate(np.zeros((1, 2)), np.zeros(1), 0.0, 1.0, 0.0, 1.0, np.zeros((2, 2)))
    sk.expand_vertex(
        0, np.array([1]), np.array([2, 1], np.int8), np.zeros((2, 2)), np.zeros((2, 2)),
        z, z, z, z, np.array([-1, -1]), True, 1.0, 0.0,
    )  # fmt: skip
    i1 = np.zeros(2, np.int64)
    sk.search_edges(
        1, path, blocked, cost, prm, 2, np.array([2, 1], np.int8), np.zeros((2, 2)), np.zeros((2, 2)),
        z, z, z, z, np.array([-1, -1]), z, np.zeros(2, np.bool_), np.zeros(3, np.int64), i1,
        z, np.zeros((2, 1), np.int64), z, np.zeros((2, 4), np.int64), z, i1, np.zeros((2, 2), np.int64),
        np.zeros(4, np.int64),
        np.array([np.inf]), 1, 0.0,
    )  # fmt: skip
