"""The planner's numba kernels give the answers of the plain numpy/scipy/heapq routines they replace."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from pivot_nav.costmap import Costmap
from pivot_nav.planning import field as fld
from pivot_nav.planning._grid_kernels import neighbour_csr
from pivot_nav.planning._raster_kernels import dijkstra_raster


def _heap_dijkstra(
    free: np.ndarray, weight: np.ndarray, sp: float, sq: float, si: int, sj: int
) -> np.ndarray:
    """Textbook 8-connected Dijkstra (no corner cutting) with heapq, the same edge costs."""
    n_p, n_q = free.shape
    dist = np.full((n_p, n_q), np.inf)
    dist[si, sj] = 0.0
    heap = [(0.0, si, sj)]
    diag = math.hypot(sp, sq)
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                ni, nj = i + di, j + dj
                if (di, dj) == (0, 0) or not (0 <= ni < n_p and 0 <= nj < n_q) or not free[ni, nj]:
                    continue
                if di and dj and not (free[ni, j] and free[i, nj]):
                    continue
                length = diag if di and dj else (sp if di else sq)
                nd = d + length * 0.5 * (weight[i, j] + weight[ni, nj])
                if nd < dist[ni, nj]:
                    dist[ni, nj] = nd
                    heapq.heappush(heap, (nd, ni, nj))
    return dist


@pytest.mark.parametrize("seed", range(6))
def test_bucket_dijkstra_equals_a_heap_dijkstra(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_p, n_q = int(rng.integers(5, 60)), int(rng.integers(5, 30))
    free = rng.random((n_p, n_q)) > rng.uniform(0.0, 0.45)
    weight = 1.0 + rng.uniform(0.0, 5.0, (n_p, n_q)) * (rng.random((n_p, n_q)) < 0.5)
    si, sj = int(rng.integers(n_p)), int(rng.integers(n_q))
    free[si, sj] = True
    got = dijkstra_raster(free, weight, 0.1, 0.05, si, sj)
    want = _heap_dijkstra(free, weight, 0.1, 0.05, si, sj)
    assert np.array_equal(got, want)
    assert np.isinf(got[~free]).all() and got[si, sj] == 0.0


@pytest.mark.parametrize(("radius", "res"), [(0.69, 0.2), (0.85, 0.2), (1.03, 0.2), (0.3, 0.05), (0.1, 0.2)])
def test_disk_dilation_equals_ndimage(radius: float, res: float) -> None:
    rng = np.random.default_rng(7)
    mask = rng.random((37, 23)) < 0.04
    disk = fld._disk(radius, res)
    want = ndimage.binary_dilation(mask, structure=disk) if disk is not None else mask
    assert np.array_equal(fld.dilate_disk(mask, radius, res), want)


def test_planning_grid_inflates_and_rings_like_the_costmap_inflation() -> None:
    cm = Costmap.empty(size_x=10, size_y=10, resolution=0.2, center=(0.1, 0.1))
    X, Y = cm.cell_centers()
    cm.lethal[(np.abs(X) < 0.05) & (np.abs(Y) < 0.05)] = True
    cm.unknown[(X > 3.0)] = True
    cm.cost[:] = np.float32(0.2)
    cm.cost[0, 0] = np.nan
    f = fld.build_field(
        cm, inflation=0.85, circumscribed=1.03, circumscribed_cost=0.5, unknown_is_lethal=False,
        unknown_cost=0.7, alpha=0.5, beta=2.0, edge_step=0.05, start_xy=(-4.0, -4.0),
    )  # fmt: skip
    assert np.array_equal(f.blocked != 0, cm.inflate(0.85).lethal)
    d = np.hypot(X, Y)
    assert (f.cost[(d > 0.85 + 1e-9) & (d <= 1.03) & (X <= 3.0)] == np.float32(0.5)).all()
    far = (d > 1.03 + 1e-9) & (X <= 3.0)
    far[0, 0] = False  # the NaN cell
    assert (f.cost[far] == np.float32(0.2)).all()
    assert (f.cost[X > 3.0] == np.float32(0.7)).all() and f.cost[0, 0] == np.float32(0.7)


def test_neighbour_lists_equal_kdtree_pairs() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.0, 12.0, (400, 2))
    pts[:, 1] *= 5.0 / 12.0
    idx = np.sort(rng.choice(400, 300, replace=False))
    start, nbr = neighbour_csr(pts, idx, 400, 1.2)
    pairs = cKDTree(pts[idx]).query_pairs(1.2, output_type="ndarray")
    src = idx[np.r_[pairs[:, 0], pairs[:, 1]]]
    dst = idx[np.r_[pairs[:, 1], pairs[:, 0]]]
    assert start[-1] == len(src) == len(nbr)
    for v in range(400):
        assert sorted(nbr[start[v] : start[v + 1]].tolist()) == sorted(dst[src == v].tolist())
