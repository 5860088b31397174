"""numba kernels on the (p, q) corridor raster: Dijkstra from the robot and steepest descent.

They replace a tuple-``heapq`` Dijkstra and a Python descent loop and return the same answer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["descend", "dijkstra_raster"]


@njit(cache=True)
def dijkstra_raster(
    free: np.ndarray, weight: np.ndarray, step_p: float, step_q: float, si: int, sj: int
) -> np.ndarray:
    """8-connected Dijkstra (no corner cutting) on a (p, q) raster from (si, sj); returns distances.

    ``weight`` is the per-node cost density (> 0); an edge costs its length times the mean
    weight of its two nodes. Unreachable or blocked nodes keep ``inf``.

    A bucket queue (Dial) of bucket width ``delta`` = the cheapest possible edge: a node
    relaxed from bucket k lands in bucket k + 1 or later, so no order is needed inside a
    bucket; a node improved after its expansion is queued again. Each node sits in at most
    one bucket (doubly linked lists), so memory is O(nodes). The distances are the fixpoint
    ``dist[v] = min_u dist[u] + c(u, v)``, the same as a binary-heap Dijkstra's.
    """
    n_p, n_q = free.shape
    dist = np.full((n_p, n_q), np.inf)
    if not free[si, sj]:
        return dist
    w_min = np.inf
    w_max = 0.0
    for i in range(n_p):
        for j in range(n_q):
            if free[i, j]:
                w_min = min(w_min, weight[i, j])
                w_max = max(w_max, weight[i, j])
    diag = math.hypot(step_p, step_q)
    delta = max(min(step_p, step_q) * w_min, 1e-12)
    n_buckets = int(diag * w_max / delta) + 2  # a relaxation never wraps past the current bucket
    head = np.full(n_buckets, -1, np.int64)
    n = n_p * n_q
    nxt = np.full(n, -1, np.int64)
    prv = np.full(n, -1, np.int64)
    slot_of = np.full(n, -1, np.int64)
    src = si * n_q + sj
    head[0] = src
    slot_of[src] = 0
    dist[si, sj] = 0.0
    queued = 1
    cur = 0
    while queued > 0:
        slot = cur % n_buckets
        u = head[slot]
        if u < 0:
            cur += 1
            continue
        head[slot] = nxt[u]
        if nxt[u] >= 0:
            prv[nxt[u]] = -1
        slot_of[u] = -1
        queued -= 1
        i = u // n_q
        j = u - i * n_q
        d = dist[i, j]
        wu = weight[i, j]
        for di in range(-1, 2):
            ni = i + di
            if ni < 0 or ni >= n_p:
                continue
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                nj = j + dj
                if nj < 0 or nj >= n_q or not free[ni, nj]:
                    continue
                if di != 0 and dj != 0:
                    # No corner cutting: a diagonal step needs both orthogonal neighbours free,
                    # as the exact chord check refuses a path through a blocked cell's corner.
                    if not (free[ni, j] and free[i, nj]):
                        continue
                    length = diag
                elif di != 0:
                    length = step_p
                else:
                    length = step_q
                nd = d + length * 0.5 * (wu + weight[ni, nj])
                if nd < dist[ni, nj]:
                    dist[ni, nj] = nd
                    v = ni * n_q + nj
                    if slot_of[v] >= 0:  # unlink from its old bucket
                        if prv[v] >= 0:
                            nxt[prv[v]] = nxt[v]
                        else:
                            head[slot_of[v]] = nxt[v]
                        if nxt[v] >= 0:
                            prv[nxt[v]] = prv[v]
                    else:
                        queued += 1
                    b = max(int(nd / delta), cur) % n_buckets
                    prv[v] = -1
                    nxt[v] = head[b]
                    if head[b] >= 0:
                        prv[head[b]] = v
                    head[b] = v
                    slot_of[v] = b
    return dist


@njit(cache=True)
def descend(dist: np.ndarray, si: int, sj: int, ei: int, ej: int) -> np.ndarray:
    """Steepest descent (8-neighbours, first strict minimum in scan order) on a distance field
    from (ei, ej) back to (si, sj), or to where it cannot descend; rows (i, j)."""
    n_p, n_q = dist.shape
    out = np.empty((n_p * n_q + 1, 2), np.int64)
    a = ei
    b = ej
    out[0, 0] = a
    out[0, 1] = b
    k = 1
    for _ in range(n_p * n_q):
        if a == si and b == sj:
            break
        best = dist[a, b]
        ba = a
        bb = b
        for da in range(-1, 2):
            for db in range(-1, 2):
                aa = a + da
                bb2 = b + db
                if 0 <= aa < n_p and 0 <= bb2 < n_q and dist[aa, bb2] < best:
                    best = dist[aa, bb2]
                    ba = aa
                    bb = bb2
        if ba == a and bb == b:
            break
        a = ba
        b = bb
        out[k, 0] = a
        out[k, 1] = b
        k += 1
    return out[:k].copy()
