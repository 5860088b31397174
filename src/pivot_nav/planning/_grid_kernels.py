"""numba kernels on grids and point sets: footprint dilation, raster Dijkstra, descent, neighbours.

Each replaces a scipy/heapq/Python routine that dominated a planning call's set-up time
(``ndimage.binary_dilation`` with a disk, a tuple ``heapq`` Dijkstra, a Python descent loop,
``cKDTree.query_pairs``) and returns the same answer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pivot_nav.planning._kernels import map_pq_one

__all__ = ["descend", "dijkstra_raster", "dilate_rows", "neighbour_csr", "sample_corridor"]


@njit(cache=True)
def sample_corridor(
    path: np.ndarray, pp: np.ndarray, qq: np.ndarray, blocked: np.ndarray, cost: np.ndarray, prm: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The (p, q) lattice ``pp x qq`` looked up on the planning grid in one pass.

    Returns ``xy`` (n_p, n_q, 2) images, ``free`` (n_p, n_q) not blocked, ``weight`` (n_p, n_q)
    cost density ``1 + alpha q^2 + beta c`` and ``cells`` (n_p, n_q, 2) grid cell (i, j) of
    each node (outside the grid: the unknown policy of ``prm``).
    """
    n_p = pp.shape[0]
    n_q = qq.shape[0]
    h, w = blocked.shape
    ox = prm[0]
    oy = prm[1]
    res = prm[2]
    alpha = prm[5]
    beta = prm[6]
    xy = np.empty((n_p, n_q, 2))
    free = np.empty((n_p, n_q), np.bool_)
    weight = np.empty((n_p, n_q))
    cells = np.empty((n_p, n_q, 2), np.int64)
    k = 0
    for a in range(n_p):
        for b in range(n_q):
            q = qq[b]
            x, y, _th, k = map_pq_one(path, pp[a], q, k)
            j = math.floor((x - ox) / res)
            i = math.floor((y - oy) / res)
            if 0 <= i < h and 0 <= j < w:
                bad = blocked[i, j] != 0
                c = float(cost[i, j])
            else:
                bad = prm[3] > 0.5
                c = prm[4]
            xy[a, b, 0] = x
            xy[a, b, 1] = y
            free[a, b] = not bad
            weight[a, b] = 1.0 + alpha * (q * q) + beta * c
            cells[a, b, 0] = i
            cells[a, b, 1] = j
    return xy, free, weight, cells


@njit(cache=True)
def dilate_rows(mask: np.ndarray, half_widths: np.ndarray) -> np.ndarray:
    """Dilation of a boolean (H, W) grid by a row-convex structure (a disk).

    ``half_widths`` (2r+1,) int: row offset ``dy = k - r`` of the structure covers the columns
    ``|dx| <= half_widths[k]`` (-1 = none). Outside the grid counts as False, as in
    ``scipy.ndimage.binary_dilation``. Cost O(H W (2r+1)) whatever the density.
    """
    h, w = mask.shape
    big = 1 << 40
    # Column distance to the nearest True cell in the same row (big when the row has none).
    near = np.full((h, w), big, np.int64)
    for i in range(h):
        last = -big
        for j in range(w):
            if mask[i, j]:
                last = j
            near[i, j] = j - last
        last = 2 * big
        for j in range(w - 1, -1, -1):
            if mask[i, j]:
                last = j
            if last - j < near[i, j]:
                near[i, j] = last - j
    r = (half_widths.shape[0] - 1) // 2
    out = np.zeros((h, w), np.bool_)
    for i in range(h):
        for k in range(half_widths.shape[0]):
            hw = half_widths[k]
            ii = i + k - r
            if hw < 0 or ii < 0 or ii >= h:
                continue
            for j in range(w):
                if not out[i, j] and near[ii, j] <= hw:
                    out[i, j] = True
    return out


@njit(cache=True, inline="always")
def _push(keys: np.ndarray, vals: np.ndarray, size: int, key: float, val: int) -> int:
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        vals[i] = vals[parent]
        i = parent
    keys[i] = key
    vals[i] = val
    return size + 1


