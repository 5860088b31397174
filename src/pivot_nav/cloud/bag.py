"""``sensor_msgs/PointCloud2`` messages from ROS 1 and ROS 2 bags (sqlite3, mcap).

One message is chosen by ``topic`` (required when the bag holds several point-cloud topics),
then ``index`` (position on that topic, negative counts from the end) or ``time`` (the message
whose bag time is nearest: ``int`` nanoseconds or ``float`` seconds).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from pivot_nav.cloud.errors import CloudTopicError, EmptyCloudFileError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.cloud.ros import decode_pointcloud2
from pivot_nav.errors import BagError, CloudError

__all__ = ["POINTCLOUD2_TYPES", "read_bag_cloud"]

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
