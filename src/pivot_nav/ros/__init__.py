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

__all__ = ["FASTDDS_SHM_PROFILE", "ROS_EXTRA_HINT", "RosError", "RosUnavailableError", "prepare_transport"]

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


FASTDDS_SHM_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pivot_shm</transport_id>
      <type>SHM</type>
      <segment_size>67108864</segment_size>
      <port_queue_capacity>1024</port_queue_capacity>
      <healthy_check_timeout_ms>5000</healthy_check_timeout_ms>
      <maxMessageSize>4194304</maxMessageSize>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>pivot_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pivot_large_scans" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pivot_shm</transport_id>
        <transport_id>pivot_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""
"""Fast DDS profile of ``ros.fastdds_transport = "shm"``: a 64 MB shared-memory segment (room for
dozens of 2 MB scans held by slow readers), a 5 s port health check (a busy host is not a dead
reader), UDP beside it for other hosts."""


def prepare_transport(cfg: Any, *, profile_dir: str | os.PathLike[str] | None = None) -> str | None:
    """Choose Fast DDS's transports for 1-2 MB scans before ``rclpy.init`` (see ``ros.fastdds_transport``).

    Over Fast DDS's default transports best-effort 64x1024 scans were mostly lost on this kind of
    host; a large shared-memory segment delivered them with p95 ~15 ms, LARGE_DATA with ~20-45 ms.
    Nothing changes when the environment already names a profile or builtin transports. The LiDAR
    driver must run with the same profile (the sender's segment carries the message).

    Returns:
        the profile file written (``"shm"``), or None.
    """
    mode = str(cfg.ros.fastdds_transport)
    if (
        mode == "default"
        or "FASTDDS_DEFAULT_PROFILES_FILE" in os.environ
        or "FASTDDS_BUILTIN_TRANSPORTS" in os.environ
    ):
        return None
    if mode == "large-data":
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = "LARGE_DATA"
        return None
    import tempfile
    from pathlib import Path

    folder = Path(profile_dir) if profile_dir is not None else Path(tempfile.gettempdir())
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "pivot_fastdds_shm.xml"
    path.write_text(FASTDDS_SHM_PROFILE, encoding="utf-8")
    os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = str(path)
    return str(path)


_require()
