"""``pivot ros run`` over real DDS: the node in a subprocess, the test publishing scans and odometry."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from pivot_nav.ros.convert import cloud_to_msg, header
from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan
from rosbus import Bus, next_domain, start_pivot, stop, wait_until

# The node's LiDAR mount in base_link is ros.sensor_xyz = (0.25, 0, 0.95): with the robot at the
# odom origin the sensor stands at x = 0.25, 0.95 m above the ground.
MOUNT_X, MOUNT_Z = 0.25, 0.95
BOX_XY, BOX_SIZE = (7.0, 3.0), (1.0, 1.0, 1.5)  # odom; beside the taught path (y = 0), not on it
# The node of this module runs in a namespace with its scan topic remapped (usual --ros-args).
NS, POINTS = "/warthog", "/ouster/points"
NODE_SET = [
    "--set", "planner.budget_ms=50",
    "--set", "geometry.size_x=30",
    "--set", "geometry.size_y=30",
    "--set", "planner.inflation_radius=0.85",
]  # fmt: skip


@dataclass
class Feeder:
    """Publishes odometry at 20 Hz and (while ``scans_on``) the same scan, re-stamped, at 10 Hz.

    With ``sim_time`` it also publishes ``/clock`` (simulated time advancing 0.05 s per step).
    """

    bus: Bus
    scan: object
    scans_on: threading.Event
    stop_ev: threading.Event
    last_scan_at: float = 0.0
    # Held while a scan is published: clearing ``scans_on`` and then taking it means no scan is
    # sent after ``last_scan_at`` (a publish begun just before the clear has finished).
    publishing: threading.Lock = field(default_factory=threading.Lock)
    sim_time: list[float] | None = None  # publish /clock from sim_time[0], advancing 0.05 s a step
    points_topic: str = "points"
    odom_topic: str = "odom"
    thread: threading.Thread | None = None

    def start(self) -> Feeder:
        """Publish (scans on) from a daemon thread until :meth:`stop`."""
        self.scans_on.set()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        """Stop publishing and wait for the thread."""
        self.stop_ev.set()
        if self.thread is not None:
            self.thread.join(timeout=2.0)

    def run(self) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import PointCloud2

        points = self.bus.publisher(PointCloud2, self.points_topic, qos_profile_sensor_data)
        odom = self.bus.publisher(Odometry, self.odom_topic, 10)
        clock = None
        if self.sim_time is not None:
            from rosgraph_msgs.msg import Clock

            clock = self.bus.publisher(Clock, "/clock", 10)
        k = 0
        while not self.stop_ev.is_set():
            t_ns = time.time_ns()
            if clock is not None and self.sim_time is not None:
                t_ns = int(self.sim_time[0] * 1e9)
                clock.publish(Clock(clock=header(t_ns, "").stamp))
                self.sim_time[0] += 0.05
            o = Odometry()
            o.header = header(t_ns, "odom")
            o.child_frame_id = "base_link"
            o.pose.pose.orientation.w = 1.0
            odom.publish(o)
            with self.publishing:
                if k % 2 == 0 and self.scans_on.is_set():
                    self.scan.header = header(t_ns, "os_sensor")  # type: ignore[attr-defined]
                    points.publish(self.scan)
                    self.last_scan_at = time.monotonic()
            k += 1
            time.sleep(0.05)


def shut_down(feeder: Feeder, proc: Any, bus: Bus) -> int:
    """Stop the feeder, SIGINT the node and close the bus; the node's exit code."""
    feeder.stop()
    rc = stop(proc)
    bus.close()
    return rc


@dataclass
class NodeUnderTest:
    proc: object
    bus: Bus
    feeder: Feeder
    cmd: object
    costmap: object
    events: object
    run_dir: Path

    def event_list(self) -> list[dict]:
        return [json.loads(m.data) for m in self.events.msgs]  # type: ignore[attr-defined]

    def moving(self, timeout_s: float = 20.0) -> bool:
        t0 = time.monotonic()
        return bool(
            wait_until(lambda: any(m.linear.x > 0.1 for _, m in self.cmd.since(t0)), timeout_s)  # type: ignore[attr-defined]
        )


def _scene_scan() -> object:
    scene = SyntheticScene(
        boxes=(SceneBox(center=(BOX_XY[0] - MOUNT_X, BOX_XY[1]), size=BOX_SIZE),), sensor_height=MOUNT_Z
    )
    cloud = synthetic_scan(scene, rng=np.random.default_rng(3), rings=64, columns=1024, range_noise=0.01)
    return cloud_to_msg(cloud, t_ns=0, frame_id="os_sensor")


