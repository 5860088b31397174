"""numba kernels of the BIT* search: vertex expansion, admissible node bounds, ordering estimate.

Node arrays are those of :class:`~pivot_nav.planning.tree.NodeTree` (state 0 dead, 1 sample,
2 vertex).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pivot_nav.planning._kernels import edge_cost

__all__ = ["expand_vertex", "node_bounds", "order_estimate", "search_edges"]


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


# ---------------------------------------------------------------------- the search loop
# Binary min-heaps in arrays (a key and id columns per entry), ordered lexicographically like
# the tuples a ``heapq`` of (key, v) and (key, v, x, expansion, position) would hold, so the
# pops come in the same order.


@njit(cache=True, inline="always")
def _less(keys: np.ndarray, ids: np.ndarray, a: int, b: int) -> bool:
    """Entry a before entry b: by key, then by the id columns in turn."""
    if keys[a] != keys[b]:
        return bool(keys[a] < keys[b])
    for k in range(ids.shape[1]):
        if ids[a, k] != ids[b, k]:
            return bool(ids[a, k] < ids[b, k])
    return False


@njit(cache=True)
def _swap(keys: np.ndarray, ids: np.ndarray, a: int, b: int) -> None:
    keys[a], keys[b] = keys[b], keys[a]
    for k in range(ids.shape[1]):
        ids[a, k], ids[b, k] = ids[b, k], ids[a, k]


@njit(cache=True)
def _sift_down(keys: np.ndarray, ids: np.ndarray, size: int, i: int) -> None:
    while True:
        a = 2 * i + 1
        if a >= size:
            break
        b = a + 1
        c = b if b < size and _less(keys, ids, b, a) else a
        if _less(keys, ids, c, i):
            _swap(keys, ids, i, c)
            i = c
        else:
            break


@njit(cache=True)
def _push(keys: np.ndarray, ids: np.ndarray, size: int, key: float, row: np.ndarray) -> int:
    """Add an entry (``row``: its id columns); returns the new size."""
    i = size
    keys[i] = key
    ids[i, :] = row
    while i > 0:
        up = (i - 1) >> 1
        if _less(keys, ids, i, up):
            _swap(keys, ids, i, up)
            i = up
        else:
            break
    return size + 1


@njit(cache=True)
def _pop(keys: np.ndarray, ids: np.ndarray, size: int) -> int:
    """Remove the top entry (read it before); returns the new size."""
    size -= 1
    keys[0] = keys[size]
    ids[0, :] = ids[size, :]
    _sift_down(keys, ids, size, 0)
    return size


@njit(cache=True)
def search_edges(
    max_pops: int,
    path: np.ndarray,
    blocked: np.ndarray,
    cost_grid: np.ndarray,
    prm: np.ndarray,
    n: int,
    state: np.ndarray,
    xy: np.ndarray,
    pq: np.ndarray,
    g: np.ndarray,
    lb_from: np.ndarray,
    lb_to: np.ndarray,
    order_to: np.ndarray,
    parent: np.ndarray,
    edge_c: np.ndarray,
    rewired: np.ndarray,
    nb_start: np.ndarray,
    nbs: np.ndarray,
    vk: np.ndarray,
    vi: np.ndarray,
    ek: np.ndarray,
    ei: np.ndarray,
    pool_k: np.ndarray,
    pool_x: np.ndarray,
    lists: np.ndarray,
    sizes: np.ndarray,
    best: np.ndarray,
    robot: int,
    alpha: float,
) -> tuple[int, int, int]:
    """The inner loop of a BIT* batch: expand vertices, pop edges, check them exactly, connect.

    State lives in the caller's arrays and persists across calls: the vertex heap
    (``vk``; ``vi`` rows (v,)), the edge heap (``ek``; ``ei`` rows (v, x, expansion, position)), the
    sorted edge lists of each expansion (``pool_k``, ``pool_x``; ``lists`` rows (start,
    length)), ``sizes`` = (vertex heap, edge heap, expansions, pool used) and ``best`` (the best
    cost, one element). Stops after ``max_pops`` edges or when both queues are empty.

    Returns (edges popped, exact edge checks, the number of exact checks made when the best cost
    first improved in this call, -1 when it did not); ``sizes`` tells whether the queues ran out.
    """
    # Children as linked lists (first child, next and previous sibling), from ``parent``.
    first = np.full(n, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    prv = np.full(n, -1, np.int64)
    for u in range(n - 1, -1, -1):
        pa = parent[u]
        if state[u] == 2 and pa >= 0:
            h = first[pa]
            nxt[u] = h
            if h >= 0:
                prv[h] = u
            first[pa] = u
    stack = np.empty(n, np.int64)
    row1 = np.empty(1, np.int64)
    row4 = np.empty(4, np.int64)
    n_v, n_e, n_lists, n_pool = sizes[0], sizes[1], sizes[2], sizes[3]
    c_best = best[0]
    pops = 0
    evals = 0
    first_evals = -1
    while pops < max_pops:
        while n_v > 0 and (n_e == 0 or vk[0] <= ek[0]):
            v = vi[0, 0]
            n_v = _pop(vk, vi, n_v)
            if not (state[v] == 2 and g[v] + lb_to[v] < c_best):
                continue
            a0, a1 = nb_start[v], nb_start[v + 1]
            if a1 <= a0:
                continue
            keys, xs = expand_vertex(
                v,
                nbs[a0:a1],
                state,
                xy,
                pq,
                g,
                lb_from,
                lb_to,
                order_to,
                parent,
                not rewired[v],
                c_best,
                alpha,
            )
            rewired[v] = True
            m = keys.shape[0]
            if m:
                pool_k[n_pool : n_pool + m] = keys
                pool_x[n_pool : n_pool + m] = xs
                lists[n_lists, 0] = n_pool
                lists[n_lists, 1] = m
                row4[0], row4[1], row4[2], row4[3] = v, xs[0], n_lists, 0
                n_e = _push(ek, ei, n_e, keys[0], row4)
                n_lists += 1
                n_pool += m
        if n_e == 0:
            break
        # Pop the best edge; the next edge of the same expansion takes its place.
        v, x, e, pos = ei[0, 0], ei[0, 1], ei[0, 2], ei[0, 3]
        if pos + 1 < lists[e, 1]:
            q = lists[e, 0] + pos + 1
            ek[0] = pool_k[q]
            ei[0, 1], ei[0, 3] = pool_x[q], pos + 1
            _sift_down(ek, ei, n_e, 0)
        else:
            n_e = _pop(ek, ei, n_e)
        pops += 1
        if state[x] == 0 or state[v] != 2:
            continue
        d = math.hypot(xy[x, 0] - xy[v, 0], xy[x, 1] - xy[v, 1])
        gv = g[v]
        if gv + d >= g[x] or gv + d + lb_to[x] >= c_best:
            continue
        c = edge_cost(path, blocked, cost_grid, prm, pq[v, 0], pq[v, 1], pq[x, 0], pq[x, 1])
        evals += 1
        if c == np.inf or lb_from[v] + c + lb_to[x] >= c_best or gv + c >= g[x]:
            continue
        # Connect x below v: a vertex is rewired (its descendants' costs follow), a sample joins.
        if state[x] == 2:
            # Never below one of its own descendants: costs kept from an earlier map (a tree
            # reused after the costmap changed) can make a descendant look cheaper, and the
            # rewiring would close a cycle.
            a, steps = v, 0
            while a >= 0 and a != x and steps <= parent.shape[0]:
                a = parent[a]
                steps += 1
            if a == x or steps > parent.shape[0]:
                continue
            old = parent[x]
            if old >= 0:
                if prv[x] >= 0:
                    nxt[prv[x]] = nxt[x]
                else:
                    first[old] = nxt[x]
                if nxt[x] >= 0:
                    prv[nxt[x]] = prv[x]
            parent[x] = v
            edge_c[x] = c
            h = first[v]
            nxt[x], prv[x] = h, -1
            if h >= 0:
                prv[h] = x
            first[v] = x
            stack[0] = x
            top = 1
            while top > 0:
                top -= 1
                u = stack[top]
                g[u] = g[parent[u]] + edge_c[u]
                ch = first[u]
                while ch >= 0:
                    stack[top] = ch
                    top += 1
                    ch = nxt[ch]
        else:
            state[x] = 2
            parent[x] = v
            edge_c[x] = c
            g[x] = gv + c
            h = first[v]
            nxt[x], prv[x] = h, -1
            if h >= 0:
                prv[h] = x
            first[v] = x
            rewired[x] = False
            row1[0] = x
            n_v = _push(vk, vi, n_v, g[x] + order_to[x], row1)
        if state[robot] == 2 and g[robot] < c_best:
            c_best = g[robot]
            if first_evals < 0:
                first_evals = evals
    sizes[0], sizes[1], sizes[2], sizes[3] = n_v, n_e, n_lists, n_pool
    best[0] = c_best
    return pops, evals, first_evals
