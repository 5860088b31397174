"""The node while a VLM query is in flight: cmd_vel keeps its rate, the scans keep being ticked, a bad
answer is an intervention.

With the asynchronous navigator the robot holds in WAITING while the answer is in flight and
the node keeps ticking on every scan; cmd_vel (zero) keeps the timer's rate.

The node runs the real OpenAI assessor against the fake HTTP VLM (``tests/fakevlm.py``), which
answers the first query after 5 s with text that is not JSON.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from test_ros_node import MOUNT_X, MOUNT_Z, NODE_SET, Feeder, shut_down

from fakevlm import FakeVLM, Reply
from pivot_nav.ros.convert import cloud_to_msg
from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan
from rosbus import Bus, next_domain, start_pivot, wait_until

KEY = "sk-test-ros-node-key-never-logged"
LATENCY_S = 5.0


def test_cmd_vel_rate_held_while_a_5s_query_is_in_flight_and_garbage_is_no_clear(tmp_path: Path) -> None:
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    wall = SceneBox(center=(8.0 - MOUNT_X, 0.0), size=(0.4, 14.0, 2.0))  # across the path: no way round
    cloud = synthetic_scan(
        SyntheticScene(boxes=(wall,), sensor_height=MOUNT_Z),
        rng=np.random.default_rng(5),
        rings=64,
        columns=1024,
    )
    csv = tmp_path / "taught.csv"
    csv.write_text("x,y\n" + "".join(f"{x:.2f},0.0\n" for x in np.arange(0.0, 30.01, 0.5)), encoding="utf-8")
    with FakeVLM() as vlm:
        vlm.script(Reply.answer("The terrain looks fine, go ahead.", delay_s=LATENCY_S))
        semantic = [
            "--set", f"semantic.base_url={vlm.url}",
            "--set", "semantic.retries=0",
            "--set", "semantic.cache=false",
            "--set", "semantic.timeout_s=20",
            # stop-and-ask: the robot holds where the planner failed for the whole answer
            # (looking ahead it would first drive up to navigation.hold_distance_m)
            "--set", "navigation.query_ahead_m=0",
        ]  # fmt: skip
        domain = next_domain()
        bus = Bus(domain)
        cmd = bus.record(Twist, "cmd_vel")
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        costmaps = bus.record(OccupancyGrid, "pivot_navigator/costmap", latched)
        events = bus.record(String, "pivot_navigator/events", QoSProfile(depth=100))
        proc = start_pivot(
            ["ros", "run", "--assessor", "openai", "--taught-path", str(csv), "--out", str(tmp_path / "run"),
             *NODE_SET, *semantic],
            domain,
            tmp_path / "node.log",
            env={"OPENAI_API_KEY": KEY},
        )  # fmt: skip
        feeder = Feeder(
            bus, cloud_to_msg(cloud, t_ns=0, frame_id="os_sensor"), threading.Event(), threading.Event()
        )
        feeder.start()

        def arrival(kind: str, **match: str) -> float | None:
            for t, m in events.since(0.0):
                e = json.loads(m.data)
                if e["kind"] == kind and all(e.get(k) == v for k, v in match.items()):
                    return t
            return None

        try:
            t_sem = wait_until(lambda: arrival("transition", dst="semantic"), 40.0)
            assert t_sem, (tmp_path / "node.log").read_text(errors="replace")
            t_int = wait_until(lambda: arrival("intervention"), LATENCY_S + 15.0)
            assert t_int, "no intervention after the garbage answer"
        finally:
            rc = shut_down(feeder, proc, bus)
        assert rc == 0, (tmp_path / "node.log").read_text(errors="replace")
        assert len(vlm.requests) == 1
    assert t_int - t_sem >= LATENCY_S - 0.5  # the answer really was in flight for ~5 s
    window = [m for t, m in cmd.since(t_sem + 0.3) if t <= t_int - 0.3]
    span = (t_int - 0.3) - (t_sem + 0.3)
    assert len(window) / span >= 10.0, f"{len(window)} cmd_vel in {span:.2f} s"
    assert all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in window)
    # The robot holds in WAITING while the scans keep being ticked (nothing waits on the VLM): a
    # loop that waited would publish no costmap for the ~5 s the answer is in flight. (How fast
    # a tick is, is the benchmarks' business: bench_ros.py.)
    ticks = [t for t, _ in costmaps.since(t_sem + 0.3) if t <= t_int - 0.3]
    gaps = np.diff([t_sem + 0.3, *ticks, t_int - 0.3])
    print(f"while in flight: {len(window) / span:.1f} cmd_vel/s, {len(ticks) / span:.1f} costmaps/s, "
          f"longest gap {gaps.max():.2f} s")  # fmt: skip
    assert len(ticks) >= 5 and gaps.max() < LATENCY_S / 2, f"{len(ticks)} costmaps, gaps {gaps.round(2)} s"
    log = [json.loads(m.data) for m in events.msgs]
    assert [e["dst"] for e in log if e["kind"] == "transition"][:2] == ["semantic", "waiting"]
    (query,) = [e for e in log if e["kind"] == "query"]
    assert query["failed"] and query["class"] == "no-go" and query["scores"] is None
    (iv,) = [e for e in log if e["kind"] == "intervention"]
    assert iv["reason"] == "assessor-failed"
    for text in ((tmp_path / "run" / "events.jsonl").read_text(), (tmp_path / "node.log").read_text()):
        assert KEY not in text
