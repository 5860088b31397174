"""One recorded drive: which scan each window is assessed from, its ROI, and the queries.

For window k (travelled distance [d_k-, d_k+]) the scan is the one taken closest to the point
``lookahead_m`` before d_k- (within ``scan_tolerance_m``, and before the robot reached the
window). The ROI is the strip the robot later swept over the window: the odometry track between
t_k- and t_k+, widened to the robot's width, first in the odometry frame, then in the robot frame
of the scan's pose. Scans are read in one forward pass and only those chosen are decoded, one at a
time, so a drive of any length holds at most one scan plus the queries of one batch.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.calibration.errors import ScanError
from pivot_nav.config import CalibrationConfig, GroundingConfig
from pivot_nav.grounding.clock import BagClock, TopicTimes
from pivot_nav.grounding.pipeline import Measured
from pivot_nav.grounding.windows import travelled_distance

__all__ = ["WindowScan", "plan_windows", "scan_times", "stream_queries", "swept_strip"]

POINTCLOUD2 = ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2")


@dataclass(frozen=True)
class WindowScan:
    """The scan window ``k`` is assessed from, the robot's pose then (odom) and the ROI (odom frame)."""

    k: int
    d: float
    scan_index: int
    scan_time: float
    scan_d: float
    pose: tuple[float, float, float]
    roi_world: NDArray[np.float64]

    def roi_robot(self) -> NDArray[np.float64]:
        """The ROI in the robot frame of the scan's pose."""
        from pivot_nav.transforms import to_frame2d

        return to_frame2d(self.roi_world, self.pose)


def _scan_connections(reader: Any, topic: str | None) -> list[Any]:
    from pivot_nav.errors import BagError
    from pivot_nav.io.bags import find_topic

    try:
        conns: list[Any] = find_topic(reader, POINTCLOUD2, topic, what="LiDAR scans")
    except BagError as exc:
        raise ScanError(f"{exc} (set calibration.scan_topic or --scan-topic)") from None
    return conns


def scan_times(bag: str | Path, clock: BagClock, *, topic: str | None = None) -> NDArray[np.float64]:
    """Times of every scan of ``bag`` on the bag's clock (one pass; header stamps read, no decoding).

    Raises:
        ScanError: no (or several) PointCloud2 topics, or no scan at all.
    """
    from pivot_nav.grounding.bagread import open_readable

    stack, reader = open_readable(bag, [])
    with stack:
        conns = _scan_connections(reader, topic)
        stamps: list[float] = []
        log: list[float] = []
        for _conn, t_ns, raw in reader.messages(connections=conns):
            head = bytes(raw[4:12])
            sec = int.from_bytes(head[:4], "little")
            nsec = int.from_bytes(head[4:8], "little")
            stamps.append(sec + 1e-9 * nsec)
            log.append(t_ns * 1e-9)
    if not log:
        raise ScanError(f"bag {bag}: the scan topic {conns[0].topic!r} holds no message")
    return clock.times(TopicTimes(np.asarray(stamps), np.asarray(log), True))


def swept_strip(
    track_t: NDArray[np.float64], xy: NDArray[np.float64], t0: float, t1: float, *, width: float
) -> NDArray[np.float64]:
    """(M, 2) polygon of the strip swept between t0 and t1 by a robot ``width`` wide (odom frame).

    The track points inside [t0, t1] (ends interpolated) are offset by half the width both ways
    along the normal of the window's overall heading.
    """
    inside = (track_t > t0) & (track_t < t1)
    t = np.concatenate([[t0], track_t[inside], [t1]])
    pts = np.stack([np.interp(t, track_t, xy[:, 0]), np.interp(t, track_t, xy[:, 1])], axis=1)
    heading = pts[-1] - pts[0]
    n = float(np.hypot(*heading))
    u = heading / n if n > 1e-9 else np.array([1.0, 0.0])
    normal = np.array([-u[1], u[0]]) * (0.5 * width)
    return np.concatenate([pts + normal, (pts - normal)[::-1]], axis=0)


