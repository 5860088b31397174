"""``pivot ros sim``: the simulator as a ROS 2 robot on the bus, with the operator in the loop.

Node ``pivot_sim`` publishes what a Warthog with an Ouster would: ``points`` (PointCloud2 with
x, y, z, intensity, ring, t, plus the simulation's ground-truth ``material`` id), ``odom``
(Odometry, every physics step), ``/clock``, ``imu/data``
(Imu) and ``battery`` (BatteryState) at the simulator's rates, and the latched ``taught_path``;
it drives the robot model from ``cmd_vel`` (Twist or TwistStamped, zero when older than
0.5 s). The operator listens to the navigator's ``~/events``: on an intervention it takes over
(reaction time, then the drive past the blockage along the taught path, as in the offline
closed loop) and calls the navigator's ``~/resume``. Simulated time advances at ``ros.sim_rate``
times wall-clock time.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import BatteryState, Imu, PointCloud2
from std_msgs.msg import String
from std_srvs.srv import Trigger

from pivot_nav.cloud import PointCloud
from pivot_nav.config import PivotConfig
from pivot_nav.ros import RosError, prepare_transport
from pivot_nav.ros.convert import cloud_to_msg, header, path_to_msg

__all__ = ["SimOutcome", "SimRobot", "run_sim_robot"]

_NS = 1_000_000_000
_CMD_TIMEOUT_S = 0.5


@dataclass
class SimOutcome:
    """What one ``pivot ros sim`` run did."""

    scene: str
    seed: int
    completed: bool
    sim_time_s: float
    wall_s: float
    distance_m: float
    progress_m: float
    route_m: float
    collisions: int
    scans: int
    interventions: list[dict[str, Any]] = field(default_factory=list)
    queries: list[dict[str, Any]] = field(default_factory=list)
    resumes: list[dict[str, Any]] = field(default_factory=list)
    events: int = 0
    reason: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return dict(self.__dict__)


class _BusRecorder:
    """The simulator's measurement sink, publishing IMU and battery on the bus (scans and odometry apart)."""

    def __init__(self, robot: SimRobot) -> None:
        self.robot = robot

    def battery(self, t_ns: int, voltage: float, current: float) -> None:
        msg = BatteryState()
        msg.header = header(t_ns, self.robot.cfg.ros.base_frame)
        msg.voltage, msg.current = float(voltage), -float(current)
        msg.temperature = msg.charge = msg.capacity = msg.design_capacity = msg.percentage = math.nan
        msg.power_supply_status, msg.power_supply_health, msg.present = 2, 1, True
        msg.location = "main"
        self.robot.battery_pub.publish(msg)

    def imu(self, t_ns: Any, accel: Any, gyro: Any, quat: Any) -> None:
        for k in range(len(t_ns)):
            msg = Imu()
            msg.header = header(int(t_ns[k]), "imu_link")
            q = quat[k]
            msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = (float(v) for v in q)
            g, a = gyro[k], accel[k]
            msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in g)
            msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
                float(v) for v in a
            )
            self.robot.imu_pub.publish(msg)

    def cmd(self, t_ns: int, v: float, omega: float) -> None:
        """Commands come from the bus; nothing to publish."""

    def odom(self, t_ns: int, pose: Any, quat: Any, v: float, omega: float) -> None:
        """Odometry is published every physics step by :class:`SimRobot` instead."""

    def scan(self, t_ns: int, cloud: PointCloud) -> None:
        """Scans are published by :class:`SimRobot` (with the per-point time)."""

    def close(self) -> None:
        """Nothing to finish."""


