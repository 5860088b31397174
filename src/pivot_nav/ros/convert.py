"""rclpy messages <-> pivot-nav types: PointCloud2, Odometry, OccupancyGrid, Path, markers, Twist.

PointCloud2 decoding follows the field-layout rules of :mod:`pivot_nav.cloud.ros` (a numpy
structured dtype built from ``fields``, ``point_step`` and endianness, viewed over ``data``
without a copy per point) with column-wise checks fast enough for every scan of a running
robot. Encoding builds the byte buffer with numpy.
"""

from __future__ import annotations

import array
import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from numpy.typing import NDArray
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from pivot_nav.cloud import PointCloud
from pivot_nav.cloud.ros import POINTFIELD_DTYPES, pointcloud2_dtype
from pivot_nav.costmap import Costmap
from pivot_nav.errors import CloudError
from pivot_nav.jsonable import json_default
from pivot_nav.transforms import pose_to_matrix

__all__ = [
    "REGION_COLOURS",
    "check_cloud_layout",
    "cloud_from_msg",
    "cloud_to_msg",
    "costmap_to_msg",
    "event_json",
    "header",
    "odom_pose",
    "path_from_msg",
    "path_to_msg",
    "quaternion_from_yaw",
    "region_label",
    "regions_to_markers",
    "sensor_pose",
    "stamp_ns",
    "twist_msg",
]

_NUMPY_TO_POINTFIELD = {np.dtype(v).str[1:]: k for k, v in POINTFIELD_DTYPES.items()}
_INTENSITY_NAMES = ("intensity", "i", "reflectivity", "signal")
_RING_NAMES = ("ring", "channel", "laser_id")

#: Marker colours (r, g, b) of the three assessment classes.
REGION_COLOURS: dict[str, tuple[float, float, float]] = {
    "clear": (0.1, 0.8, 0.2),
    "caution": (1.0, 0.65, 0.0),
    "no-go": (0.9, 0.1, 0.1),
}


