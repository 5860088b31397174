"""Recorders: where the environment's measurements go (a ROS 2 bag, memory, or nowhere).

Topics and standard types of the bag (the contract every reader relies on):

- ``/battery`` sensor_msgs/msg/BatteryState (voltage, current)
- ``/imu/data`` sensor_msgs/msg/Imu (orientation, angular velocity, linear acceleration incl. gravity)
- ``/cmd_vel`` geometry_msgs/msg/TwistStamped
- ``/odom`` nav_msgs/msg/Odometry (odom -> base_link)
- ``/ouster/points`` sensor_msgs/msg/PointCloud2 (x, y, z, intensity, material)
- ``/tf`` tf2_msgs/msg/TFMessage (odom -> base_link)
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.pointcloud import PointCloud

if TYPE_CHECKING:
    from pivot_nav.costmap import Costmap

__all__ = [
    "TOPICS",
    "BagRecorder",
    "MemoryRecorder",
    "NullRecorder",
    "Recorder",
]

TOPICS: dict[str, str] = {
    "battery": "/battery",
    "imu": "/imu/data",
    "cmd": "/cmd_vel",
    "odom": "/odom",
    "points": "/ouster/points",
    "tf": "/tf",
}
"""Topic names by stream."""

_TYPES = {
    "/battery": "sensor_msgs/msg/BatteryState",
    "/imu/data": "sensor_msgs/msg/Imu",
    "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    "/odom": "nav_msgs/msg/Odometry",
    "/ouster/points": "sensor_msgs/msg/PointCloud2",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/navigation/costmap": "nav_msgs/msg/OccupancyGrid",
    "/navigation/plan": "nav_msgs/msg/Path",
}


class Recorder(Protocol):
    """Receives the environment's measurements (times in ns of simulated time).

    Each method's default discards its sample (:class:`NullRecorder` is these defaults).
    """

    def battery(self, t_ns: int, voltage: float, current: float) -> None:
        """One battery sample."""
        return None

    def imu(
        self,
        t_ns: NDArray[np.int64],
        accel: NDArray[np.float64],
        gyro: NDArray[np.float64],
        quat: NDArray[np.float64],
    ) -> None:
        """A batch of IMU samples: accel (n, 3), gyro (n, 3), orientation quaternions (n, 4) xyzw."""
        return None

    def cmd(self, t_ns: int, v: float, omega: float) -> None:
        """One commanded-velocity sample."""
        return None

    def odom(
        self, t_ns: int, pose: tuple[float, float, float], quat: NDArray[np.float64], v: float, omega: float
    ) -> None:
        """One odometry sample: position (x, y, z), orientation xyzw, body twist."""
        return None

    def scan(self, t_ns: int, cloud: PointCloud) -> None:
        """One LiDAR scan in the sensor frame."""
        return None

    def close(self) -> None:
        """Finish recording."""
        return None


class NullRecorder(Recorder):
    """Discards everything (the default of :class:`~pivot_nav.sim.env.SimEnvironment`)."""


class MemoryRecorder(NullRecorder):
    """Keeps the samples as arrays in memory (tests, analysis without a bag)."""

    def __init__(self) -> None:
        self.battery_t: list[int] = []
        self.battery_vi: list[tuple[float, float]] = []
        self.imu_t: list[NDArray[np.int64]] = []
        self.imu_accel: list[NDArray[np.float64]] = []
        self.imu_gyro: list[NDArray[np.float64]] = []
        self.cmd_t: list[int] = []
        self.cmd_vw: list[tuple[float, float]] = []
        self.odom_t: list[int] = []
        self.odom_pose: list[tuple[float, float, float]] = []
        self.odom_vw: list[tuple[float, float]] = []
        self.scans: list[tuple[int, PointCloud]] = []

    def battery(self, t_ns: int, voltage: float, current: float) -> None:
        """Keep one battery sample."""
        self.battery_t.append(t_ns)
        self.battery_vi.append((voltage, current))

    def imu(
        self,
        t_ns: NDArray[np.int64],
        accel: NDArray[np.float64],
        gyro: NDArray[np.float64],
        quat: NDArray[np.float64],
    ) -> None:
        """Keep a batch of IMU samples."""
        self.imu_t.append(np.asarray(t_ns))
        self.imu_accel.append(np.asarray(accel))
        self.imu_gyro.append(np.asarray(gyro))

    def cmd(self, t_ns: int, v: float, omega: float) -> None:
        """Keep one command."""
        self.cmd_t.append(t_ns)
        self.cmd_vw.append((v, omega))

    def odom(
        self, t_ns: int, pose: tuple[float, float, float], quat: NDArray[np.float64], v: float, omega: float
    ) -> None:
        """Keep one odometry sample."""
        self.odom_t.append(t_ns)
        self.odom_pose.append(pose)
        self.odom_vw.append((v, omega))

    def scan(self, t_ns: int, cloud: PointCloud) -> None:
        """Keep one scan."""
        self.scans.append((t_ns, cloud))

    def arrays(self) -> dict[str, NDArray[Any]]:
        """Everything as arrays: battery_t, voltage, current, imu_t, accel, gyro, cmd_t, cmd_v, odom_t, ..."""
        bvi = np.asarray(self.battery_vi, dtype=np.float64).reshape(-1, 2)
        cvw = np.asarray(self.cmd_vw, dtype=np.float64).reshape(-1, 2)
        ovw = np.asarray(self.odom_vw, dtype=np.float64).reshape(-1, 2)
        return {
            "battery_t": np.asarray(self.battery_t, dtype=np.int64),
            "voltage": bvi[:, 0],
            "current": bvi[:, 1],
            "imu_t": np.concatenate(self.imu_t) if self.imu_t else np.zeros(0, np.int64),
            "accel": np.concatenate(self.imu_accel) if self.imu_accel else np.zeros((0, 3)),
            "gyro": np.concatenate(self.imu_gyro) if self.imu_gyro else np.zeros((0, 3)),
            "cmd_t": np.asarray(self.cmd_t, dtype=np.int64),
            "cmd_v": cvw[:, 0],
            "cmd_omega": cvw[:, 1],
            "odom_t": np.asarray(self.odom_t, dtype=np.int64),
            "odom_xyz": np.asarray(self.odom_pose, dtype=np.float64).reshape(-1, 3),
            "odom_v": ovw[:, 0],
            "odom_omega": ovw[:, 1],
        }


class BagRecorder:
    """Writes the simulator's measurements (and the navigator's output) as a ROS 2 bag.

    At its defaults every measurement is written (a ``pivot teach`` calibration bag). A
    closed-loop trial keeps its bag cheap: ``period_s`` writes odometry, battery and commands at
    most once per period, ``imu=False`` leaves the IMU out, ``scan_every`` keeps every n-th scan;
    the navigator's costmaps (every ``costmap_every``-th, or when forced), plans and JSON events
    go on ``/navigation/*``.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        storage: Literal["mcap", "sqlite3"] = "mcap",
        base_frame: str = "base_link",
        odom_frame: str = "odom",
        imu_frame: str = "imu_link",
        lidar_frame: str = "os_sensor",
        period_s: float = 0.0,
        imu: bool = True,
        scan_every: int = 1,
        costmap_every: int = 5,
    ) -> None:
        from pivot_nav.io.bags import BagWriter

        self.path = Path(path)
        self._writer = BagWriter(self.path, storage=storage)
        self._writer.open()
        ts = self._writer.typestore
        self._ts = ts
        self._t = ts.types
        self.base_frame, self.odom_frame = base_frame, odom_frame
        self.imu_frame, self.lidar_frame = imu_frame, lidar_frame
        self.counts: Counter[str] = Counter()
        self._zeros9 = np.zeros(9, dtype=np.float64)
        self._imu_cov = np.diag([1e-4, 1e-4, 1e-4]).ravel()
        self._odom_cov = np.diag([1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e-3]).ravel()
        self.period_ns = round(float(period_s) * 1e9)
        self.with_imu = bool(imu)
        self.scan_every = max(1, int(scan_every))
        self.costmap_every = max(1, int(costmap_every))
        self._last = {"odom": -(10**18), "battery": -(10**18), "cmd": -(10**18)}
        self._n = {"scan": 0, "costmap": 0, "plan": 0}
        self._closed = False

    def _due(self, key: str, t_ns: int) -> bool:
        """Whether a message of ``key`` at ``t_ns`` is written (one per ``period_s``)."""
        if t_ns - self._last[key] >= self.period_ns:
            self._last[key] = t_ns
            return True
        return False

    def _every(self, key: str, n: int, force: bool = False) -> bool:
        """Whether this call is the one in ``n`` of ``key`` that is written."""
        self._n[key] += 1
        return force or (self._n[key] - 1) % n == 0

    def _header(self, t_ns: int, frame: str) -> Any:
        stamp = self._t["builtin_interfaces/msg/Time"](
            sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000)
        )
        return self._t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def _vec(self, x: float, y: float, z: float) -> Any:
        return self._t["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def _quat(self, q: NDArray[np.float64]) -> Any:
        return self._t["geometry_msgs/msg/Quaternion"](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
        )

    def _write(self, topic: str, t_ns: int, msg: Any) -> None:
        msgtype = _TYPES.get(topic, "std_msgs/msg/String")
        self._writer.write_raw(topic, msgtype, int(t_ns), bytes(self._ts.serialize_cdr(msg, msgtype)))
        self.counts[topic] += 1

    def battery(self, t_ns: int, voltage: float, current: float) -> None:
        """Write one sensor_msgs/BatteryState (current negative while discharging, REP 145 style)."""
        if not self._due("battery", int(t_ns)):
            return
        bs = self._t["sensor_msgs/msg/BatteryState"]
        msg = bs(
            header=self._header(t_ns, self.base_frame),
            voltage=float(voltage),
            temperature=float("nan"),
            current=-float(current),
            charge=float("nan"),
            capacity=float("nan"),
            design_capacity=float("nan"),
            percentage=float("nan"),
            power_supply_status=2,
            power_supply_health=1,
            power_supply_technology=0,
            present=True,
            cell_voltage=np.zeros(0, dtype=np.float32),
            cell_temperature=np.zeros(0, dtype=np.float32),
            location="main",
            serial_number="",
        )
        self._write("/battery", t_ns, msg)

    def imu(
        self,
        t_ns: NDArray[np.int64],
        accel: NDArray[np.float64],
        gyro: NDArray[np.float64],
        quat: NDArray[np.float64],
    ) -> None:
        """Write a batch of sensor_msgs/Imu (none with ``imu=False``)."""
        if not self.with_imu:
            return
        imu_t = self._t["sensor_msgs/msg/Imu"]
        for k in range(len(t_ns)):
            a, g = accel[k], gyro[k]
            msg = imu_t(
                header=self._header(int(t_ns[k]), self.imu_frame),
                orientation=self._quat(quat[k]),
                orientation_covariance=self._imu_cov,
                angular_velocity=self._vec(g[0], g[1], g[2]),
                angular_velocity_covariance=self._imu_cov,
                linear_acceleration=self._vec(a[0], a[1], a[2]),
                linear_acceleration_covariance=self._imu_cov,
            )
            self._write("/imu/data", int(t_ns[k]), msg)

    def cmd(self, t_ns: int, v: float, omega: float) -> None:
        """Write one geometry_msgs/TwistStamped."""
        if not self._due("cmd", int(t_ns)):
            return
        tw = self._t["geometry_msgs/msg/Twist"](linear=self._vec(v, 0, 0), angular=self._vec(0, 0, omega))
        msg = self._t["geometry_msgs/msg/TwistStamped"](header=self._header(t_ns, self.base_frame), twist=tw)
        self._write("/cmd_vel", t_ns, msg)

    def odom(
        self, t_ns: int, pose: tuple[float, float, float], quat: NDArray[np.float64], v: float, omega: float
    ) -> None:
        """Write one nav_msgs/Odometry and the matching odom -> base_link transform on /tf."""
        if not self._due("odom", int(t_ns)):
            return
        T = self._t
        point = T["geometry_msgs/msg/Point"](x=float(pose[0]), y=float(pose[1]), z=float(pose[2]))
        q = self._quat(quat)
        pwc = T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=point, orientation=q), covariance=self._odom_cov
        )
        twc = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=self._vec(v, 0, 0), angular=self._vec(0, 0, omega)),
            covariance=self._odom_cov,
        )
        msg = T["nav_msgs/msg/Odometry"](
            header=self._header(t_ns, self.odom_frame), child_frame_id=self.base_frame, pose=pwc, twist=twc
        )
        self._write("/odom", t_ns, msg)
        tf = T["geometry_msgs/msg/TransformStamped"](
            header=self._header(t_ns, self.odom_frame),
            child_frame_id=self.base_frame,
            transform=T["geometry_msgs/msg/Transform"](translation=self._vec(*pose), rotation=q),
        )
        self._write("/tf", t_ns, T["tf2_msgs/msg/TFMessage"](transforms=[tf]))

    def scan(self, t_ns: int, cloud: PointCloud) -> None:
        """Write one sensor_msgs/PointCloud2 with x, y, z, intensity and material (every
        ``scan_every``-th scan)."""
        if not self._every("scan", self.scan_every):
            return
        from pivot_nav.cloud.ros import encode_pointcloud2

        bare = PointCloud(
            xyz=cloud.xyz,
            intensity=cloud.intensity,
            shape=cloud.shape,
            fields={"material": cloud.fields["material"]} if "material" in cloud.fields else {},
            frame_id=cloud.frame_id,
        )
        msg = encode_pointcloud2(bare, self._ts, stamp_ns=t_ns, frame_id=self.lidar_frame)
        self._write("/ouster/points", t_ns, msg)

    # navigator topics
    def _pose(self, x: float, y: float, yaw: float) -> Any:
        T = self._t
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=self._quat(np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])),
        )

    def costmap(self, t_ns: int, costmap: Costmap, *, force: bool = False) -> None:
        """Every ``costmap_every``-th costmap (and every forced one) as nav_msgs/OccupancyGrid."""
        if not self._every("costmap", self.costmap_every, force):
            return
        T = self._t
        h, w = costmap.shape
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=T["builtin_interfaces/msg/Time"](sec=int(t_ns // 10**9), nanosec=int(t_ns % 10**9)),
            resolution=float(costmap.resolution),
            width=int(w),
            height=int(h),
            origin=self._pose(costmap.origin[0], costmap.origin[1], 0.0),
        )
        msg = T["nav_msgs/msg/OccupancyGrid"](
            header=self._header(t_ns, costmap.frame_id),
            info=info,
            data=np.ascontiguousarray(costmap.to_occupancy_grid().reshape(-1), dtype=np.int8),
        )
        self._write("/navigation/costmap", t_ns, msg)

    def plan(self, t_ns: int, plan: Any, *, force: bool = False) -> None:
        """Every ``costmap_every``-th plan (and every forced one) as nav_msgs/Path."""
        if not self._every("plan", self.costmap_every, force):
            return
        T = self._t
        xy = np.asarray(plan.xy, dtype=np.float64).reshape(-1, 2)
        yaw = np.asarray(plan.yaw, dtype=np.float64).reshape(-1)
        header = self._header(t_ns, self.odom_frame)
        poses = [
            T["geometry_msgs/msg/PoseStamped"](header=header, pose=self._pose(x, y, a))
            for (x, y), a in zip(xy, yaw, strict=False)
        ]
        self._write("/navigation/plan", t_ns, T["nav_msgs/msg/Path"](header=header, poses=poses))

    def event(self, t_ns: int, topic: str, obj: dict[str, Any]) -> None:
        """A JSON event as std_msgs/String on ``topic``."""
        from pivot_nav.jsonable import json_default

        self._write(topic, t_ns, self._t["std_msgs/msg/String"](data=json.dumps(obj, default=json_default)))

    def close(self) -> None:
        """Finish the bag."""
        if not self._closed:
            self._writer.close()
            self._closed = True
