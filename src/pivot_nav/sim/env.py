"""The environment: steps the robot on a scenario's world, renders scans, emits timed measurements.

Streams and default rates: battery (10 Hz), IMU (200 Hz), commanded velocity (20 Hz), odometry
and the odom -> base_link transform (50 Hz), scans when :meth:`SimEnvironment.scan` is called.
``pose`` is the estimate the navigator sees (teach-and-repeat localisation): the true pose
plus a smooth, bounded drift; ``true_pose`` is the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.config import PivotConfig
from pivot_nav.sim.errors import SimError
from pivot_nav.sim.lidar import Lidar
from pivot_nav.sim.recorder import NullRecorder, Recorder
from pivot_nav.sim.robot import GRAVITY, Robot, RobotState
from pivot_nav.sim.scenario import Scenario
from pivot_nav.sim.world import World
from pivot_nav.transforms import pose_to_matrix, rotation_rpy, wrap_angle

__all__ = ["SimEnvironment", "StepResult", "lidar_rig", "matrix_to_pose6", "quaternion_rpy"]

_NS = 1_000_000_000
_MAX_SUBSTEP = 0.05


def quaternion_rpy(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Quaternion (x, y, z, w) of fixed-axis roll, pitch, yaw."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def lidar_rig(cfg: PivotConfig) -> tuple[Lidar, NDArray[np.float64]]:
    """The simulated LiDAR of ``cfg.sim`` and its mount in base_link (4x4; ``robot.lidar_height`` up)."""
    sim = cfg.sim
    mount = np.array([*sim.lidar.mount_xyz, *sim.lidar.mount_rpy], dtype=np.float64)
    mount[2] += cfg.robot.lidar_height
    lidar = Lidar.from_config(sim.lidar, rings=sim.lidar_rings, columns=sim.lidar_columns)
    return lidar, pose_to_matrix(mount)


def matrix_to_pose6(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(x, y, z, roll, pitch, yaw) of a 4x4 pose matrix (the inverse of ``pose_to_matrix``)."""
    r = m[:3, :3]
    pitch = math.asin(-float(np.clip(r[2, 0], -1.0, 1.0)))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return np.array([m[0, 3], m[1, 3], m[2, 3], roll, pitch, yaw])


@dataclass(frozen=True)
class StepResult:
    """Outcome of one :meth:`SimEnvironment.step`.

    Attributes:
        collided: the footprint touched a non-traversable object (the robot stopped).
        pose: estimated pose (x, y, yaw) after the step.
        true_pose: true pose after the step.
        v: realised forward speed (m/s); omega: yaw rate (rad/s).
        slip: longitudinal slip ratio; power_w: electrical power (W).
        material: name of the material under the robot.
        time_s: simulated time; distance_m: true distance driven so far.
    """

    collided: bool
    pose: tuple[float, float, float]
    true_pose: tuple[float, float, float]
    v: float
    omega: float
    slip: float
    power_w: float
    material: str
    time_s: float
    distance_m: float


class _Drift:
    """Smooth bounded localisation error: a few slow sinusoids per axis."""

    def __init__(self, rng: np.random.Generator, amp_xy: float, amp_yaw: float) -> None:
        self.w = 2 * np.pi / rng.uniform(40.0, 160.0, (3, 3))
        self.ph = rng.uniform(0, 2 * np.pi, (3, 3))
        self.a = rng.uniform(0.5, 1.0, (3, 3)) / 3.0 * np.array([[amp_xy], [amp_xy], [amp_yaw]])

    def at(self, t: float) -> NDArray[np.float64]:
        return np.asarray((self.a * np.sin(self.w * t + self.ph)).sum(axis=1))


