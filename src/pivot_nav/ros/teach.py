"""``pivot ros teach``: record the taught path from odometry while a person drives.

The first half of teach and repeat: node ``pivot_teach`` subscribes to ``odom`` and appends the
robot's position to a CSV (``x,y``) every ``step`` metres of driving, flushing each row so an
interrupted drive keeps what was recorded. The file is what ``pivot ros run --taught-path`` reads.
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
    """Appends an odometry position to ``out`` whenever the robot is ``step`` m from the last one.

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
        self._last: tuple[float, float] | None = None
        self._lock = threading.Lock()
        # Best effort matches any publisher; a deep queue keeps 100 Hz odometry while the host is busy.
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(Odometry, cfg.ros.odom_topic, self._on_odom, qos)

    def _on_odom(self, msg: Odometry) -> None:
        x, y = float(msg.pose.pose.position.x), float(msg.pose.pose.position.y)
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        with self._lock:
            if self._last is not None:
                d = math.hypot(x - self._last[0], y - self._last[1])
                if d < self.step:
                    return
                self.length_m += d
            self._last = (x, y)
            self.points.append((x, y))
            self._writer.writerow([f"{x:.3f}", f"{y:.3f}"])
            self._out.flush()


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
