"""numba kernels on the planning grid and point sets: the inflated grid, the corridor lookup,
the robot's free component, neighbour lists.

Each replaces numpy/scipy steps that dominated a planning call's set-up time (``ndimage``
dilation and labelling, ``cKDTree.query_pairs``, per-array lookups) and returns the same answer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pivot_nav.planning._kernels import map_pq_one

__all__ = [
    "dilate_rows",
    "neighbour_csr",
    "planning_grid",
    "robot_component",
    "sample_corridor",
]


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
    # Column distance to the nearest True cell in the same row (rows without one are skipped).
    near = np.full((h, w), big, np.int64)
    has = np.zeros(h, np.bool_)
    for i in range(h):
        last = -big
        for j in range(w):
            if mask[i, j]:
                last = j
                has[i] = True
            near[i, j] = j - last
        if not has[i]:
            continue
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
            if hw < 0 or ii < 0 or ii >= h or not has[ii]:
                continue
            for j in range(w):
                if near[ii, j] <= hw:
                    out[i, j] = True
    return out


@njit(cache=True)
def planning_grid(
    lethal: np.ndarray,
    unknown: np.ndarray,
    cost: np.ndarray,
    unknown_is_lethal: bool,
    unknown_cost: float,
    inflate_widths: np.ndarray,
    ring_widths: np.ndarray,
    ring_cost: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The planning grid of a costmap in one pass: ``(raw, blocked, cost)``.

    ``raw`` (H, W) bool: lethal cells (and unknown ones when ``unknown_is_lethal``);
    ``blocked`` (H, W) uint8: ``raw`` dilated by the ``inflate_widths`` disk (see
    :func:`dilate_rows`; empty = no dilation); ``cost`` (H, W) float32: the costmap cost, NaN
    and unknown (not raw) cells at ``unknown_cost``, clipped to [0, 1], and at least
    ``ring_cost`` within the ``ring_widths`` disk of a raw cell (empty = no ring).
    """
    h, w = lethal.shape
    uc = np.float32(unknown_cost)
    raw = np.empty((h, w), np.bool_)
    out = np.empty((h, w), np.float32)
    for i in range(h):
        for j in range(w):
            r = lethal[i, j] or (unknown_is_lethal and unknown[i, j])
            raw[i, j] = r
            c = cost[i, j]
            if math.isnan(c) or (unknown[i, j] and not r):
                c = uc
            out[i, j] = min(max(c, np.float32(0.0)), np.float32(1.0))
    grown = dilate_rows(raw, inflate_widths) if inflate_widths.shape[0] else raw.copy()
    blocked = np.empty((h, w), np.uint8)
    for i in range(h):
        for j in range(w):
            blocked[i, j] = 1 if grown[i, j] else 0
    if ring_widths.shape[0]:
        near = dilate_rows(raw, ring_widths)
        rc = np.float32(ring_cost)
        for i in range(h):
            for j in range(w):
                if near[i, j] and out[i, j] < rc:
                    out[i, j] = rc
    return raw, blocked, out


