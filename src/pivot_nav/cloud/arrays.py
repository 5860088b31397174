"""NumPy (``.npy``/``.npz``) and KITTI-style ``.bin`` point files.

* ``.npy``/``.npz``: a plain float array (N, 3|4) or (H, W, 3|4) (4th column intensity), or a
  structured array with fields x, y, z and any others (e.g. intensity, t, reflectivity), 1-D or
  (H, W). ``.npz`` files take ``key=``; by default the only array, else the one named ``cloud``.
* ``.bin``: raw little-endian float32 records of ``columns`` values (default 4: x, y, z,
  intensity), as KITTI Velodyne and RELLIS-3D scans. No-return points stored as zeros are
  treated as no-returns. ``shape=(H, W)`` makes the scan organised; ``layout`` says how its
  points are stored: "row-major" (one ring after another) or "ring-fastest" (column after
  column, ring index fastest, as RELLIS-3D's ``.bin``: ``shape=(64, 2048), layout="ring-fastest"``).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.errors import CloudFieldError, EmptyCloudFileError, TruncatedCloudError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.cloud.structured import LAYOUTS, cloud_from_structured
from pivot_nav.errors import CloudError

__all__ = ["read_bin", "read_npy"]


def _plain_to_structured(arr: NDArray[Any], source: str) -> NDArray[Any]:
    if arr.ndim not in (2, 3) or arr.shape[-1] not in (3, 4) or arr.dtype.kind not in "fiu":
        raise CloudFieldError(
            f"{source}: array of shape {arr.shape} and dtype {arr.dtype} is not a point array; "
            "accepted: numeric (N, 3), (N, 4), (H, W, 3), (H, W, 4) or a structured array with x, y, z"
        )
    names = ["x", "y", "z", "intensity"][: arr.shape[-1]]
    out = np.empty(arr.shape[:-1], dtype=[(n, np.float32) for n in names])
    for k, n in enumerate(names):
        out[n] = arr[..., k]
    return out


def read_npy(
    path: str | Path,
    *,
    key: str | None = None,
    organised: bool | None = None,
    shape: Any = None,
    layout: str = "row-major",
    zero_is_noreturn: bool | None = None,
    frame_id: str | None = None,
) -> PointCloud:
    """Read a point array from ``.npy`` or ``.npz`` (see the module doc for accepted arrays).

    Raises:
        EmptyCloudFileError, TruncatedCloudError, CloudFieldError (not a point array, no x/y/z),
        CloudError (npz key missing or ambiguous).
    """
    p = Path(path)
    src = str(p)
    if p.stat().st_size == 0:
        raise EmptyCloudFileError(f"{src}: file is empty")
    try:
        loaded = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        raise TruncatedCloudError(
            f"{src}: cannot load the NumPy data (truncated or corrupt?): {exc}"
        ) from None
    if isinstance(loaded, np.lib.npyio.NpzFile):
        with loaded:
            keys = list(loaded.files)
            if key is None:
                if len(keys) == 1:
                    key = keys[0]
                elif "cloud" in keys:
                    key = "cloud"
                else:
                    raise CloudError(f"{src}: npz holds several arrays {keys}; choose one with key=")
            if key not in keys:
                raise CloudError(f"{src}: npz has no array {key!r}; it has {keys}")
            try:
                arr = loaded[key]
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
                raise TruncatedCloudError(
                    f"{src}: npz array {key!r} is truncated or corrupt: {exc}"
                ) from None
        src = f"{src}[{key}]"
    else:
        if key is not None:
            raise CloudError(f"{src}: key= applies to .npz files only")
        arr = np.asarray(loaded)
    if arr.size == 0:
        raise EmptyCloudFileError(f"{src}: the array holds no points (shape {arr.shape})")
    if arr.dtype.names is None:
        arr = _plain_to_structured(arr, src)
    elif arr.ndim not in (1, 2):
        raise CloudFieldError(f"{src}: structured point array must be 1-D or (H, W), got shape {arr.shape}")
    return cloud_from_structured(
        arr,
        source=src,
        shape=shape,
        layout=layout,
        organised=organised,
        zero_is_noreturn=zero_is_noreturn,
        frame_id=frame_id or "lidar",
    )


def read_bin(
    path: str | Path,
    *,
    shape: Any = None,
    layout: str = "row-major",
    organised: bool | None = None,
    columns: int = 4,
    zero_is_noreturn: bool = True,
    frame_id: str | None = None,
) -> PointCloud:
    """Read a KITTI-style float32 ``.bin`` scan (x, y, z, intensity[, ...] per point).

    ``shape``/``layout`` organise the scan (ring index added as ``ring``); ``columns`` is the
    number of float32 values per point (>= 3; the 4th is intensity, further ones ``c4``, ...).

    Raises:
        EmptyCloudFileError, TruncatedCloudError (size not a whole number of points), CloudError.
    """
    p = Path(path)
    src = str(p)
    if columns < 3:
        raise CloudError(f"{src}: columns must be >= 3 (x, y, z[, intensity, ...]), got {columns}")
    size = p.stat().st_size
    if size == 0:
        raise EmptyCloudFileError(f"{src}: file is empty")
    rec = 4 * columns
    if size % rec:
        raise TruncatedCloudError(
            f"{src}: {size} bytes is not a whole number of {rec}-byte points ({columns} float32 each); "
            "the file is truncated or has another record layout (columns=)"
        )
    names = ["x", "y", "z", "intensity", *(f"c{k}" for k in range(4, columns))][:columns]
    raw = np.fromfile(p, dtype="<f4").reshape(-1, columns)
    n = raw.shape[0]
    ring_t = np.int32
    spec: list[tuple[str, Any]] = [(nm, np.float32) for nm in names]
    has_ring = shape is not None and organised is not False
    if has_ring:
        spec.append(("ring", ring_t))
    arr = np.empty(n, dtype=spec)
    for k, nm in enumerate(names):
        arr[nm] = raw[:, k]
    if has_ring:
        try:
            h, w = (int(v) for v in shape)
        except (TypeError, ValueError):
            raise CloudError(f"{src}: shape must be (H, W), got {shape!r}") from None
        if h * w != n:
            raise CloudError(f"{src}: shape ({h}, {w}) does not match the file's {n} points")
        if layout not in LAYOUTS:
            raise CloudError(f"{src}: unknown layout {layout!r}; accepted: {sorted(LAYOUTS)}")
        idx = np.arange(n, dtype=np.int64)
        arr["ring"] = idx % h if LAYOUTS[layout] == "ring-fastest" else idx // w
    return cloud_from_structured(
        arr,
        source=src,
        shape=shape if has_ring else None,
        layout=layout,
        organised=False if not has_ring else organised,
        zero_is_noreturn=zero_is_noreturn,
        frame_id=frame_id or "lidar",
    )
