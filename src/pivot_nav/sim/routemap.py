"""The route map of a closed-loop experiment, like the paper's figure ``fig:full_exp_diagram``.

Trajectories over the world's material map, manual-driving stretches and intervention
locations marked on the route, VLM query locations as stars coloured clear / caution / no-go
with their returned difficulty score (tau) beside them.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.sim.kinds import Method

__all__ = [
    "CLASS_COLOURS",
    "MATERIAL_COLOURS",
    "material_image",
    "pyplot",
    "query_labels",
    "render_route_map",
    "save_figure",
]

CLASS_COLOURS = {"clear": "#2ca02c", "caution": "#ffbf00", "no-go": "#d62728"}
COLLISION_COLOUR = "#000000"
"""Marker colour of a takeover after a collision (a safety failure)."""
METHOD_COLOURS: dict[str, str] = {Method.GEOMETRY: "#ff7f0e", Method.PIVOT: "#1f77b4"}
_SHORT_LABELS: dict[str, str] = {Method.GEOMETRY: "geo", Method.PIVOT: "PIVOT"}
_TRACK_LABELS: dict[str, str] = {Method.GEOMETRY: "Geometry-only", Method.PIVOT: "PIVOT"}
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


def _segment_boxes(
    taught_path: NDArray[np.float64] | None, segments: Sequence[Any], margin: float
) -> list[tuple[str, tuple[float, float, float, float]]]:
    """(name, (x0, x1, y0, y1)) of each segment's stretch of the taught path, padded."""
    if taught_path is None or not segments:
        return []
    tp = np.asarray(taught_path, dtype=np.float64).reshape(-1, 2)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(tp, axis=0).T))])
    out = []
    for seg in segments:
        sel = (s >= float(seg.start_m)) & (s <= float(seg.end_m))
        if sel.sum() < 2:
            continue
        lo, hi = tp[sel].min(axis=0) - margin, tp[sel].max(axis=0) + margin
        out.append((str(seg.name), (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))))
    return out


_LABEL_GAP = 0.07
"""Least distance between two query labels in a segment panel, as a share of its width."""


def query_labels(
    queries: Sequence[dict[str, Any]], box: tuple[float, float, float, float], *, gap_m: float
) -> list[dict[str, Any]]:
    """The queries inside ``box`` (x0, x1, y0, y1) that get a label on the map.

    The ones that matter most first (failed, no-go, caution, clear; in order of asking within a
    class), each only where no chosen label is within ``gap_m``: a drive through brush asks
    every few metres, and every label would cover the others.
    """
    rank = {"no-go": 1, "caution": 2}

    def key(q: dict[str, Any]) -> int:
        return 0 if q.get("failed") else rank.get(str(q.get("class")), 3)

    out: list[dict[str, Any]] = []
    taken: list[tuple[float, float]] = []
    for q in sorted(queries, key=key):
        c = q.get("centroid")
        if c is None:
            continue
        x, y = float(c[0]), float(c[1])
        if _inside(box, x, y) and all(math.hypot(x - a, y - b) >= gap_m for a, b in taken):
            taken.append((x, y))
            out.append(q)
    return out


def _inside(box: tuple[float, float, float, float], x: float, y: float) -> bool:
    return box[0] <= x <= box[1] and box[2] <= y <= box[3]


def _crop(
    img: NDArray[np.uint8], extent: tuple[float, float, float, float], box: tuple[float, float, float, float]
) -> tuple[NDArray[np.uint8], tuple[float, float, float, float]]:
    """The pixels of ``img`` (rows from the bottom) covering ``box``, and their extent."""
    x0, x1, y0, y1 = extent
    h, w = img.shape[:2]
    sx, sy = (x1 - x0) / w, (y1 - y0) / h
    j0 = int(np.clip(np.floor((box[0] - x0) / sx), 0, w - 1))
    j1 = int(np.clip(np.ceil((box[1] - x0) / sx), j0 + 1, w))
    i0 = int(np.clip(np.floor((box[2] - y0) / sy), 0, h - 1))
    i1 = int(np.clip(np.ceil((box[3] - y0) / sy), i0 + 1, h))
    return img[i0:i1, j0:j1], (x0 + j0 * sx, x0 + j1 * sx, y0 + i0 * sy, y0 + i1 * sy)


