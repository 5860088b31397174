"""Synthetic drives with known answers, and writing signals to ROS bags (tests, benchmarks, demos).

``synthetic_drive`` makes a straight drive across terrain patches; each patch has a known
power, vibration amplitude and slip, so every metric has a closed-form expectation.
``write_signals_bag`` writes any :class:`Signals` as ``BatteryState``, ``Imu``,
``TwistStamped`` and ``Odometry`` messages (the simulator's topic names by default).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.metrics import GRAVITY
from pivot_nav.grounding.signals import Series, Signals
from pivot_nav.io.bags import BagWriter

__all__ = ["DEFAULT_TOPICS", "Patch", "synthetic_drive", "write_signals_bag"]

DEFAULT_TOPICS = {"battery": "/battery", "imu": "/imu/data", "cmd": "/cmd_vel", "odom": "/odom"}


@dataclass(frozen=True)
class Patch:
    """A stretch of terrain: length (m), electrical power (W), vibration amplitude (m/s^2) at
    ``vib_hz`` on each axis, and slip fraction (u_odo = (1 - slip) u_cmd)."""

    length_m: float
    power_w: float
    vib_amp: float
    slip: float
    vib_hz: float = 12.0


def synthetic_drive(
    patches: Sequence[Patch],
    *,
    speed_mps: float = 1.0,
    voltage: float = 48.0,
    rates_hz: Mapping[str, float] | None = None,
    t0: float = 1_700_000_000.0,
    seed: int = 0,
    noise: float = 0.0,
) -> Signals:
    """A straight drive along +x over ``patches`` at commanded speed ``speed_mps``.

    IMU orientation is the identity, so gravity is +g on z. ``noise`` adds Gaussian noise
    (m/s^2) to the acceleration. Rates default to IMU 200 Hz, battery 10 Hz, odometry 50 Hz,
    commands 20 Hz.
    """
    rng = np.random.default_rng(seed)
    rates = {"imu": 200.0, "battery": 10.0, "odom": 50.0, "cmd": 20.0, **dict(rates_hz or {})}
    lengths = np.array([p.length_m for p in patches])
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    slips = np.array([p.slip for p in patches])
    # Time spent on each patch at the realised speed (1 - slip) * speed.
    durations = lengths / (speed_mps * (1 - slips))
    t_edges = np.concatenate([[0.0], np.cumsum(durations)])
    total_t = float(t_edges[-1])

    def patch_of(t: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.clip(np.searchsorted(t_edges, t, side="right") - 1, 0, len(patches) - 1)

    def grid(rate: float) -> NDArray[np.float64]:
        # One second past the last patch, so the drive fully covers its last window.
        return np.arange(int(np.floor((total_t + 1.0) * rate)) + 1) / rate

    tb = grid(rates["battery"])
    pb = patch_of(tb)
    power = np.array([p.power_w for p in patches])[pb]
    battery = Series.from_columns(t0 + tb, voltage=np.full(len(tb), voltage), current=power / voltage)

    ti = grid(rates["imu"])
    pi = patch_of(ti)
    amp = np.array([p.vib_amp for p in patches])[pi]
    f = np.array([p.vib_hz for p in patches])[pi]
    acc = amp[:, None] * np.sin(2 * np.pi * f[:, None] * ti[:, None] + np.array([0.0, 0.7, 1.9]))
    acc[:, 2] += GRAVITY
    if noise > 0:
        acc += rng.normal(0.0, noise, acc.shape)
    imu = Series.from_columns(
        t0 + ti, ax=acc[:, 0], ay=acc[:, 1], az=acc[:, 2],
        qx=np.zeros(len(ti)), qy=np.zeros(len(ti)), qz=np.zeros(len(ti)), qw=np.ones(len(ti)),
    )  # fmt: skip

    tc = grid(rates["cmd"])
    cmd = Series.from_columns(t0 + tc, u_cmd=np.full(len(tc), speed_mps))

    to = grid(rates["odom"])
    po = patch_of(to)
    u = speed_mps * (1 - slips[po])
    x = edges[po] + (to - t_edges[po]) * u  # past the last patch the robot keeps going
    odom = Series.from_columns(t0 + to, x=x, y=np.zeros(len(to)), z=np.zeros(len(to)), u_odo=u)
    sources = {n: {"synthetic": True, "count": len(s)} for n, s in
               (("battery", battery), ("imu", imu), ("cmd", cmd), ("odom", odom))}  # fmt: skip
    return Signals(battery=battery, imu=imu, cmd=cmd, odom=odom, sources=sources)


def _header(ts: Any, t: float, frame: str) -> Any:
    sec = int(np.floor(t))
    nsec = round(float(t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    header_cls = ts.types["std_msgs/msg/Header"]
    if "seq" in header_cls.__dataclass_fields__:
        return header_cls(seq=0, stamp=stamp, frame_id=frame)
    return header_cls(stamp=stamp, frame_id=frame)


def write_signals_bag(
    signals: Signals,
    path: str | Path,
    *,
    storage: Literal["mcap", "sqlite3", "ros1"] = "mcap",
    topics: Mapping[str, str] | None = None,
    cmd_stamped: bool = True,
    header_offset_s: float = 0.0,
    log_latency_s: float = 0.0,
    scans: Sequence[tuple[float, Any]] | None = None,
    scan_topic: str = "/ouster/points",
) -> Path:
    """Write the signals as standard ROS messages; bag (log) time = sample time + ``log_latency_s``.

    Header stamps are the sample times minus ``header_offset_s`` (a simulated-time bag: header
    clock from about 0 s while the log clock runs elsewhere). ``scans`` are (time, PointCloud)
    pairs written as ``sensor_msgs/PointCloud2`` on ``scan_topic``.
    Topics default to the simulator's: ``/battery``, ``/imu/data``, ``/cmd_vel``, ``/odom``.
    """
    names = {**DEFAULT_TOPICS, **dict(topics or {})}
    ho = float(header_offset_s)
    with BagWriter(path, storage=storage) as w:
        ts = w.typestore
        T = ts.types
        vec = T["geometry_msgs/msg/Vector3"]
        quat = T["geometry_msgs/msg/Quaternion"]
        zeros9 = np.zeros(9)
        zeros36 = np.zeros(36)
        events: list[tuple[float, str, Any, str]] = []
        if (b := signals.battery) is not None:
            for t, (v, i) in zip(b.t, b.cols("voltage", "current"), strict=True):
                hd = _header(ts, t - ho, "base_link")
                msg = T["sensor_msgs/msg/BatteryState"](
                    header=hd, voltage=float(v), temperature=25.0, current=float(i),
                    charge=float("nan"), capacity=float("nan"), design_capacity=float("nan"), percentage=0.8,
                    power_supply_status=2, power_supply_health=1, power_supply_technology=3, present=True,
                    cell_voltage=np.zeros(0, np.float32), cell_temperature=np.zeros(0, np.float32),
                    location="", serial_number="",
                )  # fmt: skip
                events.append((t, names["battery"], msg, "sensor_msgs/msg/BatteryState"))
        if (m := signals.imu) is not None:
            acc = m.cols("ax", "ay", "az")
            has_q = m.has("qw")
            q = m.cols("qx", "qy", "qz", "qw") if has_q else np.tile([0.0, 0.0, 0.0, 1.0], (len(m), 1))
            cov = zeros9.copy() if has_q else np.array([-1.0, *([0.0] * 8)])
            for k, t in enumerate(m.t):
                msg = T["sensor_msgs/msg/Imu"](
                    header=_header(ts, t - ho, "imu_link"),
                    orientation=quat(x=q[k, 0], y=q[k, 1], z=q[k, 2], w=q[k, 3]),
                    orientation_covariance=cov,
                    angular_velocity=vec(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=zeros9,
                    linear_acceleration=vec(x=acc[k, 0], y=acc[k, 1], z=acc[k, 2]),
                    linear_acceleration_covariance=zeros9,
                )  # fmt: skip
                events.append((t, names["imu"], msg, "sensor_msgs/msg/Imu"))
        if (c := signals.cmd) is not None:
            for t, u in zip(c.t, c.col("u_cmd"), strict=True):
                twist = T["geometry_msgs/msg/Twist"](
                    linear=vec(x=float(u), y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)
                )
                if cmd_stamped:
                    msg = T["geometry_msgs/msg/TwistStamped"](
                        header=_header(ts, t - ho, "base_link"), twist=twist
                    )
                    events.append((t, names["cmd"], msg, "geometry_msgs/msg/TwistStamped"))
                else:
                    events.append((t, names["cmd"], twist, "geometry_msgs/msg/Twist"))
        if (o := signals.odom) is not None:
            xyz = (
                o.cols("x", "y", "z") if o.has("z") else np.column_stack([o.cols("x", "y"), np.zeros(len(o))])
            )
            u_odo = o.col("u_odo") if o.has("u_odo") else np.zeros(len(o))
            for k, t in enumerate(o.t):
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=xyz[k, 0], y=xyz[k, 1], z=xyz[k, 2]),
                    orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
                )
                twist = T["geometry_msgs/msg/Twist"](linear=vec(x=float(u_odo[k]), y=0.0, z=0.0),
                                                      angular=vec(x=0.0, y=0.0, z=0.0))  # fmt: skip
                msg = T["nav_msgs/msg/Odometry"](
                    header=_header(ts, t - ho, "odom"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros36),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=zeros36),
                )  # fmt: skip
                events.append((t, names["odom"], msg, "nav_msgs/msg/Odometry"))
        if scans:
            from pivot_nav.cloud.ros import encode_pointcloud2

            for t, cloud in scans:
                msg = encode_pointcloud2(
                    cloud, ts, stamp_ns=round((float(t) - ho) * 1e9), frame_id="os_sensor"
                )
                events.append((float(t), scan_topic, msg, "sensor_msgs/msg/PointCloud2"))
        events.sort(key=lambda e: e[0])
        for t, topic, msg, msgtype in events:
            w.write(topic, msgtype, round((float(t) + log_latency_s) * 1e9), msg)
    return Path(path)
