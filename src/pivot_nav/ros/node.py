"""``pivot ros run``: the PIVOT navigator as the ROS 2 node ``pivot_navigator``.

Callbacks and threads::

    executor (one thread)   points -> check the layout, stamp the arrival (freshness), hand the
                                      scan to the tick thread (the newest replaces one not taken)
                            odom   -> latest pose
                            cmd_vel timer (cmd_rate_hz, steady clock): watchdog, then the tracker
                                      on the last plan, zero unless NOMINAL and fresh
                            ~/pause (std_srvs/SetBool)
                            ~/resume (std_srvs/Trigger), taught_path (latched Path): under the
                                      navigator's lock, between two ticks
    tick thread             the newest scan -> decode -> Navigator.tick -> cmd_vel, ~/costmap,
                                      ~/plan, ~/regions, ~/state

A slow tick therefore never delays the cmd_vel timer or the watchdog (only a resume or a new
taught path waits for the tick in progress, once). The executor is rclpy's C++ events executor
where the installed rclpy has one (``rclpy.experimental``; otherwise its single-threaded
executor): a Python executor spinning several threads costs a fifth to a half of a core on its
own and holds the interpreter lock the tick needs. The watchdog runs on the
steady clock, so it also fires when ``/clock`` stops; it zeroes cmd_vel with an event when the
last scan or odometry arrived more than ``stale_after_s`` ago or ROS time jumped back, and lets
the robot go again when fresh data arrives. Under ``use_sim_time`` nothing runs before the first
``/clock`` (ROS time 0): the watchdog holds and no tick is made, so every event carries simulated
time. A malformed PointCloud2 is an event and a skipped tick. Every event (the navigator's and
the node's) is one JSON object on ``~/events``.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import rclpy
from nav_msgs.msg import OccupancyGrid, Odometry
from nav_msgs.msg import Path as PathMsg
from numpy.typing import NDArray
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from pivot_nav.config import PivotConfig
from pivot_nav.errors import PivotError
from pivot_nav.navigation import NavEvent, Navigator, NavState
from pivot_nav.ros import RosError, prepare_transport
from pivot_nav.ros.convert import (
    check_cloud_layout,
    cloud_from_msg,
    costmap_to_msg,
    event_json,
    odom_pose,
    path_from_msg,
    path_to_msg,
    regions_to_markers,
    sensor_pose,
    twist_msg,
)
from pivot_nav.transforms import pose_to_matrix

__all__ = ["PivotNode", "RosClock", "make_navigator", "run_node", "spin_until_stopped"]

_NS = 1_000_000_000
_MAX_BACKDATE_S = 10.0
"""A scan stamped up to this long ago (by the node's clock) counts from its stamp; an older stamp
means the clocks disagree, and its arrival time counts."""


class RosClock:
    """The navigator's clock on a robot: the node's ROS clock (``/clock`` when use_sim_time)."""

    def __init__(self, node: Node) -> None:
        self._clock = node.get_clock()

    def now(self) -> float:
        """Current ROS time (s)."""
        return float(self._clock.now().nanoseconds) / _NS


def make_navigator(
    path: Any,
    cfg: PivotConfig,
    *,
    assessor: Any | None,
    on_event: Callable[[NavEvent], None],
    clock: RosClock,
) -> Navigator:
    """The one place the node builds its navigator (geometry-only when ``assessor`` is None).

    The navigator reads ``clock`` (ROS time, ``/clock`` under use_sim_time) for its log, for
    query deadlines and to take in answers; VLM queries run in the background.
    """
    return Navigator(
        path, cfg, assessor=assessor, semantic=assessor is not None, on_event=on_event, clock=clock
    )


@dataclass
class _Shared:
    """State shared by the two groups; guarded by ``PivotNode._lock`` for short reads/writes only."""

    pose6: NDArray[np.float64] | None = None
    odom_at: float | None = None  # steady-clock arrival (s)
    scan_at: float | None = None
    plan: Any = None
    speed_limit: float | None = None
    state: str = "no-taught-path"
    paused: bool = False
    held: bool = True  # watchdog holding
    last_ros_ns: int | None = None


class PivotNode(Node):
    """The navigator node. See the module docstring for topics, services and threads.

    Args:
        cfg: configuration (``ros`` section for topics and the watchdog; the rest for the navigator).
        path: the taught path (``TaughtPath``); None: wait for the latched ``taught_path`` topic.
        assessor: semantic assessor; None runs geometry-only.
        events_file: a text file that receives every event as one JSON line (the run dir's log).
        context: rclpy context (tests use one per ROS domain).
    """

    def __init__(
        self,
        cfg: PivotConfig,
        *,
        path: Any | None = None,
        assessor: Any | None = None,
        events_file: TextIO | None = None,
        context: Any = None,
    ) -> None:
        super().__init__(cfg.ros.node_name, context=context)
        from pivot_nav.navigation.tracker import Tracker

        self.cfg = cfg
        rc = cfg.ros
        self.stamped = bool(self.declare_parameter("cmd_vel_stamped", rc.cmd_vel_stamped).value)
        self.stale_after_s = float(self.declare_parameter("stale_after_s", rc.stale_after_s).value)
        self.cmd_rate_hz = float(self.declare_parameter("cmd_rate_hz", rc.cmd_rate_hz).value)
        if not (self.stale_after_s > 0 and self.cmd_rate_hz > 0):
            raise RosError(
                f"parameters stale_after_s={self.stale_after_s} and cmd_rate_hz={self.cmd_rate_hz} "
                "must be > 0"
            )
        self.assessor = assessor
        self._events_file = events_file
        self._lock = threading.Lock()
        self._log_lock = threading.Lock()
        self._sh = _Shared()
        self._tracker = Tracker(cfg.robot, cfg.navigation)
        self._mount = pose_to_matrix(np.array([*rc.sensor_xyz, *rc.sensor_rpy], dtype=np.float64))
        self._nav_clock = RosClock(self)
        self._ticks = 0
        self._memory_key: tuple[Any, ...] = ()
        self._last_plan: Any = None
        self._said: set[str] = set()
        self.nav: Navigator | None = None

        # The tick thread: the newest scan not yet taken, the navigator's lock (a tick, a resume
        # and a new taught path never overlap) and the thread's stop flag.
        self._scan_cv = threading.Condition()
        self._pending: PointCloud2 | None = None
        self._closing = False
        self._nav_lock = threading.Lock()
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        from geometry_msgs.msg import Twist, TwistStamped

        self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist, rc.cmd_vel_topic, 10)
        self.costmap_pub = self.create_publisher(OccupancyGrid, "~/costmap", latched)
        self.plan_pub = self.create_publisher(PathMsg, "~/plan", 10)
        self.regions_pub = self.create_publisher(MarkerArray, "~/regions", latched)
        self.state_pub = self.create_publisher(String, "~/state", latched)
        self.events_pub = self.create_publisher(String, "~/events", QoSProfile(depth=100))

        # One subscription to the scans: it stamps arrivals (the watchdog's freshness), reports
        # malformed messages even while a tick runs, and hands the newest scan to the tick thread.
        self.create_subscription(PointCloud2, rc.points_topic, self._on_points, qos_profile_sensor_data)
        self.create_subscription(Odometry, rc.odom_topic, self._on_odom, qos_profile_sensor_data)
        self.create_service(Trigger, "~/resume", self._on_resume)
        self.create_service(SetBool, "~/pause", self._on_pause)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / self.cmd_rate_hz, self._on_timer, clock=steady)
        if path is not None:
            self._set_path(path, source="file")
        else:
            self.create_subscription(PathMsg, rc.taught_path_topic, self._on_taught_path, latched)
        self._publish_state("no-taught-path" if self.nav is None else NavState.NOMINAL.value)
        self._ticker = threading.Thread(target=self._tick_loop, name="pivot-tick", daemon=True)
        self._ticker.start()

    def destroy_node(self) -> None:
        """Stop the tick thread (after the tick in progress), then destroy the node."""
        self.stop_ticking()
        super().destroy_node()

    def stop_ticking(self) -> None:
        """Let the tick in progress finish and the tick thread end; scans after it are not ticked."""
        with self._scan_cv:
            self._closing = True
            self._pending = None
            self._scan_cv.notify_all()
        if self._ticker.is_alive() and threading.current_thread() is not self._ticker:
            self._ticker.join(timeout=10.0)

    def _tick_loop(self) -> None:
        while True:
            with self._scan_cv:
                while self._pending is None and not self._closing:
                    self._scan_cv.wait()
                if self._closing:
                    return
                msg, self._pending = self._pending, None
            with self._nav_lock:
                try:
                    self._tick(msg)
                except Exception as exc:  # a bad scan or a bug holds the robot, never kills the thread
                    with self._lock:
                        self._sh.plan = None
                    self.publish_cmd(0.0, 0.0)
                    self.emit("tick-failed", error=f"{type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ events
    def now_s(self) -> float:
        """ROS time (s)."""
        return self._nav_clock.now()

    def _now_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def emit(self, kind: str, /, **data: Any) -> None:
        """Publish one node event (the navigator's record shape: t_s, kind, data) on ``~/events``."""
        self._publish_record({"t_s": self.now_s(), "kind": kind, **data})

    def _publish_record(self, record: dict[str, Any]) -> None:
        text = event_json(record)
        self.events_pub.publish(String(data=text))
        if self._events_file is not None:
            with self._log_lock:
                self._events_file.write(text + "\n")
                self._events_file.flush()

    def _on_nav_event(self, ev: NavEvent) -> None:
        self._publish_record(ev.to_dict())
        if ev.kind == "transition":
            dst = str(ev.data.get("dst", ""))
            with self._lock:
                self._sh.state = dst
                if dst != NavState.NOMINAL.value:
                    self._sh.plan = None  # hold at once, even while the tick still runs
            self._publish_state(dst)

    def _say_once(self, key: str, kind: str, **data: Any) -> None:
        if key not in self._said:
            self._said.add(key)
            self.emit(kind, **data)

    def _publish_state(self, state: str) -> None:
        self.state_pub.publish(String(data=state))

    # ------------------------------------------------------------------ inputs (io group)
    def _on_points(self, msg: PointCloud2) -> None:
        try:
            check_cloud_layout(msg, source=self.cfg.ros.points_topic)
        except PivotError as exc:
            self.emit("bad-scan", error=f"{type(exc).__name__}: {exc}")
            return
        at = time.monotonic()
        stamp_ns = int(msg.header.stamp.sec) * _NS + int(msg.header.stamp.nanosec)
        age_s = (self.get_clock().now().nanoseconds - stamp_ns) / _NS
        if 0.0 < age_s <= _MAX_BACKDATE_S:
            # When the sensor's clock agrees with ours, a scan handled late (a busy executor) is as
            # old as its stamp says, not fresh: the watchdog must not release on it.
            at -= age_s
        with self._lock:
            self._sh.scan_at = max(at, self._sh.scan_at) if self._sh.scan_at is not None else at
        with self._scan_cv:
            if not self._closing:
                self._pending = msg  # a scan not taken yet is replaced: the tick runs on the newest
                self._scan_cv.notify()

    def _on_odom(self, msg: Odometry) -> None:
        pose6 = odom_pose(msg)
        if not np.isfinite(pose6).all():
            self._say_once(
                "bad-odom", "bad-odom", error="odometry pose is not finite or its quaternion is zero"
            )
            return
        with self._lock:
            self._sh.pose6 = pose6
            self._sh.odom_at = time.monotonic()

    def _on_pause(self, req: SetBool.Request, resp: SetBool.Response) -> SetBool.Response:
        with self._lock:
            self._sh.paused = bool(req.data)
        self.emit("pause" if req.data else "unpause", by="~/pause")
        if req.data:
            self.publish_cmd(0.0, 0.0)
        resp.success = True
        resp.message = "paused" if req.data else "running"
        return resp

    def _on_timer(self) -> None:
        ros_ns = self._now_ns()
        now = time.monotonic()
        with self._lock:
            sh = self._sh
            jumped = sh.last_ros_ns is not None and ros_ns < sh.last_ros_ns
            if jumped:
                # Data stamped before the jump is not fresh any more: wait for new scans and odometry.
                sh.scan_at = sh.odom_at = None
                sh.plan = None
            prev_ros = sh.last_ros_ns
            sh.last_ros_ns = ros_ns
            stale = [
                name
                for name, at in (("scan", sh.scan_at), ("odom", sh.odom_at))
                if at is None or now - at > self.stale_after_s
            ]
            if ros_ns <= 0:
                stale.append("clock")  # use_sim_time before the first /clock: no time to act at
            was_held = sh.held
            sh.held = bool(stale)
            plan, limit, state, paused, pose6 = sh.plan, sh.speed_limit, sh.state, sh.paused, sh.pose6
            ages = {
                "scan_age_s": None if sh.scan_at is None else round(now - sh.scan_at, 3),
                "odom_age_s": None if sh.odom_at is None else round(now - sh.odom_at, 3),
            }
        if jumped:
            self.emit("clock-jump", src_s=(prev_ros or 0) / _NS, dst_s=ros_ns / _NS)
        if stale and not was_held:
            self.emit("watchdog", hold=True, stale=stale, stale_after_s=self.stale_after_s, **ages)
        elif was_held and not stale and self.nav is not None:
            self.emit("watchdog", hold=False, stale=[], stale_after_s=self.stale_after_s, **ages)
        v = omega = 0.0
        if (
            not stale
            and not paused
            and state == NavState.NOMINAL.value
            and plan is not None
            and pose6 is not None
        ):
            try:
                cmd = self._tracker.command((pose6[0], pose6[1], pose6[5]), plan, speed_limit=limit)
                v, omega = float(cmd.v), float(cmd.omega)
            except PivotError as exc:
                self._say_once("tracker", "tracker-failed", error=f"{type(exc).__name__}: {exc}")
        self.publish_cmd(v, omega)

    def publish_cmd(self, v: float, omega: float, *, stamp_ns: int | None = None) -> None:
        """Publish one velocity command (Twist or TwistStamped in the base frame).

        A TwistStamped computed from a scan carries that scan's stamp (scan-to-command latency
        can be traced end to end); the timer's commands carry the current time.
        """
        t_ns = self._now_ns() if stamp_ns is None else int(stamp_ns)
        self.cmd_pub.publish(
            twist_msg(v, omega, stamped=self.stamped, t_ns=t_ns, frame_id=self.cfg.ros.base_frame)
        )

    # ------------------------------------------------------------------ navigation (nav group)
    def _set_path(self, path: Any, *, source: str) -> None:
        nav = make_navigator(
            path, self.cfg, assessor=self.assessor, on_event=self._on_nav_event, clock=self._nav_clock
        )
        self.emit("taught-path", source=source, length_m=float(path.length))  # before any watchdog release
        with self._lock:
            self._sh.state = NavState.NOMINAL.value
            self._sh.plan = None
        self._memory_key = ()
        old, self.nav = self.nav, nav
        if old is not None:
            old.close()  # a new route: the old one's queries in flight are cancelled

    def _on_taught_path(self, msg: PathMsg) -> None:
        from pivot_nav.planning import TaughtPath

        xy = path_from_msg(msg)
        try:
            if xy.shape[0] < 2 or not np.isfinite(xy).all():
                raise RosError(f"taught_path has {xy.shape[0]} poses; at least 2 finite ones are needed")
            path = TaughtPath.from_points(xy)
        except PivotError as exc:
            self.emit("bad-taught-path", error=f"{type(exc).__name__}: {exc}")
            return
        with self._nav_lock:
            self._set_path(path, source="topic")

    def _on_resume(self, req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        with self._nav_lock:
            return self._resume(resp)

    def _resume(self, resp: Trigger.Response) -> Trigger.Response:
        nav = self.nav
        with self._lock:
            pose6 = self._sh.pose6
        if nav is None or nav.state is not NavState.INTERVENTION or pose6 is None:
            resp.success = False
            state = "waiting for a taught path" if nav is None else nav.state.value
            resp.message = f"nothing to resume: state is {state}" + (
                "" if pose6 is not None else ", no odometry"
            )
            return resp
        nav.resume((float(pose6[0]), float(pose6[1]), float(pose6[5])), self.now_s(), why="operator resumed")
        resp.success = True
        resp.message = "resumed"
        return resp

    def _tick(self, msg: PointCloud2) -> None:
        try:
            cloud = cloud_from_msg(msg, source=self.cfg.ros.points_topic)
        except PivotError:
            return  # reported by _on_points
        with self._lock:
            pose6, paused = self._sh.pose6, self._sh.paused
        nav = self.nav
        if self._now_ns() <= 0:
            # use_sim_time and no /clock yet: the navigator's events and answers need a time.
            if "no-clock" not in self._said:
                self._said.add("no-clock")
                self.get_logger().info("use_sim_time is set and no /clock has arrived yet: waiting")
            return
        if nav is None:
            self._say_once("no-path", "not-ready", reason="no taught path yet (topic or --taught-path)")
            return
        if pose6 is None:
            self._say_once("no-odom", "not-ready", reason="no odometry yet")
            return
        if paused or nav.state in (NavState.INTERVENTION, NavState.DONE):
            return
        pose = (float(pose6[0]), float(pose6[1]), float(pose6[5]))
        # t: the navigator's clock; a tick that raises is held by _tick_loop
        step = nav.tick(cloud, pose, sensor_pose(pose6, self._mount))
        self._ticks += 1
        moving = step.state is NavState.NOMINAL and step.plan is not None
        with self._lock:
            self._sh.state = step.state.value
            self._sh.plan = step.plan if moving else None
            self._sh.speed_limit = step.speed_limit
            paused, fresh = self._sh.paused, not self._sh.held
        v, omega = (step.v, step.omega) if moving and fresh and not paused else (0.0, 0.0)
        self.publish_cmd(v, omega, stamp_ns=cloud.stamp_ns)
        self._publish_outputs(step)

    def _publish_outputs(self, step: Any) -> None:
        t_ns = self._now_ns()
        frame = self.cfg.ros.odom_frame
        if step.costmap is not None and (self._ticks % self.cfg.ros.costmap_every == 0 or step.queries):
            self.costmap_pub.publish(costmap_to_msg(step.costmap, t_ns=t_ns, frame_id=frame))
        if step.plan is not None and step.plan is not self._last_plan:
            self.plan_pub.publish(
                path_to_msg(step.plan.xy, getattr(step.plan, "yaw", None), t_ns=t_ns, frame_id=frame)
            )
        self._last_plan = step.plan
        memory = list(self.nav.memory) if self.nav is not None else []
        key = tuple((r.region_id, r.cls, len(r.cells_xy)) for r in memory)
        if key != self._memory_key:
            self._memory_key = key
            self.regions_pub.publish(regions_to_markers(memory, t_ns=t_ns, frame_id=frame))
        self._publish_state(step.state.value)


def spin_until_stopped(node: Node, *, threads: int, stop: threading.Event, context: Any = None) -> None:
    """Spin ``node`` until ``stop`` is set or the context shuts down: on one thread (rclpy's
    events executor where it has one, else its single-threaded executor) when ``threads`` is 1,
    else on a multi-threaded executor of ``threads`` threads."""
    if threads == 1:
        executor = single_executor(context)
    else:
        executor = MultiThreadedExecutor(num_threads=threads, context=context)
    executor.add_node(node)
    try:
        while not stop.is_set() and rclpy.ok(context=context):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.remove_node(node)  # no callback is dispatched to a node being destroyed
        executor.shutdown(timeout_sec=1.0)


def single_executor(context: Any = None) -> Any:
    """rclpy's events executor (C++, ``rclpy.experimental``) where the installed rclpy has it,
    else its single-threaded executor."""
    try:
        from rclpy.experimental import EventsExecutor  # type: ignore[attr-defined]
    except ImportError:  # rclpy before Kilted
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def run_node(
    cfg: PivotConfig,
    *,
    path: Any | None,
    assessor: Any | None,
    ros_args: list[str],
    events_path: Path | None = None,
    stop: threading.Event | None = None,
) -> None:
    """Start ``pivot_navigator`` and spin until SIGINT/SIGTERM (or ``stop``); zero cmd_vel on exit.

    Args:
        cfg: configuration tree.
        path: the taught path; None waits for the latched ``taught_path`` topic.
        assessor: semantic assessor (None: geometry-only).
        ros_args: command-line arguments for rclpy (``--ros-args -r ... -p ...``).
        events_path: append every event as a JSON line here.
        stop: set to stop spinning (signals set it too).
    """
    import signal

    from rclpy.signals import SignalHandlerOptions

    stop = stop or threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    # The executor's thread and the tick thread share the GIL: a 1 ms switch interval (default
    # 5 ms) lets a scan's tick go on while the timer or an odometry callback runs Python.
    sys.setswitchinterval(0.001)
    prepare_transport(cfg, profile_dir=None if events_path is None else events_path.parent)
    rclpy.init(args=["pivot", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    fh = events_path.open("a", encoding="utf-8") if events_path is not None else None
    node: PivotNode | None = None
    try:
        node = PivotNode(cfg, path=path, assessor=assessor, events_file=fh)
        spin_until_stopped(node, threads=cfg.ros.executor_threads, stop=stop)  # the tick has its own
        node.stop_ticking()
        node.publish_cmd(0.0, 0.0)
        node.emit("shutdown")
    finally:
        if node is not None:
            if node.nav is not None:
                node.nav.close()
            node.destroy_node()
        rclpy.try_shutdown()
        if fh is not None:
            fh.close()