@njit(cache=True, inline="always")
def _pop(keys: np.ndarray, vals: np.ndarray, size: int) -> int:
    """Remove the root (read it before calling); returns the new size."""
    size -= 1
    key = keys[size]
    val = vals[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and keys[c + 1] < keys[c]:
            c += 1
        if keys[c] >= key:
            break
        keys[i] = keys[c]
        vals[i] = vals[c]
        i = c
    keys[i] = key
    vals[i] = val
    return size


@njit(cache=True)
def dijkstra_raster(
    free: np.ndarray, weight: np.ndarray, step_p: float, step_q: float, si: int, sj: int
) -> np.ndarray:
    """8-connected Dijkstra (no corner cutting) on a (p, q) raster from (si, sj); returns distances.

    ``weight`` is the per-node cost density; an edge costs its length times the mean weight
    of its two nodes. Unreachable or blocked nodes keep ``inf``.
    """
    n_p, n_q = free.shape
    dist = np.full((n_p, n_q), np.inf)
    if not free[si, sj]:
        return dist
    dist[si, sj] = 0.0
    cap = 8 * n_p * n_q + 1
    keys = np.empty(cap)
    vals = np.empty(cap, np.int64)
    size = _push(keys, vals, 0, 0.0, si * n_q + sj)
    diag = math.hypot(step_p, step_q)
    while size > 0:
        d = keys[0]
        node = vals[0]
        size = _pop(keys, vals, size)
        i = node // n_q
        j = node - i * n_q
        if d > dist[i, j]:
            continue
        for di in range(-1, 2):
            for dj in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                ni = i + di
                nj = j + dj
                if ni < 0 or nj < 0 or ni >= n_p or nj >= n_q or not free[ni, nj]:
                    continue
                if di != 0 and dj != 0:
                    # No corner cutting: a diagonal step needs both orthogonal neighbours free,
                    # as the exact chord check refuses a path through a blocked cell's corner.
                    if not (free[i + di, j] and free[i, j + dj]):
                        continue
                    length = diag
                elif di != 0:
                    length = step_p
                else:
                    length = step_q
                nd = d + length * 0.5 * (weight[i, j] + weight[ni, nj])
                if nd < dist[ni, nj]:
                    dist[ni, nj] = nd
                    size = _push(keys, vals, size, nd, ni * n_q + nj)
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


@njit(cache=True)
def neighbour_csr(pts: np.ndarray, idx: np.ndarray, n: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Neighbours within ``radius`` (Euclidean, inclusive) among the points ``pts[idx]``.

    Returns CSR arrays over all ``n`` ids: the neighbours of id ``v`` are
    ``nbr[start[v]:start[v + 1]]`` (ids not in ``idx`` have none). A bucket grid of cell
    ``radius`` means each point looks at its 3 x 3 buckets only.
    """
    m = idx.shape[0]
    start = np.zeros(n + 1, np.int64)
    if m == 0:
        return start, np.zeros(0, np.int64)
    x0 = pts[idx[0], 0]
    y0 = pts[idx[0], 1]
    for a in range(m):
        x0 = min(x0, pts[idx[a], 0])
        y0 = min(y0, pts[idx[a], 1])
    bx = np.empty(m, np.int64)
    by = np.empty(m, np.int64)
    nx = 1
    ny = 1
    for a in range(m):
        bx[a] = int((pts[idx[a], 0] - x0) / radius)
        by[a] = int((pts[idx[a], 1] - y0) / radius)
        nx = max(nx, bx[a] + 1)
        ny = max(ny, by[a] + 1)
    # Counting sort of the points by bucket.
    bstart = np.zeros(nx * ny + 1, np.int64)
    for a in range(m):
        bstart[bx[a] * ny + by[a] + 1] += 1
    for b in range(nx * ny):
        bstart[b + 1] += bstart[b]
    fill = bstart[:-1].copy()
    members = np.empty(m, np.int64)
    for a in range(m):
        b = bx[a] * ny + by[a]
        members[fill[b]] = a
        fill[b] += 1
    r2 = radius * radius
    none = np.zeros(0, np.int64)
    counts = _pairs(pts, idx, bx, by, nx, ny, bstart, members, r2, none, none, False)
    for a in range(m):
        start[idx[a] + 1] = counts[a]
    for v in range(n):
        start[v + 1] += start[v]
    nbr = np.empty(start[n], np.int64)
    _pairs(pts, idx, bx, by, nx, ny, bstart, members, r2, nbr, start[:-1].copy(), True)
    return start, nbr


@njit(cache=True)
def _pairs(
    pts: np.ndarray,
    idx: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
    nx: int,
    ny: int,
    bstart: np.ndarray,
    members: np.ndarray,
    r2: float,
    nbr: np.ndarray,
    pos: np.ndarray,
    write: bool,
) -> np.ndarray:
    """Visit every ordered pair within the radius: count them per point, or (``write``) store
    each neighbour id at ``nbr[pos[id]]``."""
    m = idx.shape[0]
    counts = np.zeros(m, np.int64)
    for a in range(m):
        pa = idx[a]
        xa = pts[pa, 0]
        ya = pts[pa, 1]
        for cx in range(max(bx[a] - 1, 0), min(bx[a] + 2, nx)):
            for cy in range(max(by[a] - 1, 0), min(by[a] + 2, ny)):
                b = cx * ny + cy
                for s in range(bstart[b], bstart[b + 1]):
                    c = members[s]
                    if c == a:
                        continue
                    pc = idx[c]
                    dx = pts[pc, 0] - xa
                    dy = pts[pc, 1] - ya
                    if dx * dx + dy * dy <= r2:
                        counts[a] += 1
                        if write:
                            nbr[pos[pa]] = pc
                            pos[pa] += 1
    return counts
