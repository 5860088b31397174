"""``pivot ros teach``: record the taught path from odometry while a person drives.

The first half of teach and repeat: node ``pivot_teach`` subscribes to ``odom`` and appends the
robot's position to a CSV (``x,y``) every ``step`` metres of driving (straight-line distance
from the last point; where odometry samples were lost, the points are placed on the segment
between the samples either side), flushing each row so an interrupted drive keeps what was
recorded. The file is what ``pivot ros run --taught-path`` reads.
"""

from __future__ import annotations

import csv
import math
import threading
from pathlib import Path
from typing import Any, TextIO

from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from pivot_nav.config import PivotConfig
from pivot_nav.ros import RosError, prepare_transport

__all__ = ["TeachRecorder", "run_teach_node"]


class TeachRecorder(Node):
    """Appends a point to ``out`` each time the robot is ``step`` m from the last one recorded.

    Args:
        cfg: configuration (``ros.odom_topic``).
        out: CSV file to write (a header ``x,y`` first).
        step: spacing of the recorded points (m).
        context: rclpy context.
    """

    def __init__(self, cfg: PivotConfig, *, out: TextIO, step: float, context: Any = None) -> None:
        super().__init__("pivot_teach", context=context)
        if not (math.isfinite(step) and step > 0):
            raise RosError(f"--step must be a positive number of metres, got {step}")
        self.step = float(step)
        self._writer = csv.writer(out)
        self._out = out
        self._writer.writerow(["x", "y"])
        out.flush()
        self.points: list[tuple[float, float]] = []
        self.length_m = 0.0
        self._last: tuple[float, float] | None = None  # the last point recorded
        self._prev: tuple[float, float] | None = None  # the last odometry sample
        self._lock = threading.Lock()
        # Best effort matches any publisher; a deep queue (10 s of 100 Hz odometry) rides out a busy host.
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(Odometry, cfg.ros.odom_topic, self._on_odom, qos)

    def _on_odom(self, msg: Odometry) -> None:
        x, y = float(msg.pose.pose.position.x), float(msg.pose.pose.position.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        with self._lock:
            prev, self._prev = self._prev, (x, y)
            if self._last is None or prev is None:
                self._record(x, y)
                return
            # Every ``step`` m along the drive, also where odometry samples were lost (a best-effort
            # transport under load): the points missed lie on the segment from the previous sample.
            while math.hypot(x - self._last[0], y - self._last[1]) >= self.step:
                self._record(*_at_distance(self._last, prev, (x, y), self.step))
                prev = self._last

    def _record(self, x: float, y: float) -> None:
        if self._last is not None:
            self.length_m += math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        self.points.append((x, y))
        self._writer.writerow([f"{x:.3f}", f"{y:.3f}"])
        self._out.flush()


def _at_distance(
    c: tuple[float, float], a: tuple[float, float], b: tuple[float, float], r: float
) -> tuple[float, float]:
    """The point of segment a-b at distance ``r`` from ``c`` nearest to b's end (|c-a| < r <= |c-b|)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    fx, fy = a[0] - c[0], a[1] - c[1]
    qa = dx * dx + dy * dy
    if qa <= 0.0:
        return b
    qb = 2.0 * (fx * dx + fy * dy)
    qc = fx * fx + fy * fy - r * r
    t = (-qb + math.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
    t = min(max(t, 0.0), 1.0)
    return a[0] + t * dx, a[1] + t * dy


def run_teach_node(cfg: PivotConfig, *, out: Path, step: float, ros_args: list[str]) -> TeachRecorder:
    """Record ``out`` until SIGINT/SIGTERM; returns the recorder (points, length)."""
    import signal

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from pivot_nav.ros.node import spin_until_stopped

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    prepare_transport(cfg)
    rclpy.init(args=["pivot", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="", encoding="utf-8") as fh:
        node = TeachRecorder(cfg, out=fh, step=step)
        try:
            spin_until_stopped(node, threads=2, stop=stop)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return node