def stamp_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def header(t_ns: int, frame_id: str) -> Header:
    """A ``std_msgs/Header`` at ``t_ns``."""
    return Header(
        stamp=Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000)), frame_id=frame_id
    )


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Quaternion of a rotation by ``yaw`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


# ----------------------------------------------------------------------------- PointCloud2
def check_cloud_layout(msg: Any, *, source: str = "points") -> tuple[np.dtype[Any], int]:
    """Validate a PointCloud2's layout without touching its points: (point dtype, row_step).

    Raises:
        CloudError: x, y or z missing, unknown datatype, ``point_step`` that does not hold the
            fields, or ``data`` shorter than ``height * row_step``.
    """
    h, w = int(msg.height), int(msg.width)
    dtype = pointcloud2_dtype(msg, source)
    names = dtype.names or ()
    missing = [k for k in ("x", "y", "z") if k not in names]
    if missing:
        raise CloudError(f"{source}: PointCloud2 lacks fields {missing}; it has {list(names)}")
    step = int(msg.point_step)
    row_step = max(int(msg.row_step), w * step)
    size, need = len(msg.data), h * row_step
    if h < 0 or w < 0 or size < need or (h * w == 0 and size):
        raise CloudError(
            f"{source}: PointCloud2 data is truncated ({size} bytes, expected {need} for {h} x {w} points)"
        )
    return dtype, row_step


def cloud_from_msg(msg: Any, *, source: str = "points") -> PointCloud:
    """Decode a ``sensor_msgs/PointCloud2`` (any layout with x, y, z; organised or not).

    The same rules as :func:`pivot_nav.cloud.ros.decode_pointcloud2` (intensity from
    intensity/i/reflectivity/signal, ring from ring/channel/laser_id, other scalar fields kept;
    organised clouds keep NaN for no return, all-zero points count as no return; unorganised
    clouds drop non-finite points), with column-wise checks that keep a 128x1024 scan in a
    few milliseconds.

    Raises:
        CloudError: x, y or z missing, unknown datatype, ``point_step`` that does not hold the
            fields, or ``data`` shorter than ``height * row_step``.
    """
    dtype, row_step = check_cloud_layout(msg, source=source)
    h, w, step = int(msg.height), int(msg.width), int(msg.point_step)
    names = dtype.names or ()
    data = np.frombuffer(msg.data, dtype=np.uint8) if len(msg.data) else np.zeros(0, np.uint8)
    if row_step == w * step:
        pts = data[: h * w * step].view(dtype)
    else:
        pts = (
            np.ascontiguousarray(data[: h * row_step].reshape(h, row_step)[:, : w * step])
            .reshape(-1)
            .view(dtype)
        )
    n = h * w
    xyz = np.empty((n, 3), dtype=np.float32)
    xyz[:, 0], xyz[:, 1], xyz[:, 2] = pts["x"], pts["y"], pts["z"]
    x, y, z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    bad = ~(np.isfinite(x) & np.isfinite(y) & np.isfinite(z))
    organised = h > 1
    if organised:
        bad |= (x == 0) & (y == 0) & (z == 0)  # drivers write no-return as zeros
    inten = next((pts[k].astype(np.float32) for k in _INTENSITY_NAMES if k in names), None)
    if inten is not None:
        inten[~np.isfinite(inten)] = 0.0
    ring = next((pts[k].astype(np.int32) for k in _RING_NAMES if k in names), None)
    extra = {k: np.array(pts[k]) for k in names if k not in ("x", "y", "z") and pts[k].ndim == 1}
    n_bad = int(np.count_nonzero(bad))
    if n_bad and organised:
        xyz[bad] = np.nan
    elif n_bad:
        keep = ~bad
        xyz = xyz[keep]
        inten = None if inten is None else inten[keep]
        ring = None if ring is None else ring[keep]
        extra = {k: v[keep] for k, v in extra.items()}
    return PointCloud(
        xyz=xyz,
        intensity=inten,
        ring=ring,
        shape=(h, w) if organised else None,
        fields=extra,
        frame_id=str(msg.header.frame_id) or "lidar",
        stamp_ns=stamp_ns(msg.header.stamp),
        dropped_nonfinite=n_bad,
    )


def cloud_to_msg(
    cloud: PointCloud, *, t_ns: int, frame_id: str, extra_fields: Sequence[str] | None = None
) -> PointCloud2:
    """Encode a cloud as ``sensor_msgs/PointCloud2``: x, y, z, intensity (float32), ring (uint16), extras.

    ``extra_fields`` are taken from ``cloud.fields`` (all of them when None) with their own
    dtype (float32 when PointField cannot carry it). Organised clouds keep (H, W) with NaN.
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
    for name in tuple(cloud.fields) if extra_fields is None else extra_fields:
        values = np.asarray(cloud.fields[name])
        if values.dtype.str[1:] not in _NUMPY_TO_POINTFIELD:
            values = values.astype(np.float32)
        cols.append((name, values))
    dtype = np.dtype([(n, "<" + v.dtype.str[1:]) for n, v in cols])
    arr = np.empty(len(cloud), dtype=dtype)
    for n, v in cols:
        arr[n] = v
    layout: dict[str, Any] = dict(dtype.fields or {})
    h, w = cloud.shape if cloud.shape is not None else (1, len(cloud))
    msg = PointCloud2()
    msg.header = header(t_ns, frame_id)
    msg.height, msg.width = int(h), int(w)
    msg.fields = [
        PointField(
            name=n, offset=int(layout[n][1]), datatype=_NUMPY_TO_POINTFIELD[layout[n][0].str[1:]], count=1
        )
        for n, _ in cols
    ]
    msg.is_bigendian = False
    msg.point_step = int(dtype.itemsize)
    msg.row_step = int(dtype.itemsize * w)
    msg.data = array.array("B", arr.tobytes())
    msg.is_dense = cloud.shape is None
    return msg


# ----------------------------------------------------------------------------- odometry
def odom_pose(msg: Odometry) -> NDArray[np.float64]:
    """(x, y, z, roll, pitch, yaw) of the child frame in the odometry frame.

    Raises:
        CloudError: never; a non-finite or zero quaternion gives NaN (the caller rejects it).
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not math.isfinite(n):
        return np.full(6, np.nan)
    x, y, z, w = x / n, y / n, z / n, w / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([float(p.x), float(p.y), float(p.z), roll, pitch, yaw])


def sensor_pose(base6: NDArray[np.float64], mount: NDArray[np.float64]) -> NDArray[np.float64]:
    """4x4 LiDAR pose in odom from the base pose (6-vector) and the mount in base_link (4x4)."""
    return np.asarray(pose_to_matrix(base6) @ mount, dtype=np.float64)


# ----------------------------------------------------------------------------- outputs
def twist_msg(v: float, omega: float, *, stamped: bool, t_ns: int, frame_id: str) -> Twist | TwistStamped:
    """A ``Twist`` (or ``TwistStamped`` in ``frame_id``) with forward speed and yaw rate."""
    tw = Twist()
    tw.linear.x = float(v)
    tw.angular.z = float(omega)
    if not stamped:
        return tw
    return TwistStamped(header=header(t_ns, frame_id), twist=tw)


def costmap_to_msg(costmap: Costmap, *, t_ns: int, frame_id: str) -> OccupancyGrid:
    """``nav_msgs/OccupancyGrid`` of a costmap (Nav2 values: 0..100, -1 unknown)."""
    grid = OccupancyGrid()
    grid.header = header(t_ns, frame_id)
    h, w = costmap.shape
    grid.info.map_load_time = grid.header.stamp
    grid.info.resolution = float(costmap.resolution)
    grid.info.width, grid.info.height = int(w), int(h)
    grid.info.origin.position.x = float(costmap.origin[0])
    grid.info.origin.position.y = float(costmap.origin[1])
    grid.info.origin.orientation.w = 1.0
    grid.data = array.array("b", np.ascontiguousarray(costmap.to_occupancy_grid()).tobytes())
    return grid


def path_to_msg(xy: Any, yaw: Any, *, t_ns: int, frame_id: str) -> PathMsg:
    """``nav_msgs/Path`` through the (N, 2) points with headings ``yaw`` (zeros when None)."""
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    yaws = np.zeros(len(pts)) if yaw is None else np.asarray(yaw, dtype=np.float64).reshape(-1)
    msg = PathMsg()
    msg.header = header(t_ns, frame_id)
    for (x, y), a in zip(pts, yaws, strict=False):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose = Pose(
            position=Point(x=float(x), y=float(y), z=0.0), orientation=quaternion_from_yaw(float(a))
        )
        msg.poses.append(ps)
    return msg


def path_from_msg(msg: PathMsg) -> NDArray[np.float64]:
    """(N, 2) positions of a ``nav_msgs/Path``."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=np.float64).reshape(
        -1, 2
    )


def regions_to_markers(
    records: Sequence[Any], *, t_ns: int, frame_id: str, ns: str = "pivot_regions"
) -> MarkerArray:
    """One closed line strip per assessed region (coloured clear/caution/no-go) and one text label.

    The label holds the class, tau and the three scores (power, vibration, slip), or the
    regions a reused answer came from; cells that inherited a region's answer by propagation
    are a POINTS marker in namespace ``<ns>_inherited``. A DELETEALL marker first clears
    regions that were forgotten.
    """
    out = MarkerArray()
    clear_all = Marker()
    clear_all.header = header(t_ns, frame_id)
    clear_all.ns = ns
    clear_all.action = Marker.DELETEALL
    out.markers.append(clear_all)
    for k, rec in enumerate(records):
        r, g, b = REGION_COLOURS.get(str(rec.cls), REGION_COLOURS["no-go"])
        colour = ColorRGBA(r=r, g=g, b=b, a=1.0)
        poly = np.asarray(rec.polygon, dtype=np.float64).reshape(-1, 2)
        line = Marker()
        line.header = header(t_ns, frame_id)
        line.ns, line.id, line.type, line.action = ns, 2 * k, Marker.LINE_STRIP, Marker.ADD
        line.pose.orientation.w = 1.0
        line.scale.x = 0.08
        line.color = colour
        line.points = [Point(x=float(x), y=float(y), z=0.05) for x, y in np.vstack([poly, poly[:1]])]
        out.markers.append(line)
        text = Marker()
        text.header = line.header
        text.ns, text.id, text.type, text.action = ns, 2 * k + 1, Marker.TEXT_VIEW_FACING, Marker.ADD
        cx, cy = (float(v) for v in poly.mean(axis=0))
        text.pose.position = Point(x=cx, y=cy, z=1.2)
        text.pose.orientation.w = 1.0
        text.scale.z = 0.35
        text.color = colour
        text.text = region_label(rec)
        out.markers.append(text)
        inherited = getattr(rec, "inherited_xy", None)
        if inherited is not None and len(inherited):
            # The cells that took this answer by propagation (docs/navigation.md), as squares.
            cells = Marker()
            cells.header = line.header
            cells.ns, cells.id, cells.type, cells.action = f"{ns}_inherited", k, Marker.POINTS, Marker.ADD
            cells.pose.orientation.w = 1.0
            res = float(getattr(rec, "resolution", 0.2))
            cells.scale.x = cells.scale.y = 0.5 * res
            cells.color = ColorRGBA(r=r, g=g, b=b, a=0.5)
            xy = np.asarray(inherited, dtype=np.float64).reshape(-1, 2)
            cells.points = [Point(x=float(x), y=float(y), z=0.03) for x, y in xy]
            out.markers.append(cells)
    return out


def region_label(rec: Any) -> str:
    """The text shown over a region: id, class, tau and the three scores."""
    head = f"{rec.region_id} {rec.cls} tau={float(rec.tau):.2f}"
    reused = getattr(rec, "reused_from", None)
    inherited = getattr(rec, "inherited_xy", None)
    tail = f" +{len(inherited)} cells inherited" if inherited is not None and len(inherited) else ""
    if reused:
        return f"{head} reused from {', '.join(reused)}{tail}"
    if rec.scores is None:
        return f"{head} (assessor failed)"
    p, v, s = rec.scores
    return f"{head} P={p:.2f} V={v:.2f} S={s:.2f}{tail}"


def event_json(obj: dict[str, Any]) -> str:
    """One event as compact JSON (numpy values converted)."""
    return json.dumps(obj, default=json_default, separators=(",", ":"))
