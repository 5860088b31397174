"""Ouster recordings (``.pcap`` + sensor metadata ``.json``, ``.osf``) through ouster-sdk.

ouster-sdk is optional and imported only here, on first use. Its releases up to 1.0.1 pin
``rosbags==0.9.23`` (which cannot read current ROS 2 bags) and ``psutil<6``, so pivot-nav installs
it with ``--no-deps`` plus ``requirements-ouster.txt`` (``make ouster``), keeping its own rosbags.

The scan is returned organised and destaggered (H rings x W columns, row 0 = the top beam
as the sensor reports it), in the sensor frame (``os_sensor``), metres; no-returns (range 0)
are NaN. Fields: ``range`` (mm), ``reflectivity``, ``near_ir``, ``signal`` when the profile has
them, ``t`` (ns since the first column). Intensity is ``signal``, else ``reflectivity``.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import numpy as np

from pivot_nav.cloud.errors import CloudTopicError, EmptyCloudFileError, OusterUnavailableError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.errors import CloudError

__all__ = ["OUSTER_INSTALL_HINT", "import_ouster", "read_ouster"]

OUSTER_INSTALL_HINT = (
    "install it with `make ouster` (ouster-sdk with --no-deps, then requirements-ouster.txt). "
    "Do not `pip install ouster-sdk` with its dependencies: ouster-sdk 1.0.1 pins rosbags==0.9.23, "
    "which cannot read current ROS 2 bags (pivot-nav needs rosbags>=0.11), and psutil<6"
)
_FIELDS = {"REFLECTIVITY": "reflectivity", "NEAR_IR": "near_ir", "SIGNAL": "signal"}


def import_ouster() -> tuple[Any, Any]:
    """Return ``(open_source, core)`` from ouster-sdk.

    Raises:
        OusterUnavailableError: ouster-sdk is missing or fails to import (names ``make ouster``).
    """
    try:
        sdk = importlib.import_module("ouster.sdk")
        core = importlib.import_module("ouster.sdk.core")
        open_source = sdk.open_source
    except Exception as exc:
        raise OusterUnavailableError(
            "reading Ouster pcap/osf needs ouster-sdk, which is not importable "
            f"({type(exc).__name__}: {exc}); {OUSTER_INSTALL_HINT}"
        ) from None
    return open_source, core


def read_ouster(
    path: str | Path,
    *,
    meta: str | Path | None = None,
    index: int = 0,
    frame_id: str | None = None,
) -> PointCloud:
    """Read scan ``index`` of an Ouster ``.pcap`` (``meta`` = its ``.json``; found beside it
    by ouster-sdk when omitted) or ``.osf`` recording.

    Raises:
        OusterUnavailableError, EmptyCloudFileError, CloudTopicError (index beyond the scans),
        CloudError (ouster-sdk cannot open the file or its metadata).
    """
    p = Path(path)
    if p.stat().st_size == 0:
        raise EmptyCloudFileError(f"{p}: file is empty")
    if index < 0:
        raise CloudError(f"{p}: scan index must be >= 0, got {index}")
    open_source, core = import_ouster()
    kwargs: dict[str, Any] = {}
    if meta is not None:
        kwargs["meta"] = [str(meta)]
    try:
        src = open_source(str(p), **kwargs)
    except Exception as exc:
        raise CloudError(
            f"{p}: ouster-sdk cannot open the recording ({exc}); a pcap needs its sensor metadata "
            "(meta=path/to/sensor.json, or a .json beside it)"
        ) from None
    try:
        info = src.sensor_info[0]
        frame = None
        count = 0
        for k, frames in enumerate(src):
            count = k + 1
            if k == index:
                frame = frames[0]
                break
        if frame is None:
            raise CloudTopicError(
                f"{p}: scan index {index} is out of range; the recording holds {count} scans"
            )
        rng = np.asarray(frame.field(core.ChanField.RANGE))
        xyz = np.asarray(core.XYZLut(info)(rng))
        xyz = np.asarray(core.destagger(info, xyz), dtype=np.float32)
        rng_d = np.asarray(core.destagger(info, rng))
        h, w = rng_d.shape
        fields: dict[str, Any] = {"range": rng_d.reshape(-1).astype(np.uint32)}
        present = {str(f) for f in frame.fields}
        for chan, name in _FIELDS.items():
            if chan in present:
                img = np.asarray(core.destagger(info, np.asarray(frame.field(getattr(core.ChanField, chan)))))
                fields[name] = img.reshape(-1)
        ts = np.asarray(frame.timestamp, dtype=np.int64)
        valid = ts[ts > 0]
        t0 = int(valid[0]) if valid.size else 0
        col_t = np.where(ts > 0, ts - t0, 0).astype(np.uint32)
        fields["t"] = np.asarray(core.destagger(info, np.tile(col_t, (h, 1)))).reshape(-1)
        stamp_ns = t0 or None
    finally:
        close = getattr(src, "close", None)
        if close is not None:
            close()
    pts = xyz.reshape(-1, 3).copy()
    pts[fields["range"] == 0] = np.nan
    inten_src = fields.get("signal", fields.get("reflectivity"))
    return PointCloud.from_columns(
        pts,
        intensity=None if inten_src is None else np.asarray(inten_src, dtype=np.float32),
        ring=np.repeat(np.arange(h, dtype=np.int32), w),
        shape=(h, w),
        fields={k: np.ascontiguousarray(v) for k, v in fields.items()},
        frame_id=frame_id or "os_sensor",
        stamp_ns=stamp_ns,
    )
