"""PNG rendering of a costmap with a legend (matplotlib, Agg backend, imported lazily)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap.costmap import Costmap

__all__ = ["render_costmap", "render_solid_factor"]


def render_costmap(
    costmap: Costmap,
    path: str | Path,
    *,
    title: str | None = None,
    robot_xy: Sequence[float] | None = None,
    paths: Sequence[tuple[NDArray[Any], str, str]] = (),
    regions: Sequence[NDArray[Any]] = (),
    dpi: int = 120,
) -> Path:
    """Write a PNG of the cost layer: lethal black, inscribed dark grey, unknown light grey.

    Args:
        costmap: the grid to draw.
        path: output PNG path.
        title: figure title.
        robot_xy: robot position to mark (frame of the costmap).
        paths: (xy (N, 2), colour, label) polylines to overlay, e.g. taught path and plan.
        regions: polygons (K, 2) to outline in cyan, e.g. a blocking region.
        dpi: output resolution.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    rgba = plt.get_cmap("RdYlGn_r")(np.clip(np.nan_to_num(costmap.cost), 0, 1))
    rgba[costmap.unknown] = (0.85, 0.85, 0.85, 1.0)
    rgba[costmap.inscribed] = (0.35, 0.35, 0.35, 1.0)
    rgba[costmap.lethal & ~costmap.inscribed] = (0.0, 0.0, 0.0, 1.0)
    x0, x1, y0, y1 = costmap.extent
    fig, ax = plt.subplots(figsize=(7.5, 6.5), dpi=dpi)
    try:
        ax.imshow(rgba, origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
        sm = plt.cm.ScalarMappable(cmap=plt.get_cmap("RdYlGn_r"))
        sm.set_clim(0.0, 1.0)
        fig.colorbar(sm, ax=ax, fraction=0.046, pad=0.04, label="cost (higher = harder)")
        handles: list[Any] = [
            Patch(color="black", label="lethal"),
            Patch(color=(0.35, 0.35, 0.35), label="inflated (footprint)"),
            Patch(color=(0.85, 0.85, 0.85), label="unknown"),
        ]
        for xy, colour, label in paths:
            xy = np.asarray(xy)
            (line,) = ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.8, label=label)
            handles.append(line)
        for poly in regions:
            poly = np.asarray(poly)
            closed = np.vstack([poly, poly[:1]])
            (line,) = ax.plot(closed[:, 0], closed[:, 1], color="cyan", lw=1.5)
        if len(regions):
            handles.append(Patch(facecolor="none", edgecolor="cyan", label="blocking region"))
        if robot_xy is not None:
            (dot,) = ax.plot([robot_xy[0]], [robot_xy[1]], "o", color="tab:blue", ms=7, label="robot")
            handles.append(dot)
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
        ax.set_xlabel(f"x [m] ({costmap.frame_id})")
        ax.set_ylabel(f"y [m] ({costmap.frame_id})")
        ax.set_aspect("equal")
        if title:
            ax.set_title(title)
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(out)
    finally:
        plt.close(fig)
    return out


def render_solid_factor(
    costmap: Costmap,
    path: str | Path,
    *,
    title: str | None = None,
    robot_xy: Sequence[float] | None = None,
    dpi: int = 120,
) -> Path:
    """Write a PNG of the ray layers: the solid factor (hits / (hits + pass-throughs) in the
    clearance band) where a ray reached the cell, light grey where none did."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    sf = costmap.solid_factor
    rgba = plt.get_cmap("viridis")(np.clip(np.nan_to_num(sf), 0, 1))
    rgba[~np.isfinite(sf)] = (0.85, 0.85, 0.85, 1.0)
    x0, x1, y0, y1 = costmap.extent
    fig, ax = plt.subplots(figsize=(7.5, 6.5), dpi=dpi)
    try:
        ax.imshow(rgba, origin="lower", extent=(x0, x1, y0, y1), interpolation="nearest")
        sm = plt.cm.ScalarMappable(cmap=plt.get_cmap("viridis"))
        sm.set_clim(0.0, 1.0)
        fig.colorbar(sm, ax=ax, fraction=0.046, pad=0.04, label="solid factor (1 = every ray stopped)")
        handles: list[Any] = [Patch(color=(0.85, 0.85, 0.85), label="no ray in the band")]
        if robot_xy is not None:
            (dot,) = ax.plot([robot_xy[0]], [robot_xy[1]], "o", color="tab:red", ms=7, label="robot")
            handles.append(dot)
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
        ax.set_xlabel(f"x [m] ({costmap.frame_id})")
        ax.set_ylabel(f"y [m] ({costmap.frame_id})")
        ax.set_aspect("equal")
        if title:
            ax.set_title(title)
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(out)
    finally:
        plt.close(fig)
    return out
