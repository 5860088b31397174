"""The node's tick thread, in process: the newest scan is ticked, a failed tick holds the robot,
and stopping lets the tick in progress finish. The node is built on a context of its own (its
own ROS domain) and its callbacks are called directly; nothing spins."""

from __future__ import annotations

import io
import json
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")

from pivot_nav.cloud import PointCloud
from pivot_nav.config import PivotConfig
from pivot_nav.ros.convert import cloud_to_msg
from rosbus import next_domain, wait_until


@pytest.fixture
def node() -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context

    from pivot_nav.ros.node import PivotNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    log = io.StringIO()
    n = PivotNode(PivotConfig(), path=None, events_file=log, context=ctx)
    n.test_log = log
    try:
        yield n
    finally:
        n.destroy_node()
        ctx.try_shutdown()


def _scan(k: int) -> Any:
    xyz = np.array([[5.0 + k, 0.0, -0.9], [6.0, 1.0, -0.9]], dtype=np.float32)
    return cloud_to_msg(PointCloud.from_columns(xyz), t_ns=1_000_000_000 * (k + 1), frame_id="os_sensor")


def _events(node: Any) -> list[dict[str, Any]]:
    return [json.loads(line) for line in node.test_log.getvalue().splitlines()]


def test_the_newest_scan_is_ticked_and_scans_waiting_are_replaced(node: Any) -> None:
    ticked: list[int] = []
    release = threading.Event()

    def slow_tick(msg: Any) -> None:
        ticked.append(int(msg.header.stamp.sec))
        if len(ticked) == 1:
            assert release.wait(10.0)

    node._tick = slow_tick
    node._on_points(_scan(0))
    assert wait_until(lambda: ticked == [1], 5.0), ticked
    for k in (1, 2, 3):  # arrive while the first tick runs: only the newest is kept
        node._on_points(_scan(k))
    release.set()
    assert wait_until(lambda: len(ticked) == 2, 5.0), ticked
    assert ticked == [1, 4]
    node._on_points(_scan(4))
    assert wait_until(lambda: len(ticked) == 3, 5.0), ticked
    assert ticked == [1, 4, 5]


def test_a_tick_that_raises_holds_the_robot_and_the_thread_goes_on(node: Any) -> None:
    calls: list[int] = []
    sent: list[tuple[float, float]] = []
    node.publish_cmd = lambda v, omega, **_: sent.append((v, omega))

    def failing_tick(msg: Any) -> None:
        calls.append(int(msg.header.stamp.sec))
        if len(calls) == 1:
            raise RuntimeError("planner exploded")

    with node._lock:
        node._sh.plan = "a plan"  # the timer would track it while the tick thread was dead
    node._tick = failing_tick
    node._on_points(_scan(0))
    assert wait_until(lambda: any(e["kind"] == "tick-failed" for e in _events(node)), 5.0)
    failed = next(e for e in _events(node) if e["kind"] == "tick-failed")
    assert failed["error"] == "RuntimeError: planner exploded"
    assert node._sh.plan is None and sent == [(0.0, 0.0)]
    node._on_points(_scan(1))
    assert wait_until(lambda: calls == [1, 2], 5.0), calls


def test_stopping_lets_the_tick_in_progress_finish_and_ticks_no_more(node: Any) -> None:
    ticked: list[int] = []
    started, release = threading.Event(), threading.Event()

    def slow_tick(msg: Any) -> None:
        started.set()
        assert release.wait(10.0)
        ticked.append(int(msg.header.stamp.sec))

    node._tick = slow_tick
    node._on_points(_scan(0))
    assert started.wait(5.0)
    node._on_points(_scan(1))  # waiting when the node stops: dropped
    stopper = threading.Thread(target=node.stop_ticking)
    stopper.start()
    stopper.join(0.3)
    assert stopper.is_alive()  # waits for the tick in progress
    release.set()
    stopper.join(5.0)
    assert not stopper.is_alive() and not node._ticker.is_alive()
    assert ticked == [1]
    node._on_points(_scan(2))
    assert ticked == [1] and node._pending is None
