"""numba kernels of the renderer (compiled on first use, cached on disk)."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["splat_zbuffer"]


@njit(cache=True)
def splat_zbuffer(
    rows: NDArray[np.int64],
    cols: NDArray[np.int64],
    depth: NDArray[np.float64],
    height: int,
    width: int,
    size: int,
    depth_test: bool,
) -> NDArray[np.int64]:
    """Index of the point that wins each pixel (-1: none) for ``size`` x ``size`` square splats.

    With ``depth_test`` the nearest point wins (the first one on ties); without it the last
    point drawn wins.
    """
    winner = np.full(height * width, -1, dtype=np.int64)
    zbuf = np.full(height * width, np.inf)
    for i in range(rows.shape[0]):
        d = depth[i]
        for dr in range(size):
            r = rows[i] + dr
            if r < 0 or r >= height:
                continue
            for dc in range(size):
                c = cols[i] + dc
                if c < 0 or c >= width:
                    continue
                k = r * width + c
                if not depth_test or d < zbuf[k]:
                    zbuf[k] = d
                    winner[k] = i
    return winner
