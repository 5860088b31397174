"""ROS 2 node settings: topic names, command rate, watchdog, sensor mount (the ``ros`` part)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from pivot_nav.config.base import Section

__all__ = ["RosConfig"]


class RosConfig(Section):
    """What ``pivot ros run|teach|sim`` subscribe to and publish, and how the node guards the robot.

    Topic names are relative (resolved in the node's namespace, remappable with ``--ros-args -r``);
    names starting with ``~/`` are private to the node.
    """

    node_name: str = Field("pivot_navigator", description="Name of the navigator node.")
    points_topic: str = Field("points", description="sensor_msgs/PointCloud2 input (sensor-data QoS).")
    odom_topic: str = Field("odom", description="nav_msgs/Odometry input (pose of base_link in odom).")
    taught_path_topic: str = Field(
        "taught_path",
        description="nav_msgs/Path input (transient local, latched) used when no --taught-path CSV is given.",
    )
    cmd_vel_topic: str = Field("cmd_vel", description="geometry_msgs/Twist (or TwistStamped) output.")
    cmd_vel_stamped: bool = Field(
        False,
        description="Publish geometry_msgs/TwistStamped on cmd_vel (Nav2 from Jazzy on) instead of Twist.",
    )
    cmd_rate_hz: float = Field(
        20.0, gt=0, le=200, description="Rate of the cmd_vel timer (Hz); a command also follows each scan."
    )
    stale_after_s: float = Field(
        0.5, gt=0, description="Watchdog: zero cmd_vel when the last scan or odometry is older than this (s)."
    )
    odom_frame: str = Field("odom", description="Frame of the costmap, plan and region markers.")
    base_frame: str = Field("base_link", description="Robot frame (frame of TwistStamped).")
    sensor_xyz: tuple[float, float, float] = Field(
        (0.25, 0.0, 0.95), description="LiDAR origin in base_link (m); base_link lies on the ground."
    )
    sensor_rpy: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="LiDAR orientation in base_link, roll, pitch, yaw (rad)."
    )
    fastdds_transport: Literal["shm", "large-data", "default"] = Field(
        "shm",
        description="Fast DDS transports, unless FASTDDS_DEFAULT_PROFILES_FILE or FASTDDS_BUILTIN_TRANSPORTS "
        "is set: 'shm' writes a profile with a 64 MB shared-memory segment (plus UDP to other hosts), "
        "'large-data' selects the builtin LARGE_DATA transports, 'default' leaves Fast DDS alone "
        "(best-effort scans of 1-2 MB were mostly lost over its UDP).",
    )
    costmap_every: int = Field(1, ge=1, description="Publish ~/costmap after every n-th scan.")
    executor_threads: int = Field(
        1,
        ge=1,
        description=(
            "Threads of the node's executor; the scan tick runs on a thread of its own either way. "
            "1: rclpy's events executor where the installed rclpy has one, else its single-threaded "
            "one; more: its multi-threaded executor."
        ),
    )
    teach_step_m: float = Field(
        0.25, gt=0, description="pivot ros teach: record a point every this many metres."
    )
    sim_rate: float = Field(
        1.0, gt=0, description="pivot ros sim: simulated seconds per wall-clock second (1 = real time)."
    )
    sim_scan_hz: float = Field(10.0, gt=0, description="pivot ros sim: LiDAR scan rate (Hz, simulated time).")
    sim_step_s: float = Field(0.05, gt=0, description="pivot ros sim: physics step (s, simulated time).")
    operator_reaction_s: float = Field(
        15.0, ge=0, description="pivot ros sim: the operator's reaction time before a takeover (s)."
    )
