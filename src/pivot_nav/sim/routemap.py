"""The route map of a closed-loop experiment, like the paper's figure ``fig:full_exp_diagram``.

Trajectories over the world's material map, manual-driving stretches and intervention
locations marked on the route, VLM query locations as stars coloured clear / caution / no-go
with their returned difficulty score (tau) beside them.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CLASS_COLOURS", "MATERIAL_COLOURS", "material_image", "render_route_map"]

CLASS_COLOURS = {"clear": "#2ca02c", "caution": "#ffbf00", "no-go": "#d62728"}
METHOD_COLOURS = {"geometry": "#ff7f0e", "pivot": "#1f77b4"}
MATERIAL_COLOURS: dict[str, tuple[int, int, int]] = {
    "asphalt": (90, 90, 95),
    "concrete": (170, 170, 165),
    "gravel": (160, 145, 120),
    "short-grass": (150, 200, 120),
    "tall-grass": (95, 160, 70),
    "brush": (70, 125, 60),
    "leaf-litter": (150, 120, 80),
    "snow": (245, 245, 250),
    "mud": (110, 85, 60),
    "tree-trunk": (80, 55, 35),
    "building-wall": (120, 100, 100),
    "fence": (60, 60, 60),
    "closed-door": (140, 40, 40),
    "fallen-branch": (100, 70, 40),
    "manikin": (220, 80, 160),
    "car": (60, 80, 150),
}


def _colour_of(name: str) -> tuple[int, int, int]:
    if name in MATERIAL_COLOURS:
        return MATERIAL_COLOURS[name]
    h = zlib.crc32(name.encode())
    return (80 + h % 150, 80 + (h >> 8) % 150, 80 + (h >> 16) % 150)


def material_image(
    world: Any, *, max_pixels: int = 1600
) -> tuple[NDArray[np.uint8], tuple[float, float, float, float]]:
    """RGB image (rows from the bottom, for ``origin="lower"``) of the world's materials and its extent.

    Objects are drawn over the ground; the raster is subsampled to at most ``max_pixels`` a side.
    """
    ground = np.asarray(world.ground_mat)
    obj = np.asarray(world.obj_mat)
    stride = max(1, int(np.ceil(max(ground.shape) / max_pixels)))
    g = ground[::stride, ::stride].astype(np.int64)
    o = obj[::stride, ::stride].astype(np.int64)
    names = list(world.materials.names)
    lut = np.array([_colour_of(n) for n in names] + [(0, 0, 0)], dtype=np.uint8)
    n = len(names)
    ids = np.where((o >= 0) & (o < n), o, np.clip(g, 0, n))
    img = lut[np.clip(ids, 0, n)]
    x0, y0, x1, y1 = world.bounds
    return np.ascontiguousarray(img), (x0, x1, y0, y1)


def render_route_map(
    world: Any,
    trials: Sequence[Any],
    png: str | Path,
    *,
    taught_path: NDArray[np.float64] | None = None,
    title: str | None = None,
    annotate: bool = True,
) -> Path:
    """Write the route map PNG.

    Args:
        world: the simulator world (material rasters, ``bounds``, ``materials``).
        trials: trial results (``method``, ``track`` with ``xy`` and ``manual``, ``interventions``,
            ``queries``); one trajectory per trial, coloured by method.
        png: output path.
        taught_path: (N, 2) taught route, drawn thin and dashed.
        title: figure title.
        annotate: write tau beside each query star and TP/FP beside each intervention.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    img, extent = material_image(world)
    w_m, h_m = extent[1] - extent[0], extent[3] - extent[2]
    aspect = h_m / max(w_m, 1e-6)
    fig_w = 12.0
    fig, ax = plt.subplots(figsize=(fig_w, max(4.0, min(16.0, fig_w * aspect + 1.0))), dpi=110)
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest", alpha=0.85)
    if taught_path is not None:
        tp = np.asarray(taught_path, dtype=np.float64).reshape(-1, 2)
        ax.plot(tp[:, 0], tp[:, 1], ls="--", lw=0.8, color="white", alpha=0.9, zorder=2)
    handles: list[Any] = []
    seen_methods: set[str] = set()
    for trial in trials:
        method = str(trial.method)
        colour = METHOD_COLOURS.get(method, "#9467bd")
        xy = trial.track.xy
        if xy is None or len(xy) == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], lw=1.6, color=colour, alpha=0.9, zorder=3)
        if method not in seen_methods:
            seen_methods.add(method)
            label = {"geometry": "Geometry-only", "pivot": "PIVOT"}.get(method, method)
            handles.append(Line2D([], [], color=colour, lw=2, label=f"{label} trajectory"))
        for iv in trial.interventions:
            ax.plot(
                [iv.x],
                [iv.y],
                marker="X",
                ms=9,
                mec="black",
                mfc="#d62728" if iv.true_positive else "#ff9896",
                ls="none",
                zorder=5,
            )
            if annotate:
                ax.annotate(
                    f"{method[:3]} {'TP' if iv.true_positive else 'FP'}",
                    (iv.x, iv.y),
                    xytext=(4, -10),
                    textcoords="offset points",
                    fontsize=6,
                    color="black",
                )
        for q in trial.queries:
            c = q.get("centroid")
            if c is None:
                continue
            cls = str(q.get("class", "no-go"))
            ax.plot(
                [c[0]],
                [c[1]],
                marker="*",
                ms=14,
                mec="black",
                mfc=CLASS_COLOURS.get(cls, "#7f7f7f"),
                ls="none",
                zorder=6,
            )
            if annotate:
                text = "failed" if q.get("failed") else f"τ={float(q.get('tau', 1.0)):.2f}"
                ax.annotate(text, (c[0], c[1]), xytext=(6, 4), textcoords="offset points", fontsize=7)
    handles += [
        Line2D(
            [], [], marker="*", ms=12, ls="none", mec="black", mfc=CLASS_COLOURS[k], label=f"VLM query: {k}"
        )
        for k in ("clear", "caution", "no-go")
    ]
    handles += [
        Line2D([], [], marker="X", ms=9, ls="none", mec="black", mfc="#d62728", label="Intervention (TP)"),
        Line2D([], [], marker="X", ms=9, ls="none", mec="black", mfc="#ff9896", label="Intervention (FP)"),
    ]
    ax.legend(handles=handles, loc="best", fontsize=7, framealpha=0.85)
    ax.set_xlabel("x (m, odom)")
    ax.set_ylabel("y (m, odom)")
    ax.set_aspect("equal")
    ax.set_title(title or "Closed-loop route: trajectories, interventions and VLM queries (simulated)")
    out = Path(png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