class SimEnvironment:
    """Robot + LiDAR on a :class:`Scenario`'s world, with measurements sent to a recorder.

    Args:
        scenario: the task (world and taught path).
        cfg: configuration (robot, sim sections).
        seed: seed of every random stream (robot noise, IMU, LiDAR, drift).
        recorder: where measurements go (:class:`NullRecorder` when None).
        world: world to drive in instead of ``scenario.world`` (e.g. ``scenario.teach_world()``).
    """

    def __init__(
        self,
        scenario: Scenario,
        cfg: PivotConfig | None = None,
        *,
        seed: int,
        recorder: Recorder | None = None,
        world: World | None = None,
    ) -> None:
        self.scenario = scenario
        self.cfg = cfg or PivotConfig()
        self.world = world if world is not None else scenario.world
        self.seed = int(seed)
        self.recorder: Recorder = recorder if recorder is not None else NullRecorder()
        self.lidar, self._mount = lidar_rig(self.cfg)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self, pose: tuple[float, float, float] | None = None) -> StepResult:
        """Put the robot at rest at ``pose`` (default: the start of the taught path); restart time."""
        ss = np.random.SeedSequence([self.seed, 6006])
        r_robot, r_imu, r_lidar, r_drift, r_odom = (np.random.default_rng(s) for s in ss.spawn(5))
        self._rng_robot, self._rng_imu, self._rng_lidar, self._rng_odom = r_robot, r_imu, r_lidar, r_odom
        rsp = self.cfg.sim.response
        self._drift = _Drift(r_drift, rsp.odom_drift, rsp.odom_yaw_drift)
        x, y, yaw = pose if pose is not None else self.scenario.start_pose()
        self.robot = Robot(self.cfg.robot, rsp, RobotState(x=float(x), y=float(y), yaw=float(yaw)))
        self.robot.settle(self.world)
        self.robot.surface = self.robot.surface_at(self.world)
        self._t_ns = 0
        self.distance_m = 0.0
        self.collisions = 0
        self._cmd = (0.0, 0.0)
        rates = self.cfg.sim.rates
        self._period = {k: round(_NS / getattr(rates, f"{k}_hz")) for k in ("battery", "imu", "cmd", "odom")}
        self._next = dict.fromkeys(self._period, 0)
        self._prev_v = 0.0
        return self._result(False)

    @property
    def time_s(self) -> float:
        """Simulated time (s)."""
        return self._t_ns / _NS

    @property
    def time_ns(self) -> int:
        """Simulated time (ns)."""
        return self._t_ns

    @property
    def true_pose(self) -> tuple[float, float, float]:
        """True (x, y, yaw) in odom."""
        st = self.robot.state
        return (st.x, st.y, st.yaw)

    @property
    def pose(self) -> tuple[float, float, float]:
        """Estimated (x, y, yaw) in odom: what localisation reports and the navigator uses."""
        st = self.robot.state
        e = self._drift.at(self.time_s)
        return (st.x + float(e[0]), st.y + float(e[1]), float(wrap_angle(st.yaw + e[2])))

    @property
    def velocity(self) -> tuple[float, float]:
        """Realised (v, omega)."""
        return (self.robot.state.v, self.robot.state.omega)

    def base_pose(self, *, true: bool = False) -> NDArray[np.float64]:
        """(x, y, z, roll, pitch, yaw) of base_link in odom (estimated xy/yaw unless ``true``)."""
        st = self.robot.state
        x, y, yaw = self.true_pose if true else self.pose
        return np.array([x, y, st.z, st.roll, st.pitch, yaw])

    def sensor_pose(self, *, true: bool = False) -> NDArray[np.float64]:
        """(x, y, z, roll, pitch, yaw) of the LiDAR in odom (from the estimated pose unless ``true``)."""
        return matrix_to_pose6(pose_to_matrix(self.base_pose(true=true)) @ self._mount)

    # ------------------------------------------------------------------ sensing

    def scan(self, *, record: bool = True) -> PointCloud:
        """One LiDAR revolution from the true sensor pose, as an organised cloud in the sensor frame."""
        cloud = self.lidar.scan(self.world, self.sensor_pose(true=True), self._rng_lidar, stamp_ns=self._t_ns)
        if record:
            self.recorder.scan(self._t_ns, cloud)
        return cloud

    # ------------------------------------------------------------------ acting

    def step(self, v_cmd: float, omega_cmd: float, dt: float) -> StepResult:
        """Drive with a velocity command for ``dt`` seconds (sub-stepped at <= 50 ms).

        Raises:
            SimError: non-finite command or non-positive ``dt``.
        """
        if not (math.isfinite(v_cmd) and math.isfinite(omega_cmd)) or not dt > 0:
            raise SimError(f"step needs finite (v, omega) and dt > 0, got ({v_cmd}, {omega_cmd}), dt={dt}")
        self._cmd = (float(v_cmd), float(omega_cmd))
        n = max(1, math.ceil(dt / _MAX_SUBSTEP - 1e-9))
        h = dt / n
        robot = self.robot
        x0, y0 = robot.state.x, robot.state.y
        rows = robot.advance(self.world, v_cmd, omega_cmd, h, n, self._rng_robot)
        xs, ys, hits = rows[:, 0].tolist(), rows[:, 1].tolist(), rows[:, 14].tolist()
        step_ns = round(h * _NS)
        for k in range(n):
            if hits[k]:
                self.collisions += 1
            self.distance_m += math.hypot(xs[k] - x0, ys[k] - y0)
            x0, y0 = xs[k], ys[k]
            t1 = self._t_ns + step_ns
            if min(self._next.values()) <= t1:  # a measurement is due (1 Hz recording: few steps)
                robot.load(rows[k])  # emitted from this sub-step's state
                self._emit(self._t_ns, t1)
            self._t_ns = t1
        robot.load(rows[-1])
        return self._result(any(hits))

    def teleport(
        self, pose: tuple[float, float, float], *, count_distance: bool = True, speed: float | None = None
    ) -> StepResult:
        """Move the robot to ``pose`` (an operator takeover), at rest.

        The straight-line distance is added to ``distance_m`` when ``count_distance``; time
        advances by distance / ``speed`` (default: the teach speed). No measurements are emitted
        for the jump.
        """
        st = self.robot.state
        d = math.hypot(pose[0] - st.x, pose[1] - st.y)
        st.x, st.y, st.yaw = float(pose[0]), float(pose[1]), float(pose[2])
        st.v = st.v_wheel = st.omega = st.accel = 0.0
        self.robot.settle(self.world)
        if count_distance:
            self.distance_m += d
        self._t_ns += round(d / (speed or self.cfg.sim.teach_speed) * _NS)
        for k in self._next:
            self._next[k] = max(self._next[k], self._t_ns)
        return self._result(False)

    def teleport_along_path(self, s: float, **kw: Any) -> StepResult:
        """Teleport to the taught path at path length ``s``, heading along it (see :meth:`teleport`)."""
        return self.teleport(self.scenario.pose_at(s), **kw)

    def path_progress(self) -> tuple[float, float]:
        """(s, lateral distance) of the true pose on the taught path."""
        return self.scenario.project(self.true_pose[:2])

    # ------------------------------------------------------------------ internals

    def _result(self, collided: bool) -> StepResult:
        st = self.robot.state
        surf = self.robot.surface
        name = self.world.materials.name(surf.material) if surf is not None else "none"
        return StepResult(
            collided=collided,
            pose=self.pose,
            true_pose=self.true_pose,
            v=st.v,
            omega=st.omega,
            slip=self.robot.slip,
            power_w=self.robot.power_w,
            material=name,
            time_s=self.time_s,
            distance_m=self.distance_m,
        )

    def _due(self, key: str, t1: int) -> NDArray[np.int64]:
        p = self._period[key]
        first = self._next[key]
        if first > t1:
            return np.zeros(0, dtype=np.int64)
        times = np.arange(first, t1 + 1, p, dtype=np.int64)
        self._next[key] = int(times[-1]) + p
        return times

    def _emit(self, t0: int, t1: int) -> None:
        """The measurements due up to ``t1`` (``step`` calls it only when one is)."""
        rec, st, rsp = self.recorder, self.robot.state, self.cfg.sim.response
        q = quaternion_rpy(st.roll, st.pitch, st.yaw)
        for t in self._due("battery", t1):
            rec.battery(int(t), self.robot.voltage, self.robot.current)
        imu_t = self._due("imu", t1)
        if imu_t.size:
            n = imu_t.size
            rng = self._rng_imu
            g_body = rotation_rpy(st.roll, st.pitch, 0.0).T @ np.array([0.0, 0.0, GRAVITY])
            acc = np.empty((n, 3))
            acc[:] = g_body + np.array([st.accel, st.v * st.omega, 0.0])
            vib = self.robot.vibration_rms()
            acc += rng.standard_normal((n, 3)) * (vib * np.array([0.35, 0.35, 1.0]) + rsp.imu_accel_noise)
            gyro = np.empty((n, 3))
            gyro[:] = np.array([0.0, 0.0, st.omega])
            gyro += rng.standard_normal((n, 3)) * (0.02 * vib + rsp.imu_gyro_noise)
            rec.imu(imu_t, acc, gyro, np.broadcast_to(q, (n, 4)))
        for t in self._due("cmd", t1):
            rec.cmd(int(t), *self._cmd)
        odom_t = self._due("odom", t1)
        if odom_t.size:
            x, y, yaw = self.pose
            qe = quaternion_rpy(st.roll, st.pitch, yaw)
            for t in odom_t:
                v = st.v + rsp.odom_velocity_noise * float(self._rng_odom.standard_normal())
                w = st.omega + rsp.odom_velocity_noise * float(self._rng_odom.standard_normal())
                rec.odom(int(t), (x, y, st.z), qe, v, w)
