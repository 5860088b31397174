"""``sensor_msgs/PointCloud2`` messages from ROS 1 and ROS 2 bags (sqlite3, mcap).

One message is chosen by ``topic`` (required when the bag holds several point-cloud topics),
then ``index`` (position on that topic, negative counts from the end) or ``time`` (the message
whose bag time is nearest: ``int`` nanoseconds or ``float`` seconds).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.errors import CloudTopicError, EmptyCloudFileError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.cloud.ros import decode_pointcloud2
from pivot_nav.errors import BagError, CloudError

__all__ = ["ODOMETRY_TYPES", "POINTCLOUD2_TYPES", "read_bag_cloud", "read_bag_scans"]

POINTCLOUD2_TYPES = ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2")


def read_bag_cloud(
    path: str | Path,
    *,
    topic: str | None = None,
    index: int | None = None,
    time: float | int | None = None,
    frame_id: str | None = None,
) -> PointCloud:
    """Decode one PointCloud2 message of a bag (see the module doc for the selection).

    Raises:
        CloudTopicError: the topic is missing, has another type, is ambiguous, or the index/time
            selects no message (the message lists the bag's topics and types).
        CloudError: the bag cannot be opened or the message is malformed.
    """
    from pivot_nav.io import find_topic, open_bag

    p = Path(path)
    if index is not None and time is not None:
        raise CloudError(f"{p}: give index= or time=, not both")
    if p.is_file() and p.stat().st_size == 0:
        raise EmptyCloudFileError(f"{p}: file is empty")
    try:
        with open_bag(p) as reader:
            try:
                conns = find_topic(reader, POINTCLOUD2_TYPES, topic, what="point clouds")
            except BagError as exc:
                raise CloudTopicError(f"{p}: {exc}") from None
            name = conns[0].topic
            total = sum(int(c.msgcount) for c in conns)
            if total == 0:
                raise CloudTopicError(f"{p}: topic {name!r} holds no messages")
            chosen: tuple[Any, bytes] | None = None
            if time is not None:
                t_ns = int(time) if isinstance(time, int) else round(float(time) * 1e9)
                best = None
                for conn, stamp, raw in reader.messages(connections=conns):
                    d = abs(int(stamp) - t_ns)
                    if best is None or d < best:
                        best, chosen = d, (conn, raw)
            else:
                i = 0 if index is None else int(index)
                if i < -total or i >= total:
                    raise CloudTopicError(
                        f"{p}: index {i} is out of range; topic {name!r} holds {total} messages"
                    )
                i %= total
                for k, (conn, _stamp, raw) in enumerate(reader.messages(connections=conns)):
                    if k == i:
                        chosen = (conn, raw)
                        break
            if chosen is None:
                raise CloudTopicError(f"{p}: no message selected on {name!r}")
            conn, raw = chosen
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise CloudError(f"{p}: cannot decode a {conn.msgtype} message on {name!r}: {exc}") from None
    except BagError as exc:
        if isinstance(exc, CloudError):
            raise
        raise CloudError(str(exc)) from None
    cloud = decode_pointcloud2(msg, source=f"{p}:{name}")
    return cloud if frame_id is None else dataclasses.replace(cloud, frame_id=frame_id)


ODOMETRY_TYPES = ("nav_msgs/msg/Odometry", "nav_msgs/Odometry")


def read_bag_scans(
    path: str | Path,
    *,
    topic: str | None = None,
    index: int = -1,
    count: int = 1,
    odom_topic: str | None = None,
) -> tuple[list[PointCloud], NDArray[np.float64], NDArray[np.float64]]:
    """The ``count`` scans on a PointCloud2 topic up to the one at ``index`` (negative counts
    from the end), with the bag's odometry.

    Returns:
        (the scans, oldest first, each with its header stamp; the odometry's times (N,) in s,
        from the message headers; its poses (N, 6): x, y, z, roll, pitch, yaw of the child
        frame in odom).

    Raises:
        CloudTopicError: no such point-cloud or odometry topic (the message lists the bag's
            topics), the index is out of range (it names the valid range), ``count`` < 1, or
            the bag holds no odometry message.
        CloudError: the bag cannot be opened or a message is malformed.
    """
    from pivot_nav.io import find_topic, open_bag

    p = Path(path)
    if count < 1:
        raise CloudTopicError(f"{p}: the number of scans to fuse must be at least 1, got {count}")
    clouds: list[PointCloud] = []
    try:
        with open_bag(p) as reader:
            try:
                conns = find_topic(reader, POINTCLOUD2_TYPES, topic, what="point clouds")
                odom = find_topic(reader, ODOMETRY_TYPES, odom_topic, what="odometry")
            except BagError as exc:
                raise CloudTopicError(f"{p}: {exc}") from None
            name = conns[0].topic
            total = sum(int(c.msgcount) for c in conns)
            if not -total <= index < total:
                raise CloudTopicError(
                    f"{p}: index {index} is out of range; topic {name!r} holds {total} messages "
                    f"(accepted: {-total}..{total - 1})"
                )
            last = index % total
            first = max(0, last - count + 1)
            chosen: list[tuple[Any, bytes]] = []
            for k, (conn, _stamp, raw) in enumerate(reader.messages(connections=conns)):
                if k >= first:
                    chosen.append((conn, raw))
                if k >= last:
                    break
            for conn, raw in chosen:
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as exc:
                    raise CloudError(
                        f"{p}: cannot decode a {conn.msgtype} message on {name!r}: {exc}"
                    ) from None
                clouds.append(decode_pointcloud2(msg, source=f"{p}:{name}"))
            times: list[float] = []
            poses: list[list[float]] = []
            for conn, stamp, raw in reader.messages(connections=odom):
                msg = reader.deserialize(raw, conn.msgtype)
                st = getattr(msg.header, "stamp", None)
                t_ns = int(stamp) if st is None else int(st.sec) * 1_000_000_000 + int(st.nanosec)
                pose = _odom_pose(msg)
                if np.isfinite(pose).all():
                    times.append(t_ns * 1e-9)
                    poses.append(pose)
    except BagError as exc:
        if isinstance(exc, CloudError):
            raise
        raise CloudError(str(exc)) from None
    if not times:
        raise CloudTopicError(f"{p}: the odometry topic {odom[0].topic!r} holds no valid message")
    t = np.asarray(times)
    order = np.argsort(t, kind="stable")
    return clouds, t[order], np.asarray(poses, dtype=np.float64)[order]


def _odom_pose(msg: Any) -> list[float]:
    """(x, y, z, roll, pitch, yaw) of an Odometry message (NaN for a zero quaternion)."""
    import math

    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0 or not math.isfinite(n):
        return [math.nan] * 6
    x, y, z, w = x / n, y / n, z / n, w / n
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return [float(p.x), float(p.y), float(p.z), roll, pitch, yaw]
