"""Structured (named-field) point arrays -> :class:`PointCloud`, shared by every file reader.

The organised layout of a cloud comes, in this order, from an explicit ``shape=``/``layout=``,
from the source itself (PCD ``HEIGHT > 1``, a 2-D array), or from the points: a ``ring`` field
that counts ``0..H-1`` (ring index fastest, or one ring per row), or a per-column time stamp
``t`` that repeats every ``W`` points (row-major) or is constant over blocks of ``H`` points
(ring index fastest). Anything else is an unorganised cloud.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.errors import CloudFieldError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.errors import CloudError

__all__ = [
    "INTENSITY_NAMES",
    "LAYOUTS",
    "RING_NAMES",
    "Layout",
    "cloud_from_structured",
    "detect_layout",
    "ring_fastest_order",
]

Layout = Literal["row-major", "ring-fastest"]
LAYOUTS: dict[str, Layout] = {
    "row-major": "row-major",
    "ring-fastest": "ring-fastest",
    "column-major": "ring-fastest",
}
INTENSITY_NAMES = ("intensity", "i", "signal", "reflectivity", "scalar_intensity")
RING_NAMES = ("ring", "channel", "laser_id")
_TIME_NAMES = ("t", "time", "timestamp")


def _as_layout(layout: str, source: str) -> Layout:
    if layout not in LAYOUTS:
        raise CloudError(f"{source}: unknown layout {layout!r}; accepted: {sorted(LAYOUTS)}")
    return LAYOUTS[layout]


def _as_shape(shape: Any, n: int, source: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise CloudError(f"{source}: shape must be (H, W), got {shape!r}") from None
    if h <= 0 or w <= 0 or h * w != n:
        raise CloudError(f"{source}: shape ({h}, {w}) does not match the file's {n} points")
    return h, w


def ring_fastest_order(h: int, w: int) -> NDArray[np.intp]:
    """Index array taking points stored column by column (ring fastest) to row-major (H, W)."""
    return np.arange(h * w, dtype=np.intp).reshape(w, h).T.reshape(-1)


def detect_layout(
    ring: NDArray[Any] | None, t: NDArray[Any] | None, n: int
) -> tuple[tuple[int, int], Layout] | None:
    """Infer ``((H, W), layout)`` from a ring-index or per-column time field, or None."""
    if ring is not None and n > 1:
        r = np.asarray(ring).astype(np.int64, copy=False)
        h = int(r.max()) + 1 if r.size else 0
        if h > 1 and r.min() == 0 and n % h == 0 and n // h > 1:
            w = n // h
            if np.array_equal(r, np.arange(n, dtype=np.int64) % h):
                return (h, w), "ring-fastest"
            if (r.reshape(h, w) == np.arange(h, dtype=np.int64)[:, None]).all():
                return (h, w), "row-major"
    if t is not None and n > 3:
        tt = np.asarray(t)
        if tt[1] != tt[0]:
            same = np.flatnonzero(tt == tt[0])
            if same.size > 1:
                w = int(same[1])
                if n % w == 0 and n // w > 1 and (tt.reshape(n // w, w) == tt[:w]).all():
                    return (n // w, w), "row-major"
        else:
            diff = np.flatnonzero(tt != tt[0])
            if diff.size:
                h = int(diff[0])
                if h > 1 and n % h == 0 and n // h > 1:
                    blocks = tt.reshape(n // h, h)
                    if (blocks == blocks[:, :1]).all():
                        return (h, n // h), "ring-fastest"
    return None


def _first(names: tuple[str, ...], candidates: tuple[str, ...]) -> str | None:
    lower = {n.lower(): n for n in names}
    return next((lower[c] for c in candidates if c in lower), None)


def cloud_from_structured(
    arr: NDArray[Any],
    *,
    source: str,
    shape: Any = None,
    layout: str = "row-major",
    organised: bool | None = None,
    native_shape: tuple[int, int] | None = None,
    zero_is_noreturn: bool | None = None,
    frame_id: str = "lidar",
    stamp_ns: int | None = None,
) -> PointCloud:
    """Build a cloud from a structured array with fields x, y, z and any others.

    Args:
        arr: structured array, 1-D (N,) or 2-D (H, W) (then organised row-major).
        source: file name used in error messages.
        shape: explicit organised shape (H, W); ``layout`` says how the points are stored
            ("row-major", or "ring-fastest" = "column-major": column by column, ring index fastest).
        organised: None detects the layout, False forces an unorganised cloud, True requires
            an organised one (error when none can be found).
        native_shape: the layout the source declares (e.g. PCD WIDTH x HEIGHT), row-major.
        zero_is_noreturn: treat points exactly at (0, 0, 0) as no-returns (default: only in
            organised clouds, the driver convention).
        frame_id, stamp_ns: passed to the cloud.

    Raises:
        CloudFieldError: x, y or z is missing.
        CloudError: the shape or layout options do not fit the points.
    """
    names = tuple(arr.dtype.names or ())
    lower = {n.lower(): n for n in names}
    missing = [k for k in ("x", "y", "z") if k not in lower]
    if missing:
        raise CloudFieldError(f"{source}: point fields {missing} are missing; the file has {list(names)}")
    if arr.ndim == 2 and native_shape is None:
        native_shape = (int(arr.shape[0]), int(arr.shape[1]))
    flat = arr.reshape(-1)
    n = int(flat.shape[0])
    ring_name = _first(names, RING_NAMES)
    lay = _as_layout(layout, source)
    found: tuple[tuple[int, int], Layout] | None = None
    if organised is not False:
        if shape is not None:
            found = (_as_shape(shape, n, source), lay)
        elif native_shape is not None and native_shape[0] > 1:
            found = (_as_shape(native_shape, n, source), "row-major")
        else:
            t_name = _first(names, _TIME_NAMES)
            found = detect_layout(
                None if ring_name is None else flat[ring_name],
                None if t_name is None else flat[t_name],
                n,
            )
        if found is None and organised:
            raise CloudError(
                f"{source}: cannot infer an organised layout (no ring or per-column time field); "
                "pass shape=(H, W) and layout='row-major' or 'ring-fastest'"
            )
    out_shape = None if found is None else found[0]
    if found is not None and found[1] == "ring-fastest":
        flat = flat[ring_fastest_order(*found[0])]
    xyz = np.empty((n, 3), dtype=np.float32)
    for k, c in enumerate("xyz"):
        col = flat[lower[c]]
        if col.ndim != 1:
            raise CloudFieldError(f"{source}: field {lower[c]!r} has count {col.shape[1]}, expected 1")
        xyz[:, k] = col
    if zero_is_noreturn if zero_is_noreturn is not None else out_shape is not None:
        xyz[(xyz == 0).all(axis=1)] = np.nan
    inten_name = _first(names, INTENSITY_NAMES)
    inten = None if inten_name is None or flat[inten_name].ndim != 1 else flat[inten_name]
    ring = None if ring_name is None or flat[ring_name].ndim != 1 else flat[ring_name]
    fields = {
        name: np.ascontiguousarray(flat[name])
        for name in names
        if name.lower() not in ("x", "y", "z") and not name.startswith("_")
    }
    return PointCloud.from_columns(
        xyz,
        intensity=inten,
        ring=ring,
        shape=out_shape,
        fields=fields,
        frame_id=frame_id,
        stamp_ns=stamp_ns,
    )