def _draw(
    ax: Any,
    img: NDArray[np.uint8],
    extent: tuple[float, float, float, float],
    trials: Sequence[Any],
    taught_path: NDArray[np.float64] | None,
    *,
    annotate: bool,
    marker_scale: float,
    box: tuple[float, float, float, float] | None = None,
) -> None:
    """Material map, taught path, trajectories, interventions and query stars on one axes.

    ``box`` (x0, x1, y0, y1): the part of the map the axes show; labels outside it are not
    written (they would not be seen, and laying them out is most of the drawing time).
    """
    if box is not None:
        img, extent = _crop(img, extent, box)
    ax.imshow(img, origin="lower", extent=extent, interpolation="nearest", alpha=0.85)
    if taught_path is not None:
        tp = np.asarray(taught_path, dtype=np.float64).reshape(-1, 2)
        ax.plot(tp[:, 0], tp[:, 1], ls="--", lw=0.8, color="white", alpha=0.9, zorder=2)

    def shown(x: float, y: float) -> bool:
        return box is None or _inside(box, x, y)

    for trial in trials:
        method = str(trial.method)
        colour = METHOD_COLOURS.get(method, "#9467bd")
        xy = trial.track.xy
        if xy is None or len(xy) == 0:
            continue
        ax.plot(xy[:, 0], xy[:, 1], lw=1.6, color=colour, alpha=0.9, zorder=3)
        for iv in trial.interventions:
            crash = bool(getattr(iv, "collision", False))
            ax.plot(
                [iv.x], [iv.y], marker="P" if crash else "X", ms=9 * marker_scale, mec="black",
                mfc=COLLISION_COLOUR if crash else ("#d62728" if iv.true_positive else "#ff9896"),
                ls="none", zorder=5,
            )  # fmt: skip
            if annotate and shown(iv.x, iv.y):
                label = _SHORT_LABELS.get(method, method)
                kind = "COLLISION" if crash else ("TP" if iv.true_positive else "FP")
                ax.annotate(
                    f"{label} {kind}", (iv.x, iv.y), xytext=(4, -11),
                    textcoords="offset points", fontsize=7, color="black",
                )  # fmt: skip
        stars: dict[str, list[tuple[float, float]]] = {}
        for q in trial.queries:
            c = q.get("centroid")
            if c is not None:
                stars.setdefault(str(q.get("class", "no-go")), []).append((float(c[0]), float(c[1])))
        for cls, pts in stars.items():
            a = np.asarray(pts)
            ax.plot(
                a[:, 0], a[:, 1], marker="*", ms=15 * marker_scale, mec="black",
                mfc=CLASS_COLOURS.get(cls, "#7f7f7f"), ls="none", zorder=6,
            )  # fmt: skip
        # Answers given without a query: inherited by propagation (dots), reused from the
        # descriptor cache (diamonds), in the colour of their class.
        carried = trial.carried_over() if hasattr(trial, "carried_over") else []
        for kind, marker, size in (("propagate", "o", 4), ("cache-hit", "D", 6)):
            by_cls: dict[str, list[tuple[float, float]]] = {}
            for c in carried:
                if c["kind"] == kind and c.get("centroid") is not None:
                    by_cls.setdefault(str(c["class"]), []).append(
                        (float(c["centroid"][0]), float(c["centroid"][1]))
                    )
            for cls, pts in by_cls.items():
                a = np.asarray(pts)
                ax.plot(
                    a[:, 0], a[:, 1], marker=marker, ms=size * marker_scale, mec="black", mew=0.4,
                    mfc=CLASS_COLOURS.get(cls, "#7f7f7f"), ls="none", zorder=5, alpha=0.8,
                )  # fmt: skip
        if not annotate:
            continue
        view = box if box is not None else extent
        for q in query_labels(trial.queries, view, gap_m=_LABEL_GAP * (view[1] - view[0])):
            c, sc = q["centroid"], q.get("scores") or {}
            if q.get("failed"):
                text = "failed"
            else:
                text = f"τ={float(q.get('tau', 1.0)):.2f}"
                if sc:
                    text += (
                        f"\nP {float(sc.get('power', 0)):.2f} V {float(sc.get('vibration', 0)):.2f} "
                        f"S {float(sc.get('slip', 0)):.2f}"
                    )
            ax.annotate(
                text, (float(c[0]), float(c[1])), xytext=(7, 5), textcoords="offset points", fontsize=7,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.75, "lw": 0},
            )  # fmt: skip
    ax.set_aspect("equal")


