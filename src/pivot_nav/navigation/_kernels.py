"""numba kernels of the navigator's region logic."""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["box_clusters"]


@njit(cache=True, inline="always")
def _root(parent: np.ndarray, k: int) -> int:
    r = k
    while parent[r] != r:
        r = parent[r]
    while parent[k] != r:  # path compression
        nxt = parent[k]
        parent[k] = r
        k = nxt
    return r


@njit(cache=True)
def box_clusters(lo: np.ndarray, hi: np.ndarray, gap_m: float) -> np.ndarray:
    """Cluster of each axis-aligned box (rows of ``lo``, ``hi``: min and max corners), where boxes
    closer than ``gap_m`` (Euclidean distance between the boxes; 0 when they overlap) are linked
    and clusters are the connected components.

    Clusters are numbered in the order of their lowest box index. Sweep and prune on x (boxes
    sorted by their left edge, each compared with those starting within its right edge plus
    the gap), union-find on the links.
    """
    n = lo.shape[0]
    parent = np.arange(n)
    order = np.argsort(lo[:, 0], kind="mergesort")
    g2 = gap_m * gap_m
    for a_pos in range(n):
        a = order[a_pos]
        reach = hi[a, 0] + gap_m
        for b_pos in range(a_pos + 1, n):
            b = order[b_pos]
            if lo[b, 0] > reach:
                break
            dx = max(0.0, lo[a, 0] - hi[b, 0], lo[b, 0] - hi[a, 0])
            dy = max(0.0, lo[a, 1] - hi[b, 1], lo[b, 1] - hi[a, 1])
            if dx * dx + dy * dy <= g2:
                ra, rb = _root(parent, a), _root(parent, b)
                if ra != rb:
                    if ra < rb:
                        parent[rb] = ra
                    else:
                        parent[ra] = rb
    out = np.empty(n, np.int64)
    ids = np.full(n, -1, np.int64)
    k = 0
    for i in range(n):
        r = _root(parent, i)
        if ids[r] < 0:
            ids[r] = k
            k += 1
        out[i] = ids[r]
    return out
