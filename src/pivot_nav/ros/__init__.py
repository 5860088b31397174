"""The ROS 2 node of PIVOT (optional extra ``pivot-nav[ros]``).

``pivot ros run`` (:mod:`~pivot_nav.ros.node`): PointCloud2 + Odometry in, cmd_vel, the revised
costmap, the plan, region markers, state and JSON events out, ``~/resume`` and ``~/pause``
services, a watchdog. ``pivot ros teach`` (:mod:`~pivot_nav.ros.teach`) records a taught path
from odometry; ``pivot ros sim`` (:mod:`~pivot_nav.ros.simrobot`) puts the simulator on the bus
as a robot. This is the only part that imports rclpy and the ROS message packages; importing it
without them raises :class:`RosUnavailableError` naming the extra.
"""

from __future__ import annotations

import importlib
import os
from typing import Any

from pivot_nav.errors import PivotError

__all__ = ["ROS_EXTRA_HINT", "RosError", "RosUnavailableError", "prepare_transport"]

ROS_EXTRA_HINT = "pip install 'pivot-nav[ros]'"
_ROS_MODULES = (
    "rclpy",
    "sensor_msgs",
    "nav_msgs",
    "geometry_msgs",
    "std_msgs",
    "std_srvs",
    "visualization_msgs",
)


class RosError(PivotError, RuntimeError):
    """The ROS node cannot start or was given bad input (topic, taught path, parameter)."""


class RosUnavailableError(RosError, ImportError):
    """rclpy or a ROS message package is not installed."""


def _require() -> None:
    for name in _ROS_MODULES:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise RosUnavailableError(
                f"the ROS 2 node needs {name!r} ({exc}); install the extra: {ROS_EXTRA_HINT}"
            ) from None


def prepare_transport(cfg: Any) -> None:
    """Select Fast DDS's large-data transports (shared memory + TCP) unless the environment chose.

    Best-effort 1-2 MB PointCloud2 messages over the default UDP transport lost most scans on a
    busy host; ``FASTDDS_BUILTIN_TRANSPORTS=LARGE_DATA`` delivered nearly all. Must run before
    ``rclpy.init``; the LiDAR driver should run with the same setting.
    """
    if bool(cfg.ros.fastdds_large_data):
        os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "LARGE_DATA")


_require()