def render_route_map(
    world: Any,
    trials: Sequence[Any],
    png: str | Path,
    *,
    taught_path: NDArray[np.float64] | None = None,
    segments: Sequence[Any] = (),
    title: str | None = None,
    annotate: bool = True,
) -> Path:
    """Write the route map PNG: the whole route on top, one zoomed panel per segment below.

    Args:
        world: the simulator world (material rasters, ``bounds``, ``materials``).
        trials: trial results (``method``, ``track`` with ``xy`` and ``manual``, ``interventions``,
            ``queries``); one trajectory per trial, coloured by method.
        png: output path.
        taught_path: (N, 2) taught route, drawn thin and dashed.
        segments: route segments (``name``, ``start_m``, ``end_m`` along the taught path); each
            gets a zoomed panel where the annotations are legible.
        title: figure title.
        annotate: write tau and the three scores beside each query star and TP/FP beside each
            intervention (in the segment panels).
    """
    plt = pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    img, extent = material_image(world)
    boxes = _segment_boxes(taught_path, segments, margin=12.0)
    # One full-width row per segment, each as tall as its aspect needs (at least 2.4 in).
    fig_w = 14.0
    over_h = max(2.0, min(6.0, fig_w * (extent[3] - extent[2]) / max(extent[1] - extent[0], 1e-6)))
    rows = [over_h] + [max(2.4, min(7.0, fig_w * (b[3] - b[2]) / max(b[1] - b[0], 1e-6))) for _, b in boxes]
    fig = plt.figure(figsize=(fig_w, sum(rows) + 0.8 * len(rows) + 0.6), dpi=110)
    grid = fig.add_gridspec(len(rows), 1, height_ratios=rows)
    overview = fig.add_subplot(grid[0, 0])
    _draw(overview, img, extent, trials, taught_path, annotate=not boxes, marker_scale=0.7)
    overview.set_title(title or "Closed-loop route: trajectories, interventions and VLM queries")
    overview.set_xlabel("x (m, odom)")
    overview.set_ylabel("y (m, odom)")
    for k, (name, (x0, x1, y0, y1)) in enumerate(boxes):
        ax = fig.add_subplot(grid[1 + k, 0])
        _draw(ax, img, extent, trials, taught_path, annotate=annotate, marker_scale=1.0, box=(x0, x1, y0, y1))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_title(name.replace("-", " "), fontsize=10)
        ax.tick_params(labelsize=7)
        overview.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=0.8, ls=":", color="black"))
        overview.annotate(name, (x0, y1), xytext=(2, 2), textcoords="offset points", fontsize=7)
    methods = []
    for trial in trials:
        if str(trial.method) not in methods:
            methods.append(str(trial.method))
    handles: list[Any] = [
        Line2D([], [], color=METHOD_COLOURS.get(m, "#9467bd"), lw=2,
               label=_TRACK_LABELS.get(m, m) + " trajectory")
        for m in methods
    ]  # fmt: skip
    handles += [
        Line2D(
            [], [], marker="*", ms=12, ls="none", mec="black", mfc=CLASS_COLOURS[k], label=f"VLM query: {k}"
        )
        for k in ("clear", "caution", "no-go")
    ]
    handles += [
        Line2D([], [], marker="X", ms=9, ls="none", mec="black", mfc="#d62728", label="Intervention (TP)"),
        Line2D([], [], marker="X", ms=9, ls="none", mec="black", mfc="#ff9896", label="Intervention (FP)"),
        Line2D([], [], marker="P", ms=9, ls="none", mec="black", mfc=COLLISION_COLOUR, label="Collision"),
        Line2D([], [], marker="o", ms=4, ls="none", mec="black", mfc="white", label="answer inherited"),
        Line2D([], [], marker="D", ms=6, ls="none", mec="black", mfc="white", label="answer reused (cache)"),
        Line2D([], [], ls="--", color="white", lw=1, label="taught path"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, framealpha=0.9)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return save_figure(fig, png)


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (the figures go to files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, png: str | Path, **savefig: Any) -> Path:
    """Write ``fig`` to ``png`` (making its folder) with ``savefig`` options, and close it."""
    out = Path(png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, **savefig)
    pyplot().close(fig)
    return out