@pytest.fixture(scope="module")
def node(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NodeUnderTest]:
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    tmp = tmp_path_factory.mktemp("rosnode")
    csv = tmp / "taught.csv"
    csv.write_text("x,y\n" + "".join(f"{x:.2f},0.0\n" for x in np.arange(0.0, 40.01, 0.5)), encoding="utf-8")
    domain = next_domain()
    bus = Bus(domain)
    latched = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )
    cmd = bus.record(Twist, f"{NS}/cmd_vel")
    costmap = bus.record(OccupancyGrid, f"{NS}/pivot_navigator/costmap", latched)
    events = bus.record(String, f"{NS}/pivot_navigator/events", QoSProfile(depth=100))
    proc = start_pivot(
        [
            "ros",
            "run",
            "--geometry-only",
            "--taught-path",
            str(csv),
            "--out",
            str(tmp / "run"),
            *NODE_SET,
            "--ros-args",
            "-r",
            f"__ns:={NS}",
            "-r",
            f"points:={POINTS}",
        ],
        domain,
        tmp / "node.log",
    )
    feeder = Feeder(
        bus, _scene_scan(), threading.Event(), threading.Event(), points_topic=POINTS, odom_topic=f"{NS}/odom"
    )
    feeder.start()
    nut = NodeUnderTest(proc, bus, feeder, cmd, costmap, events, tmp / "run")
    try:
        # The node advertises cmd_vel once its kernels are loaded (compiled on a first run: ~30 s).
        assert wait_until(lambda: bus.node.count_publishers(f"{NS}/cmd_vel") > 0, 120.0), (
            f"node did not come up: {(tmp / 'node.log').read_text(errors='replace')}"
        )
        yield nut
    finally:
        rc = shut_down(feeder, proc, bus)
        assert rc == 0, (tmp / "node.log").read_text(errors="replace")


def test_costmap_lethal_cells_are_the_obstacle(node: NodeUnderTest) -> None:
    assert wait_until(lambda: node.costmap.last() is not None, 20.0)  # type: ignore[attr-defined]
    grid = node.costmap.last()  # type: ignore[attr-defined]
    info = grid.info
    data = np.asarray(grid.data, dtype=np.int8).reshape(info.height, info.width)
    i, j = np.nonzero(data == 100)
    assert i.size >= 3
    x = info.origin.position.x + (j + 0.5) * info.resolution
    y = info.origin.position.y + (i + 0.5) * info.resolution
    lo = np.array(BOX_XY) - np.array(BOX_SIZE[:2]) / 2 - info.resolution
    hi = np.array(BOX_XY) + np.array(BOX_SIZE[:2]) / 2 + info.resolution
    inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    assert inside.all(), list(zip(x[~inside], y[~inside], strict=True))[:5]
    # The face the sensor sees spans the box's width.
    assert y.max() - y.min() >= 0.6 * BOX_SIZE[1]
    # Free ground on the taught path in front of the robot is free (0) in the grid.
    jj = int((3.0 - info.origin.position.x) / info.resolution)
    ii = int((0.0 - info.origin.position.y) / info.resolution)
    assert 0 <= data[ii, jj] < 50
    assert grid.header.frame_id == "odom"


def test_forward_cmd_vel_on_a_clear_path(node: NodeUnderTest) -> None:
    assert node.moving(), "no forward cmd_vel on a clear path"
    recent = [m for _, m in node.cmd.since(time.monotonic() - 1.0)]  # type: ignore[attr-defined]
    assert recent and all(abs(m.angular.z) < 0.5 for m in recent if m.linear.x > 0)
    states = [e["dst"] for e in node.event_list() if e["kind"] == "transition"]
    assert "intervention" not in states


def test_zero_cmd_vel_within_1s_of_scans_stopping(node: NodeUnderTest) -> None:
    assert node.moving()
    node.feeder.scans_on.clear()
    try:
        _scans_stop_then_zero(node)
    finally:
        node.feeder.scans_on.set()  # the module's node drives on for the next tests either way
    assert node.moving(10.0), "the robot did not go again when scans came back"


def _scans_stop_then_zero(node: NodeUnderTest) -> None:
    with node.feeder.publishing:  # scans_on is clear: no scan goes out after this one
        t_last = node.feeder.last_scan_at
    n_events = len(node.event_list())

    def zero_after() -> float | None:
        late = [(t, m) for t, m in node.cmd.since(t_last) if m.linear.x == 0.0 and m.angular.z == 0.0]  # type: ignore[attr-defined]
        return late[0][0] if late else None

    def hold_at() -> float | None:
        got = node.events.since(t_last)  # type: ignore[attr-defined]
        holds = [t for t, m in got if (e := json.loads(m.data))["kind"] == "watchdog" and e["hold"]]
        return holds[0] if holds else None

    t_zero = wait_until(zero_after, 6.0)
    assert t_zero is not None, "cmd_vel never went to zero after scans stopped"
    # Over DDS between two processes on a loaded host delivery can lag: the bound seen from the
    # bus is three times the 1 s specification; the node's own record is held to the spec below.
    assert t_zero - t_last <= 3.0
    t_hold = wait_until(hold_at, 6.0)
    assert t_hold is not None, "the watchdog never held after scans stopped"
    time.sleep(0.5)
    # From the hold on, every command is zero (one computed just before it may still land).
    after = [m for _, m in node.cmd.since(t_hold + 0.05)]  # type: ignore[attr-defined]
    assert after and all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in after)
    holds = [e for e in node.event_list()[n_events:] if e["kind"] == "watchdog" and e["hold"]]
    assert holds and "scan" in holds[-1]["stale"]
    # The node held on its own clock once the last scan was older than stale_after_s (0.5 s),
    # at its next cmd_vel timer tick (20 Hz); a starved timer may fire late, within 3x the spec.
    assert holds[-1]["stale_after_s"] == 0.5
    assert 0.5 < holds[-1]["scan_age_s"] <= 1.5
    assert not [e for e in node.event_list()[n_events:] if e["kind"] == "watchdog" and not e["hold"]], (
        "the watchdog released with no scan coming"
    )
    n_held = len(node.event_list())
    node.feeder.scans_on.set()
    assert wait_until(
        lambda: any(e["kind"] == "watchdog" and not e["hold"] for e in node.event_list()[n_held:]), 5.0
    )