class SimRobot(Node):
    """The simulated robot node. Call :meth:`drive` from the main thread while an executor spins it.

    Args:
        scenario: the scene (world, taught path, ground truth).
        cfg: configuration (``sim`` for the robot and LiDAR, ``ros`` for topics and pacing).
        seed: seed of the environment.
        navigator: name of the navigator node whose ``~/events`` and ``~/resume`` are used.
        context: rclpy context.
    """

    def __init__(
        self,
        scenario: Any,
        cfg: PivotConfig,
        *,
        seed: int,
        navigator: str = "pivot_navigator",
        context: Any = None,
    ) -> None:
        super().__init__("pivot_sim", context=context)
        from pivot_nav.planning import TaughtPath
        from pivot_nav.sim.env import SimEnvironment, quaternion_rpy
        from pivot_nav.sim.operator import Operator

        self._quat = quaternion_rpy
        self.cfg = cfg
        self.scenario = scenario
        rc = cfg.ros
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.points_pub = self.create_publisher(PointCloud2, rc.points_topic, qos_profile_sensor_data)
        self.odom_pub = self.create_publisher(Odometry, rc.odom_topic, 10)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
        self.imu_pub = self.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        self.battery_pub = self.create_publisher(BatteryState, "battery", 10)
        self.path_pub = self.create_publisher(PathMsg, rc.taught_path_topic, latched)
        cmd_type = TwistStamped if rc.cmd_vel_stamped else Twist
        self.create_subscription(cmd_type, rc.cmd_vel_topic, self._on_cmd, 10)
        self.create_subscription(String, f"{navigator}/events", self._on_event, QoSProfile(depth=100))
        self.resume_client: Any = self.create_client(Trigger, f"{navigator}/resume")
        self.env = SimEnvironment(scenario, cfg, seed=seed, recorder=_BusRecorder(self))
        self.path = TaughtPath.from_points(np.asarray(scenario.taught_path, dtype=np.float64))
        self.operator = Operator(scenario, self.path, reaction_s=rc.operator_reaction_s)
        self._lock = threading.Lock()
        self._cmd: tuple[float, float] = (0.0, 0.0)
        self._cmd_at = -math.inf
        self._requests: deque[dict[str, Any]] = deque()
        self.events: list[dict[str, Any]] = []
        self._p_true = 0.0
        columns = self.env.lidar.columns
        rings = self.env.lidar.rings
        period_ns = _NS / rc.sim_scan_hz
        self._t_offsets = np.tile((np.arange(columns) * period_ns / columns).astype(np.uint32), rings)

    # ------------------------------------------------------------------ bus callbacks
    def _on_cmd(self, msg: Any) -> None:
        tw = msg.twist if isinstance(msg, TwistStamped) else msg
        v, w = float(tw.linear.x), float(tw.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):
            return
        with self._lock:
            self._cmd, self._cmd_at = (v, w), time.monotonic()

    def _on_event(self, msg: String) -> None:
        try:
            ev = json.loads(msg.data)
        except json.JSONDecodeError:
            return
        with self._lock:
            self.events.append(ev)
            if ev.get("kind") == "intervention":
                self._requests.append(ev)

    # ------------------------------------------------------------------ publishing
    def publish_state(self) -> None:
        """Publish /clock and odometry of the current simulated instant."""
        env = self.env
        t_ns = env.time_ns
        self.clock_pub.publish(ClockMsg(clock=header(t_ns, "").stamp))
        x, y, z, roll, pitch, yaw = (float(v) for v in env.base_pose())
        odom = Odometry()
        odom.header = header(t_ns, self.cfg.ros.odom_frame)
        odom.child_frame_id = self.cfg.ros.base_frame
        odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = x, y, z
        q = self._quat(roll, pitch, yaw)
        o = odom.pose.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in q)
        v, w = env.velocity
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = float(v), float(w)
        self.odom_pub.publish(odom)

    def publish_scan(self) -> None:
        """Render one scan at the current instant and publish it (frame os_sensor)."""
        cloud = self.env.scan(record=False)
        cloud = PointCloud(
            xyz=cloud.xyz,
            intensity=cloud.intensity,
            ring=cloud.ring,
            shape=cloud.shape,
            # "material": the ground-truth material id of each return, simulation only; the simulated
            # VLM of ``pivot ros run --assessor sim`` reads it for the points in the ROI, as offline.
            fields={"t": self._t_offsets, "material": np.asarray(cloud.fields["material"], dtype=np.uint8)},
            frame_id="os_sensor",
        )
        self.points_pub.publish(cloud_to_msg(cloud, t_ns=self.env.time_ns, frame_id="os_sensor"))

    def publish_taught_path(self) -> None:
        """Publish the taught path (latched)."""
        xy = np.asarray(self.scenario.taught_path, dtype=np.float64)
        yaw = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
        self.path_pub.publish(path_to_msg(xy, yaw, t_ns=self.env.time_ns, frame_id=self.cfg.ros.odom_frame))

    # ------------------------------------------------------------------ the loop
    def progress(self) -> float:
        """True progress along the taught path (m)."""
        x, y, _ = self.env.true_pose
        self._p_true = float(self.path.project(float(x), float(y), last_p=self._p_true)[0])
        return self._p_true

    def wait_for_navigator(self, timeout_s: float) -> bool:
        """Wait until the navigator's cmd_vel publisher and ~/resume service are on the bus."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if (
                self.count_publishers(self.cfg.ros.cmd_vel_topic) > 0
                and self.resume_client.service_is_ready()
            ):
                return True
            time.sleep(0.05)
        return False

    def drive(self, *, max_time_s: float | None = None, stop: threading.Event | None = None) -> SimOutcome:
        """Run the robot until the route end, ``max_time_s`` of simulated time or ``stop``."""
        rc, env = self.cfg.ros, self.env
        stop = stop or threading.Event()
        limit = (
            max_time_s
            if max_time_s is not None
            else 4.0 * self.path.length / self.cfg.navigation.cruise_speed + 120
        )
        goal = self.path.length - self.cfg.navigation.goal_tolerance_m
        scan_period, dt = 1.0 / rc.sim_scan_hz, rc.sim_step_s
        out = SimOutcome(
            scene=str(getattr(self.scenario, "name", "")),
            seed=int(env.seed),
            completed=False,
            sim_time_s=0.0,
            wall_s=0.0,
            distance_m=0.0,
            progress_m=0.0,
            route_m=float(self.path.length),
            collisions=0,
            scans=0,
        )
        self.publish_taught_path()
        start = wall0 = time.monotonic()
        sim0 = env.time_s
        next_scan = env.time_s
        in_collision = False
        while not stop.is_set() and env.time_s < limit:
            if self.progress() >= goal:
                out.completed = True
                break
            with self._lock:
                request = self._requests.popleft() if self._requests else None
            if request is not None:
                self._take_over(request, out)
                wall0, sim0 = time.monotonic(), env.time_s
                next_scan = env.time_s
                continue
            ahead = (env.time_s - sim0) / rc.sim_rate - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)
            if env.time_s >= next_scan - 1e-9:
                self.publish_scan()
                out.scans += 1
                next_scan += scan_period
            with self._lock:
                v, w = self._cmd if time.monotonic() - self._cmd_at <= _CMD_TIMEOUT_S else (0.0, 0.0)
            res = env.step(v, w, dt)
            if res.collided and not in_collision:
                out.collisions += 1
            in_collision = bool(res.collided)
            self.publish_state()
        out.sim_time_s = float(env.time_s)
        out.wall_s = time.monotonic() - start
        out.distance_m = float(env.distance_m)
        out.progress_m = self.progress()
        with self._lock:
            events = list(self.events)
        out.events = len(events)
        out.queries = [
            {k: e.get(k) for k in ("region_id", "class", "tau", "scores", "failed", "centroid")}
            for e in events
            if e.get("kind") == "query"
        ]
        out.reason = "route end reached" if out.completed else ("stopped" if stop.is_set() else "time limit")
        return out

    def _take_over(self, ev: dict[str, Any], out: SimOutcome) -> None:
        from pivot_nav.navigation import InterventionReason, InterventionRequest

        regions = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in ev.get("regions", [])]
        pose = tuple(float(v) for v in ev.get("pose", self.env.pose))
        req = InterventionRequest(
            t_s=float(ev.get("t_s", self.env.time_s)),
            pose=(pose[0], pose[1], pose[2]),
            p_m=float(ev.get("p_m", 0.0)),
            reason=InterventionReason(str(ev.get("reason", "no-go"))),
            regions=regions,
            block_end_m=float(ev.get("block_end_m", 0.0)),
            region_ids=tuple(ev.get("region_ids", ())),
        )
        takeover = self.operator.take_over(self.env, req, p_m=self.progress())
        out.interventions.append(takeover.record.to_dict())
        self._p_true = takeover.p_end_m
        # Let the navigator see the robot at the handover point before it is handed back.
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            self.env.step(0.0, 0.0, self.cfg.ros.sim_step_s)
            self.publish_state()
            self.publish_scan()
            time.sleep(0.1)
        out.resumes.append(self._call_resume())

    def _call_resume(self, timeout_s: float = 10.0) -> dict[str, Any]:
        if not self.resume_client.wait_for_service(timeout_sec=timeout_s):
            raise RosError("the navigator's ~/resume service is not available")
        future = self.resume_client.call_async(Trigger.Request())
        t_end = time.monotonic() + timeout_s
        while not future.done() and time.monotonic() < t_end:
            time.sleep(0.01)
        if not future.done():
            raise RosError(f"~/resume did not answer within {timeout_s} s")
        resp = future.result()
        if resp is None:
            raise RosError("~/resume answered nothing")
        return {"success": bool(resp.success), "message": str(resp.message), "t_s": float(self.env.time_s)}


def run_sim_robot(
    scenario: Any,
    cfg: PivotConfig,
    *,
    seed: int,
    ros_args: list[str],
    wait_s: float = 30.0,
    max_time_s: float | None = None,
) -> SimOutcome:
    """Start ``pivot_sim``, wait for the navigator, drive the scene, return what happened.

    Raises:
        RosError: the navigator did not appear within ``wait_s``.
    """
    import signal

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from pivot_nav.ros.node import spin_until_stopped

    stop, spin_stop = threading.Event(), threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    prepare_transport(cfg)
    rclpy.init(args=["pivot", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    robot = SimRobot(scenario, cfg, seed=seed)
    spinner = threading.Thread(
        target=spin_until_stopped, args=(robot,), kwargs={"threads": 2, "stop": spin_stop}
    )
    spinner.start()
    try:
        robot.publish_state()
        if not robot.wait_for_navigator(wait_s):
            raise RosError(
                f"no navigator on the bus after {wait_s} s (cmd_vel publisher and pivot_navigator/resume)"
            )
        return robot.drive(max_time_s=max_time_s, stop=stop)
    finally:
        spin_stop.set()
        spinner.join(timeout=5.0)
        robot.destroy_node()
        rclpy.try_shutdown()
