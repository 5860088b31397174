"""Benchmark: the ROS 2 node over real DDS (two processes on this machine).

- Scan-to-cmd_vel latency: this process publishes synthetic Ouster scans (64x1024 and
  128x1024; x, y, z, intensity float32) at 10 Hz with odometry at 20 Hz driving along a
  straight taught path at 1 m/s; the node (``pivot ros run --geometry-only``, default
  config, ``cmd_vel_stamped:=true``) answers each scan with a TwistStamped carrying the scan's
  stamp. Latency = arrival of that command here - the scan's stamp (both wall clock, one
  host): serialisation, DDS transport, decode, costmap, planner (reuse/extend), publish.
  p50/p95 over ``--scans`` scans after 20 warm-up scans, and the node's CPU use (utime +
  stime of its process over the window, % of one core). Target p95 <= 30 ms for 64x1024.
- cmd_vel rate while a VLM query is in flight: a wall across the path, the simulated VLM
  sleeping 5 s per answer (``sim.vlm.sleep``); rate of cmd_vel between the node's transition
  to the semantic state and the query's answer. Target >= 10 Hz.

Nothing is asserted. Run: ``python benchmarks/bench_ros.py [--scans N]``
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
LATENCY_TARGET_MS = 30.0
RATE_TARGET_HZ = 10.0
MOUNT_X, MOUNT_Z = 0.25, 0.95


def _start(args: list[str], domain: int, log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONPATH": str(REPO / "src")}
    cmd = [sys.executable, "-c", "from pivot_nav.cli.main import main; main()", *args]
    return subprocess.Popen(cmd, env=env, stdout=log.open("wb"), stderr=subprocess.STDOUT)


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _wait(cond, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if cond():
            return True
        time.sleep(0.02)
    return False


class _Bus:
    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.context import Context

        from pivot_nav.config import PivotConfig
        from pivot_nav.ros import prepare_transport
        from pivot_nav.ros.node import single_executor

        prepare_transport(PivotConfig())  # the node's transports (the node inherits the profile)
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("pivot_bench", context=self.ctx)
        # One thread, C++ where rclpy has it: this side's own overhead stays out of the latency.
        self.ex = single_executor(self.ctx)
        self.ex.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        try:
            while self.ctx.ok():
                self.ex.spin_once(timeout_sec=0.05)
        except Exception:
            pass

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _scan_msg(rings: int, scene_boxes: tuple = ()) -> object:  # type: ignore[type-arg]
    from pivot_nav.ros.convert import cloud_to_msg
    from pivot_nav.terrain.synthetic import SyntheticScene, synthetic_scan

    scene = SyntheticScene(boxes=scene_boxes, sensor_height=MOUNT_Z)
    cloud = synthetic_scan(scene, rng=np.random.default_rng(1), rings=rings, columns=1024, range_noise=0.01)
    return cloud_to_msg(cloud, t_ns=0, frame_id="os_sensor")


def _taught(tmp: Path, length: float = 200.0) -> Path:
    csv = tmp / "taught.csv"
    csv.write_text(
        "x,y\n" + "".join(f"{x:.2f},0.0\n" for x in np.arange(0.0, length + 0.01, 0.5)), encoding="utf-8"
    )
    return csv


def bench_latency(rings: int, scans: int, domain: int, tmp: Path) -> dict[str, float]:
    """p50/p95 scan-to-cmd_vel latency (ms) and node CPU (% of a core) at 10 Hz."""
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2

    from pivot_nav.ros.convert import header
    from pivot_nav.terrain.synthetic import SceneBox

    boxes = (
        SceneBox(center=(6.0, 4.0), size=(1.0, 1.0, 1.5)),
        SceneBox(center=(12.0, -5.0), size=(2.0, 1.0, 1.0)),
    )
    msg = _scan_msg(rings, boxes)
    bus = _Bus(domain)
    proc = _start(
        ["ros", "run", "--geometry-only", "--taught-path", str(_taught(tmp)),
         "--out", str(tmp / f"run{rings}"), "--ros-args", "-p", "cmd_vel_stamped:=true"],
        domain,
        tmp / f"node{rings}.log",
    )  # fmt: skip
    arrivals: dict[int, float] = {}
    lock = threading.Lock()

    def on_cmd(m: TwistStamped) -> None:
        t = time.time_ns()
        key = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
        with lock:
            arrivals.setdefault(key, t)

    bus.node.create_subscription(TwistStamped, "cmd_vel", on_cmd, 50)
    points = bus.node.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
    odom = bus.node.create_publisher(Odometry, "odom", 10)
    try:
        if not _wait(
            lambda: points.get_subscription_count() > 0 and bus.node.count_publishers("cmd_vel") > 0, 60
        ):
            raise SystemExit(f"node did not come up: {(tmp / f'node{rings}.log').read_text()}")
        sent: list[int] = []
        x = 0.0
        cpu0 = wall0 = 0.0
        t_next = time.monotonic()
        for k in range(20 + scans):
            if k == 20:
                cpu0, wall0 = _cpu_s(proc.pid), time.monotonic()
            for half in (0, 1):
                o = Odometry()
                o.header = header(time.time_ns(), "odom")
                o.pose.pose.position.x = x + 0.05 * half
                o.pose.pose.orientation.w = 1.0
                odom.publish(o)
                if half == 0:
                    stamp = time.time_ns()
                    msg.header = header(stamp, "os_sensor")  # type: ignore[attr-defined]
                    points.publish(msg)
                    if k >= 20:
                        sent.append(stamp)
                t_next += 0.05
                time.sleep(max(0.0, t_next - time.monotonic()))
            x += 0.1  # 1 m/s
        cpu = (_cpu_s(proc.pid) - cpu0) / (time.monotonic() - wall0) * 100.0
        time.sleep(0.3)
        with lock:
            lat = [(arrivals[s] - s) / 1e6 for s in sent if s in arrivals]
    finally:
        _stop(proc)
        bus.close()
    p50, p95 = float(np.percentile(lat, 50)), float(np.percentile(lat, 95))
    print(
        f"scan-to-cmd_vel {rings}x1024 at 10 Hz: p50 {p50:.1f} ms, p95 {p95:.1f} ms, max {max(lat):.1f} ms, "
        f"answered {len(lat)}/{len(sent)} scans, node CPU {cpu:.0f} % of a core"
        + (f"  (target p95 <= {LATENCY_TARGET_MS:.0f} ms)" if rings == 64 else "")
    )
    return {"p50_ms": p50, "p95_ms": p95, "answered": len(lat), "sent": len(sent), "cpu_pct": cpu}


def bench_rate_in_flight(domain: int, tmp: Path, latency_s: float = 5.0) -> dict[str, float]:
    """cmd_vel rate (Hz) while a simulated VLM answer takes ``latency_s``."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from pivot_nav.ros.convert import header
    from pivot_nav.terrain.synthetic import SceneBox

    msg = _scan_msg(64, (SceneBox(center=(8.0 - MOUNT_X, 0.0), size=(0.4, 14.0, 2.0)),))
    bus = _Bus(domain)
    proc = _start(
        ["ros", "run", "--assessor", "sim", "--scene", "wall", "--taught-path", str(_taught(tmp, 40.0)),
         "--out", str(tmp / "run-vlm"), "--set", "sim.vlm.sleep=true",
         "--set", f"sim.vlm.latency_s={latency_s}", "--set", "sim.vlm.latency_sigma=0"],
        domain,
        tmp / "node-vlm.log",
    )  # fmt: skip
    cmds: list[float] = []
    events: list[tuple[float, dict]] = []  # type: ignore[type-arg]
    bus.node.create_subscription(Twist, "cmd_vel", lambda m: cmds.append(time.monotonic()), 50)
    bus.node.create_subscription(
        String,
        "pivot_navigator/events",
        lambda m: events.append((time.monotonic(), json.loads(m.data))),
        QoSProfile(depth=100),
    )
    points = bus.node.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
    odom = bus.node.create_publisher(Odometry, "odom", 10)

    def t_of(kind: str) -> float | None:
        return next((t for t, e in events if e["kind"] == kind), None)

    try:
        if not _wait(lambda: points.get_subscription_count() > 0, 60):
            raise SystemExit(f"node did not come up: {(tmp / 'node-vlm.log').read_text()}")
        t_end = time.monotonic() + 40.0
        k = 0
        while time.monotonic() < t_end and t_of("query") is None:
            o = Odometry()
            o.header = header(time.time_ns(), "odom")
            o.pose.pose.orientation.w = 1.0
            odom.publish(o)
            if k % 2 == 0:
                msg.header = header(time.time_ns(), "os_sensor")  # type: ignore[attr-defined]
                points.publish(msg)
            k += 1
            time.sleep(0.05)
    finally:
        _stop(proc)
        bus.close()
    t0 = next((t for t, e in events if e["kind"] == "transition" and e["dst"] == "semantic"), None)
    t1 = t_of("query")
    if t0 is None or t1 is None:
        print("cmd_vel rate while a VLM query is in flight: no query happened")
        return {}
    n = sum(1 for t in cmds if t0 <= t <= t1)
    rate = n / (t1 - t0)
    print(
        f"cmd_vel while a {latency_s:.0f} s VLM query is in flight: {rate:.1f} Hz over {t1 - t0:.2f} s "
        f"({n} commands)  (target >= {RATE_TARGET_HZ:.0f} Hz)"
    )
    return {"rate_hz": rate, "in_flight_s": t1 - t0}


def main() -> None:
    """Run the ROS benchmarks and print their figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=100, help="measured scans per size (after 20 warm-up)")
    args = ap.parse_args()
    try:
        import rclpy  # noqa: F401
    except ImportError:
        print("bench_ros: rclpy is not installed (pip install 'pivot-nav[ros]'); skipped")
        return
    base = 150 + os.getpid() % 40
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        bench_latency(64, args.scans, base, tmp)
        bench_latency(128, args.scans, base + 1, tmp)
        bench_rate_in_flight(base + 2, tmp)


if __name__ == "__main__":
    main()
