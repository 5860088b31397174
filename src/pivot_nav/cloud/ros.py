"""``sensor_msgs/PointCloud2`` <-> :class:`PointCloud`, for any field layout.

Decoding builds a numpy structured dtype from the message's ``fields`` (offsets, datatypes,
counts, endianness), so driver layouts such as ouster-ros (x, y, z, intensity, t,
reflectivity, ring, ambient, range) decode without copies per point. Clouds with
``height > 1`` are organised (H, W).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.errors import CloudError

__all__ = [
    "POINTFIELD_DTYPES",
    "decode_pointcloud2",
    "encode_pointcloud2",
    "make_header",
    "pointcloud2_dtype",
]

# sensor_msgs/PointField datatype constants -> numpy kind.
POINTFIELD_DTYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_NUMPY_TO_POINTFIELD = {np.dtype(v).str[1:]: k for k, v in POINTFIELD_DTYPES.items()}
_INTENSITY_NAMES = ("intensity", "i", "reflectivity", "signal")
_RING_NAMES = ("ring", "channel", "laser_id")


def pointcloud2_dtype(msg: Any, source: str) -> np.dtype[Any]:
    """The structured dtype of one point of a PointCloud2 (rosbags' or rclpy's message alike).

    Raises:
        CloudError: an unknown field datatype, a non-positive ``point_step``, or fields that do
            not fit ``point_step``.
    """
    order = ">" if bool(msg.is_bigendian) else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if int(f.datatype) not in POINTFIELD_DTYPES:
            raise CloudError(
                f"{source}: PointCloud2 field {f.name!r} has unknown datatype {f.datatype}; "
                f"accepted: {sorted(POINTFIELD_DTYPES)}"
            )
        if f.name in names:
            continue
        base = order + POINTFIELD_DTYPES[int(f.datatype)]
        count = max(1, int(f.count))
        names.append(str(f.name))
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(int(f.offset))
    if int(msg.point_step) <= 0:
        raise CloudError(f"{source}: PointCloud2 point_step must be positive, got {msg.point_step}")
    try:
        return np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": int(msg.point_step)}
        )
    except ValueError as exc:
        raise CloudError(
            f"{source}: PointCloud2 fields do not fit point_step={msg.point_step}: {exc}"
        ) from None


def decode_pointcloud2(msg: Any, *, source: str = "PointCloud2") -> PointCloud:
    """Decode a ``sensor_msgs/PointCloud2`` message object into a :class:`PointCloud`.

    Raises:
        CloudError: x, y or z is missing, a datatype is unknown, or the data is truncated.
    """
    dtype = pointcloud2_dtype(msg, source)
    missing = [k for k in ("x", "y", "z") if k not in (dtype.names or ())]
    if missing:
        raise CloudError(f"{source}: PointCloud2 lacks fields {missing}; it has {list(dtype.names or ())}")
    h, w = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if row_step < w * step:
        row_step = w * step
    need = h * row_step
    if data.size < need or (h * w == 0 and data.size):
        raise CloudError(
            f"{source}: PointCloud2 data is truncated ({data.size} bytes, expected {need} "
            f"for {h} x {w} points)"
        )
    rows = data[:need].reshape(h, row_step)[:, : w * step]
    pts = np.ascontiguousarray(rows).reshape(-1).view(dtype)
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], axis=1).astype(np.float32)
    inten = next((pts[n].astype(np.float32) for n in _INTENSITY_NAMES if n in (dtype.names or ())), None)
    ring = next((pts[n].astype(np.int32) for n in _RING_NAMES if n in (dtype.names or ())), None)
    extra = {
        n: np.asarray(pts[n]).copy()
        for n in (dtype.names or ())
        if n not in ("x", "y", "z") and pts[n].ndim == 1
    }
    stamp = getattr(msg.header, "stamp", None)
    stamp_ns = None if stamp is None else int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    shape = (h, w) if h > 1 else None
    if shape is not None:
        # Drivers report no-return as zeros or NaN; organised clouds keep them as NaN.
        zero = (xyz == 0).all(axis=1)
        if zero.any():
            xyz[zero] = np.nan
    return PointCloud.from_columns(
        xyz,
        intensity=inten,
        ring=ring,
        shape=shape,
        fields=extra,
        frame_id=str(msg.header.frame_id) or "lidar",
        stamp_ns=stamp_ns,
    )


def make_header(typestore: Any, stamp_ns: int, frame_id: str) -> Any:
    """A ``std_msgs/Header`` for the typestore's ROS version (ROS 1 headers carry ``seq``)."""
    header_t = typestore.types["std_msgs/msg/Header"]
    time_t = typestore.types["builtin_interfaces/msg/Time"]
    stamp = time_t(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
    names = {f.name for f in dataclasses.fields(header_t)}
    if "seq" in names:
        return header_t(seq=0, stamp=stamp, frame_id=frame_id)
    return header_t(stamp=stamp, frame_id=frame_id)


def encode_pointcloud2(
    cloud: PointCloud,
    typestore: Any,
    *,
    stamp_ns: int | None = None,
    frame_id: str | None = None,
    extra_fields: tuple[str, ...] | None = None,
) -> Any:
    """Encode a cloud as a ``sensor_msgs/PointCloud2`` message object of ``typestore``.

    Fields: x, y, z (float32), intensity (float32) when present, ring (uint16) when present,
    then ``extra_fields`` from ``cloud.fields`` (all of them when None) with their own dtype.
    Organised clouds keep (H, W) with NaN for no return.
    """
    cols: list[tuple[str, NDArray[Any]]] = [
        ("x", cloud.xyz[:, 0]),
        ("y", cloud.xyz[:, 1]),
        ("z", cloud.xyz[:, 2]),
    ]
    if cloud.intensity is not None:
        cols.append(("intensity", cloud.intensity.astype(np.float32)))
    if cloud.ring is not None:
        cols.append(("ring", cloud.ring.astype(np.uint16)))
    names = tuple(cloud.fields) if extra_fields is None else extra_fields
    for name in names:
        values = np.asarray(cloud.fields[name])
        if values.dtype.str[1:] not in _NUMPY_TO_POINTFIELD:
            values = values.astype(np.float32)
        cols.append((name, values))
    dtype = np.dtype([(n, "<" + v.dtype.str[1:]) for n, v in cols])
    arr = np.empty(len(cloud), dtype=dtype)
    for n, v in cols:
        arr[n] = v
    field_t = typestore.types["sensor_msgs/msg/PointField"]
    layout: dict[str, Any] = dict(dtype.fields or {})
    fields = [
        field_t(
            name=n,
            offset=int(layout[n][1]),
            datatype=_NUMPY_TO_POINTFIELD[layout[n][0].str[1:]],
            count=1,
        )
        for n, _ in cols
    ]
    h, w = cloud.shape if cloud.shape is not None else (1, len(cloud))
    msg_t = typestore.types["sensor_msgs/msg/PointCloud2"]
    return msg_t(
        header=make_header(
            typestore, stamp_ns if stamp_ns is not None else (cloud.stamp_ns or 0), frame_id or cloud.frame_id
        ),
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=dtype.itemsize,
        row_step=dtype.itemsize * w,
        data=arr.view(np.uint8).copy(),
        is_dense=cloud.shape is None,
    )