@njit(cache=True)
def neighbour_csr(pts: np.ndarray, idx: np.ndarray, n: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Neighbours within ``radius`` (Euclidean, inclusive) among the points ``pts[idx]``.

    Returns CSR arrays over all ``n`` ids: the neighbours of id ``v`` are
    ``nbr[start[v]:start[v + 1]]`` (ids not in ``idx`` have none). Points are sorted into a
    bucket grid of cell ``radius``; each pair of buckets that touch is scanned once.
    """
    m = idx.shape[0]
    start = np.zeros(n + 1, np.int64)
    if m == 0:
        return start, np.zeros(0, np.int64)
    x0 = np.inf
    y0 = np.inf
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
    # Counting sort by bucket: coordinates and ids contiguous per bucket.
    nb = nx * ny
    bstart = np.zeros(nb + 1, np.int64)
    for a in range(m):
        bstart[bx[a] * ny + by[a] + 1] += 1
    for b in range(nb):
        bstart[b + 1] += bstart[b]
    fill = bstart[:-1].copy()
    sx = np.empty(m)
    sy = np.empty(m)
    sid = np.empty(m, np.int64)
    for a in range(m):
        b = bx[a] * ny + by[a]
        k = fill[b]
        sx[k] = pts[idx[a], 0]
        sy[k] = pts[idx[a], 1]
        sid[k] = idx[a]
        fill[b] = k + 1
    # Each unordered pair once: a bucket with itself and with 4 of its 8 neighbours.
    cap = 0
    for cx in range(nx):
        for cy in range(ny):
            b = cx * ny + cy
            cnt = bstart[b + 1] - bstart[b]
            other = 0
            for dx, dy in ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1)):
                ex = cx + dx
                ey = cy + dy
                if 0 <= ex < nx and 0 <= ey < ny:
                    e = ex * ny + ey
                    other += bstart[e + 1] - bstart[e]
            cap += cnt * other
    src = np.empty(cap, np.int64)
    dst = np.empty(cap, np.int64)
    r2 = radius * radius
    k = 0
    for cx in range(nx):
        for cy in range(ny):
            b = cx * ny + cy
            for dx, dy in ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1)):
                ex = cx + dx
                ey = cy + dy
                if ex < 0 or ex >= nx or ey < 0 or ey >= ny:
                    continue
                e = ex * ny + ey
                for i in range(bstart[b], bstart[b + 1]):
                    xi = sx[i]
                    yi = sy[i]
                    j0 = i + 1 if e == b else bstart[e]
                    for j in range(j0, bstart[e + 1]):
                        ddx = sx[j] - xi
                        ddy = sy[j] - yi
                        if ddx * ddx + ddy * ddy <= r2:
                            src[k] = sid[i]
                            dst[k] = sid[j]
                            k += 1
    for t in range(k):
        start[src[t] + 1] += 1
        start[dst[t] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    pos = start[:-1].copy()
    nbr = np.empty(2 * k, np.int64)
    for t in range(k):
        a = src[t]
        c = dst[t]
        nbr[pos[a]] = c
        pos[a] += 1
        nbr[pos[c]] = a
        pos[c] += 1
    return start, nbr


@njit(cache=True)
def robot_component(
    blocked: np.ndarray, outside_blocked: bool, cells: np.ndarray, ri: int, rj: int
) -> tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The corridor's cells (``cells`` (N, 2) grid cells of the raster nodes, plus the robot's
    (ri, rj)) on a local window of the grid, and the 4-connected free component of the robot.

    Returns ``(i0, j0, free, corridor, component, reach)``: the window's grid offset, (h, w)
    masks of free corridor cells, corridor cells and the robot's component (uint8), and (N,)
    whether each node's cell is in that component.
    """
    n = cells.shape[0]
    i0 = ri
    j0 = rj
    i1 = ri
    j1 = rj
    for k in range(n):
        i0 = min(i0, cells[k, 0])
        j0 = min(j0, cells[k, 1])
        i1 = max(i1, cells[k, 0])
        j1 = max(j1, cells[k, 1])
    h = i1 - i0 + 1
    w = j1 - j0 + 1
    H, W = blocked.shape
    corridor = np.zeros((h, w), np.bool_)
    for k in range(n):
        corridor[cells[k, 0] - i0, cells[k, 1] - j0] = True
    corridor[ri - i0, rj - j0] = True
    free = np.zeros((h, w), np.bool_)
    for a in range(h):
        gi = a + i0
        for b in range(w):
            if corridor[a, b]:
                gj = b + j0
                inside = 0 <= gi < H and 0 <= gj < W
                free[a, b] = (blocked[gi, gj] == 0) if inside else not outside_blocked
    comp = np.zeros((h, w), np.uint8)
    reach = np.zeros(n, np.bool_)
    ra = ri - i0
    rb = rj - j0
    if free[ra, rb]:
        stack = np.empty(h * w, np.int64)
        stack[0] = ra * w + rb
        comp[ra, rb] = 1
        top = 1
        while top > 0:
            top -= 1
            a = stack[top] // w
            b = stack[top] - a * w
            for da, db in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                aa = a + da
                bb = b + db
                if 0 <= aa < h and 0 <= bb < w and free[aa, bb] and comp[aa, bb] == 0:
                    comp[aa, bb] = 1
                    stack[top] = aa * w + bb
                    top += 1
        for k in range(n):
            reach[k] = comp[cells[k, 0] - i0, cells[k, 1] - j0] == 1
    return i0, j0, free, corridor, comp, reach
