"""``use_sim_time``: the node runs on ``/clock``; a clock jumping back holds the robot until fresh data."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from test_ros_node import NODE_SET, Feeder, _scene_scan, shut_down

from rosbus import Bus, next_domain, start_pivot, wait_until


def _sim_time_node(tmp_path: Path) -> tuple[Bus, Any, Any, Any]:
    """A geometry-only node on ``use_sim_time`` along a straight 40 m path: (bus, cmd_vel
    recorder, events recorder, process)."""
    from geometry_msgs.msg import Twist
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    csv = tmp_path / "taught.csv"
    csv.write_text("x,y\n" + "".join(f"{x:.2f},0.0\n" for x in np.arange(0.0, 40.01, 0.5)), encoding="utf-8")
    domain = next_domain()
    bus = Bus(domain)
    cmd = bus.record(Twist, "cmd_vel")
    events = bus.record(String, "pivot_navigator/events", QoSProfile(depth=100))
    proc = start_pivot(
        ["ros", "run", "--geometry-only", "--taught-path", str(csv), "--out", str(tmp_path / "run"),
         *NODE_SET,
         "--ros-args", "-p", "use_sim_time:=true"],
        domain,
        tmp_path / "node.log",
    )  # fmt: skip
    return bus, cmd, events, proc


def test_sim_time_is_honoured_and_a_clock_jump_back_holds_the_robot(tmp_path: Path) -> None:
    bus, cmd, events, proc = _sim_time_node(tmp_path)
    sim_time = [1000.0]
    feeder = Feeder(bus, _scene_scan(), threading.Event(), threading.Event(), sim_time=sim_time).start()

    def log() -> list[dict]:
        return [json.loads(m.data) for m in events.msgs]

    def moving_since(t0: float, timeout_s: float) -> bool:
        return bool(wait_until(lambda: any(m.linear.x > 0.1 for _, m in cmd.since(t0)), timeout_s))

    try:
        assert moving_since(0.0, 30.0), (tmp_path / "node.log").read_text(errors="replace")
        # Event times are simulated time, not wall-clock time.
        stamps = [e["t_s"] for e in log() if e["kind"] != "taught-path"]
        assert stamps and all(1000.0 <= t <= sim_time[0] + 1.0 for t in stamps)
        sim_time[0] = 500.0  # the bag restarted / the simulator reset
        t_jump = time.monotonic()
        assert wait_until(lambda: any(e["kind"] == "clock-jump" for e in log()), 2.0)
        jump = next(e for e in log() if e["kind"] == "clock-jump")
        assert jump["src_s"] > 1000.0 and 500.0 <= jump["dst_s"] < 501.0

        # wait (bounded) for the zero command to reach the bus; it must have been sent within 1 s
        def zeros_since_jump() -> list[float]:
            return [t for t, m in cmd.since(t_jump) if m.linear.x == 0.0]

        assert wait_until(zeros_since_jump, 6.0)
        zeros = zeros_since_jump()
        # Seen from the bus, three times the 1 s specification (delivery between two processes
        # on a loaded host lags); the node's own records say it held on the jump itself.
        assert zeros and zeros[0] - t_jump <= 3.0

        def holds_on_jump() -> list[dict]:
            return [e for e in log() if e["kind"] == "watchdog" and e["hold"] and 500.0 <= e["t_s"] < 501.0]

        assert wait_until(holds_on_jump, 6.0)
        assert {"scan", "odom"} <= set(holds_on_jump()[0]["stale"])
        # Scans and odometry keep coming on the new timeline: the robot goes again.
        assert moving_since(zeros[0], 10.0)
        assert any(e["kind"] == "watchdog" and not e["hold"] and e["t_s"] >= 500.0 for e in log())
    finally:
        rc = shut_down(feeder, proc, bus)
    assert rc == 0, (tmp_path / "node.log").read_text(errors="replace")


def test_under_sim_time_nothing_runs_before_the_first_clock(tmp_path: Path) -> None:
    """With use_sim_time and scans and odometry flowing but no /clock yet, ROS time is 0: the
    node neither releases the watchdog nor ticks the navigator, so no event is stamped 0 and the
    robot is not moved (a CI run once saw the watchdog release stamped 0.0 when the first scans
    beat the first /clock)."""
    bus, cmd, _, proc = _sim_time_node(tmp_path)
    feeder = Feeder(bus, _scene_scan(), threading.Event(), threading.Event()).start()  # no /clock
    events = tmp_path / "run" / "events.jsonl"

    def kinds() -> list[str]:
        if not events.exists():
            return []
        return [json.loads(line)["kind"] for line in events.read_text().splitlines() if line.strip()]

    try:
        assert wait_until(lambda: "taught-path" in kinds(), 30.0), (tmp_path / "node.log").read_text()
        assert wait_until(lambda: len(cmd.since(0.0)) >= 20, 10.0)  # the timer runs: zeros
        time.sleep(2.0)  # 20 scans and 40 odometry messages more
        assert kinds() == ["taught-path"], kinds()
        assert not any(m.linear.x != 0.0 for _, m in cmd.since(0.0))
        log = (tmp_path / "node.log").read_text(errors="replace")
        assert "no /clock has arrived yet" in log
    finally:
        rc = shut_down(feeder, proc, bus)
    assert rc == 0, (tmp_path / "node.log").read_text(errors="replace")