def plan_windows(
    m: Measured,
    scan_t: NDArray[np.float64],
    cfg: CalibrationConfig,
    grounding: GroundingConfig,
    *,
    width: float,
) -> tuple[list[WindowScan], list[str]]:
    """The scan and ROI of every window of ``m`` that has a scan; notes for those without."""
    odom = m.track
    if odom is None:
        raise ScanError("the drive has no odometry track")
    xy = odom.cols("x", "y")
    xyz = odom.cols("x", "y", "z") if odom.has("z") else xy
    d = travelled_distance(xyz, min_step_m=grounding.min_step_m)
    yaw = np.unwrap(odom.col("yaw")) if odom.has("yaw") else None
    in_span = (scan_t >= odom.t[0]) & (scan_t <= odom.t[-1])
    scan_d = np.where(in_span, np.interp(scan_t, odom.t, d), np.nan)
    w = m.windows
    plans: list[WindowScan] = []
    no_scan = 0
    for k in range(len(w)):
        target = float(w.d_start[k]) - cfg.lookahead_m
        ok = np.isfinite(scan_d) & (scan_t <= w.t_start[k] + 1e-9)
        if target < -cfg.scan_tolerance_m or not ok.any():
            no_scan += 1
            continue
        gap = np.where(ok, np.abs(scan_d - target), np.inf)
        i = int(np.argmin(gap))
        if gap[i] > cfg.scan_tolerance_m:
            no_scan += 1
            continue
        ts = float(scan_t[i])
        x, y = float(np.interp(ts, odom.t, xy[:, 0])), float(np.interp(ts, odom.t, xy[:, 1]))
        if yaw is not None:
            th = float(np.interp(ts, odom.t, yaw))
        else:  # heading of the track around the scan
            j = int(np.clip(np.searchsorted(odom.t, ts), 1, len(odom) - 1))
            th = float(np.arctan2(xy[j, 1] - xy[j - 1, 1], xy[j, 0] - xy[j - 1, 0]))
        th = float((th + np.pi) % (2 * np.pi) - np.pi)
        roi = swept_strip(odom.t, xy, float(w.t_start[k]), float(w.t_end[k]), width=width)
        plans.append(WindowScan(k, float(w.d[k]), i, ts, float(scan_d[i]), (x, y, th), roi))
    notes = []
    if no_scan:
        notes.append(
            f"{no_scan} window(s) have no scan {cfg.lookahead_m:g} m before them (within "
            f"{cfg.scan_tolerance_m:g} m): no prediction"
        )
    return plans, notes


def stream_queries(
    bag: str | Path,
    plans: list[WindowScan],
    *,
    topic: str | None,
    lidar_xyz: tuple[float, float, float],
    name: str = "",
) -> Iterator[tuple[WindowScan, Any]]:
    """(plan, :class:`pivot_nav.semantic.Query`) in window order, decoding each chosen scan once.

    Only the current scan is held: the scan stream is read forward and each scan is dropped as
    soon as the windows that use it have their queries.
    """
    import dataclasses

    from pivot_nav.cloud.ros import decode_pointcloud2
    from pivot_nav.grounding.bagread import open_readable
    from pivot_nav.semantic import Query

    by_scan: dict[int, list[WindowScan]] = {}
    for p in plans:
        by_scan.setdefault(p.scan_index, []).append(p)
    if not by_scan:
        return
    last = max(by_scan)
    offset = np.asarray(lidar_xyz, dtype=np.float32)
    stack, reader = open_readable(bag, [])
    with stack:
        conns = _scan_connections(reader, topic)
        for i, (conn, _t, raw) in enumerate(reader.messages(connections=conns)):
            if i > last:
                break
            if i not in by_scan:
                continue
            cloud = decode_pointcloud2(
                reader.deserialize(raw, conn.msgtype), source=f"{bag}:{conn.topic}#{i}"
            )
            robot = dataclasses.replace(cloud, xyz=cloud.xyz + offset)
            for p in by_scan.pop(i):
                yield p, Query(robot, roi_polygon=p.roi_robot(), pose=p.pose, region_id=f"{name}:w{p.k}")
            del robot, cloud
