"""Geometry score of each window's region, from costmaps (for the paper's comparison figure).

A window's region is the robot's swept strip: the odometry track between t_k- and t_k+,
buffered by ``half_width`` (an oriented box from the window's first to last position). Its
geometry score is the mean cost of the known cells inside (``Costmap.region_cost``) in the
first costmap that covers it; NaN when none does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap import Costmap
from pivot_nav.errors import CostmapError
from pivot_nav.grounding.signals import Series
from pivot_nav.grounding.windows import Windows

__all__ = ["geometry_from_costmaps", "window_regions"]


def window_regions(windows: Windows, odom: Series, *, half_width: float) -> list[NDArray[np.float64]]:
    """(4, 2) oriented box per window in the odometry frame."""
    x = np.interp(np.stack([windows.t_start, windows.t_end], 1), odom.t, odom.col("x"))
    y = np.interp(np.stack([windows.t_start, windows.t_end], 1), odom.t, odom.col("y"))
    out = []
    for k in range(len(windows)):
        a = np.array([x[k, 0], y[k, 0]])
        b = np.array([x[k, 1], y[k, 1]])
        v = b - a
        n = float(np.linalg.norm(v))
        u = v / n if n > 1e-9 else np.array([1.0, 0.0])
        perp = np.array([-u[1], u[0]]) * half_width
        out.append(np.stack([a - perp, b - perp, b + perp, a + perp]))
    return out


def geometry_from_costmaps(
    costmaps: Sequence[Costmap], *, half_width: float = 0.5
) -> Callable[[Windows, Series], NDArray[np.float64]]:
    """A ``geometry`` function for :func:`pivot_nav.grounding.ground` looking windows up in ``costmaps``."""

    def score(windows: Windows, odom: Series) -> NDArray[np.float64]:
        out = np.full(len(windows), np.nan)
        for k, poly in enumerate(window_regions(windows, odom, half_width=half_width)):
            for cm in costmaps:
                try:
                    out[k] = cm.region_cost(poly)
                    break
                except CostmapError:
                    continue
        return out

    return score
