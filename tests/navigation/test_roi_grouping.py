"""Grouping the planner's blocking fragments into regions of interest (navigation.roi.group_regions)."""

from __future__ import annotations

import numpy as np

from pivot_nav.navigation.roi import group_regions


def _square(x: float, y: float, h: float) -> np.ndarray:
    return np.array([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]])


def _brute_force_clusters(polys: list[np.ndarray], gap_m: float) -> list[set[int]]:
    """Every pair's box gap, then connected components by repeated merging."""
    lo = np.array([p.min(axis=0) for p in polys])
    hi = np.array([p.max(axis=0) for p in polys])
    n = len(polys)
    label = list(range(n))

    def root(k: int) -> int:
        while label[k] != k:
            k = label[k]
        return k

    for i in range(n):
        for j in range(i + 1, n):
            g = np.maximum(0.0, np.maximum(lo[i] - hi[j], lo[j] - hi[i]))
            if np.hypot(*g) <= gap_m:
                label[root(i)] = root(j)
    groups: dict[int, set[int]] = {}
    for k in range(n):
        groups.setdefault(root(k), set()).add(k)
    return sorted(groups.values(), key=min)


def test_cell_fragments_with_a_few_large_pieces_group_as_by_every_pairwise_gap() -> None:
    rng = np.random.default_rng(3)
    polys = [_square(*rng.uniform(0.0, 12.0, 2), 0.1) for _ in range(300)]  # cell squares
    polys += [_square(*rng.uniform(0.0, 12.0, 2), h) for h in (1.5, 2.5, 0.6)]  # large pieces
    polys.insert(40, _square(30.0, 30.0, 3.0))  # a large piece far from the rest
    for gap in (0.4, 1.0, 2.0):
        got = group_regions(polys, gap_m=gap, pad=0.0, members=True)
        clusters = [set(idx) for _, idx in got]
        want = _brute_force_clusters(polys, gap)
        assert clusters == want
        assert len(want) > 1 and max(len(c) for c in want) > 1  # neither all apart nor all one
        assert sorted(k for c in clusters for k in c) == list(range(len(polys)))