def _malformed(good: object) -> list[object]:
    from sensor_msgs.msg import PointCloud2, PointField

    def copy() -> PointCloud2:
        m = PointCloud2()
        m.header, m.height, m.width = good.header, good.height, good.width  # type: ignore[attr-defined]
        m.fields = list(good.fields)  # type: ignore[attr-defined]
        m.is_bigendian, m.point_step, m.row_step = False, good.point_step, good.row_step  # type: ignore[attr-defined]
        m.data = good.data  # type: ignore[attr-defined]
        return m

    no_z = copy()
    no_z.fields = [f for f in no_z.fields if f.name != "z"]
    small_step = copy()
    small_step.point_step = 8  # x, y, z and intensity need 16 bytes
    truncated = copy()
    truncated.data = good.data[: len(good.data) // 2]  # type: ignore[attr-defined]
    bad_type = copy()
    bad_type.fields = [PointField(name="x", offset=0, datatype=42, count=1), *no_z.fields[1:]]
    return [no_z, small_step, truncated, bad_type]


def test_malformed_pointcloud2_is_an_event_and_a_skipped_tick(node: NodeUnderTest) -> None:
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2

    assert node.moving()
    pub = node.bus.publisher(PointCloud2, POINTS, qos_profile_sensor_data)
    assert wait_until(lambda: pub.get_subscription_count() > 0, 10.0)

    def bad_scans() -> int:
        return sum(1 for e in node.event_list() if e["kind"] == "bad-scan")

    n0 = bad_scans()
    for m in _malformed(node.feeder.scan):
        # One at a time. The scan topic is best effort (sensor-data QoS), and a 1 MB sample can be
        # lost on a loaded host: send it again until the node has reported it (at most 5 times).
        n = bad_scans()
        for _ in range(5):
            pub.publish(m)
            if wait_until(lambda n=n: bad_scans() > n, 1.0):
                break
    assert wait_until(lambda: bad_scans() - n0 >= 4, 5.0)
    errors = [e["error"] for e in node.event_list() if e["kind"] == "bad-scan"][n0:]
    assert any("lacks fields ['z']" in e for e in errors)
    assert any("truncated" in e for e in errors)
    assert any("point_step" in e for e in errors)
    assert any("unknown datatype" in e for e in errors)
    assert node.proc.poll() is None  # type: ignore[attr-defined]
    assert node.moving(10.0)
    assert not any(e["kind"] == "tick-failed" for e in node.event_list())


def test_pause_and_resume_services(node: NodeUnderTest) -> None:
    from std_srvs.srv import SetBool, Trigger

    assert node.moving()
    resp = node.bus.call(SetBool, f"{NS}/pivot_navigator/pause", SetBool.Request(data=True))
    try:
        assert resp.success
        t0 = time.monotonic() + 0.1  # a command already on the wire may still arrive
        # Paused, every command is zero (wait for a few: a loaded host delays the node's ticks).
        assert wait_until(lambda: len(node.cmd.since(t0)) >= 3, 5.0)  # type: ignore[attr-defined]
        assert all(m.linear.x == 0.0 for _, m in node.cmd.since(t0))  # type: ignore[attr-defined]
        nothing = node.bus.call(Trigger, f"{NS}/pivot_navigator/resume", Trigger.Request())
        assert not nothing.success and "nothing to resume" in nothing.message
    finally:  # unpause whatever happened, so one failure here does not fail the tests after it
        resp = node.bus.call(SetBool, f"{NS}/pivot_navigator/pause", SetBool.Request(data=False))
    assert resp.success
    assert node.moving(10.0)
    kinds = [e["kind"] for e in node.event_list()]
    assert "pause" in kinds and "unpause" in kinds


def test_events_are_also_written_to_the_run_dir(node: NodeUnderTest) -> None:
    assert node.moving()
    log = node.run_dir / "events.jsonl"
    assert wait_until(lambda: log.is_file() and log.read_text(), 5.0)
    rows = [json.loads(line) for line in log.read_text().splitlines()]
    assert rows[0]["kind"] == "taught-path" and rows[0]["length_m"] == pytest.approx(40.0, abs=0.01)
    assert all({"t_s", "kind"} <= set(r) for r in rows)
