"""Test side of the ROS 2 tests: a node in its own rclpy context and ROS domain, plus the process under test.

``Bus(domain)`` spins a node in a background thread; ``bus.publisher(...)`` / ``bus.record(...)``
publish and record messages (with their arrival time on the monotonic clock); ``wait_until``
polls a condition with a bounded timeout. ``start_pivot(...)`` runs ``pivot ros ...`` in a
subprocess on the same domain. Every test gets its own domain id from :func:`next_domain`.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
_DOMAINS = itertools.count(0)


def next_domain() -> int:
    """A ROS domain id of this test process (1..230), distinct per call and per pytest process."""
    return 1 + (os.getpid() * 7 + next(_DOMAINS)) % 230


@dataclass
class Recorded:
    """Messages of one topic with their arrival times (monotonic s)."""

    msgs: list[Any] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, msg: Any) -> None:
        with self.lock:
            self.msgs.append(msg)
            self.times.append(time.monotonic())

    def since(self, t0: float) -> list[tuple[float, Any]]:
        with self.lock:
            return [(t, m) for t, m in zip(self.times, self.msgs, strict=True) if t >= t0]

    def last(self) -> Any:
        with self.lock:
            return self.msgs[-1] if self.msgs else None


class Bus:
    """A test node on its own domain, spun by one executor thread (see ``single_executor``)."""

    def __init__(self, domain: int, name: str = "pivot_test") -> None:
        import rclpy
        from rclpy.context import Context

        self.domain = domain
        from pivot_nav.config import PivotConfig
        from pivot_nav.ros import prepare_transport
        from pivot_nav.ros.node import single_executor

        prepare_transport(PivotConfig())  # the node's transports; subprocesses started later inherit them
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        # One thread, C++ where rclpy has it: the test side leaves the cores to the process under test.
        self.executor = single_executor(self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, RuntimeError):
            pass

    def publisher(self, msg_type: Any, topic: str, qos: Any = 10) -> Any:
        return self.node.create_publisher(msg_type, topic, qos)

    def record(self, msg_type: Any, topic: str, qos: Any = 10) -> Recorded:
        rec = Recorded()
        self.node.create_subscription(msg_type, topic, rec.add, qos)
        return rec

    def call(self, srv_type: Any, name: str, request: Any, timeout_s: float = 10.0) -> Any:
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout_s), f"service {name} not on the bus"
        future = client.call_async(request)
        assert wait_until(future.done, timeout_s), f"service {name} did not answer"
        return future.result()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self._thread.join(timeout=2.0)


def wait_until(cond: Callable[[], Any], timeout_s: float, period_s: float = 0.02) -> Any:
    """Poll ``cond`` until truthy (returned) or ``timeout_s`` passes (returns the last falsy value)."""
    t_end = time.monotonic() + timeout_s
    value = cond()
    while not value and time.monotonic() < t_end:
        time.sleep(period_s)
        value = cond()
    return value


def pivot_command(*args: str) -> list[str]:
    """``pivot <args>`` run by this interpreter."""
    return [sys.executable, "-c", "from pivot_nav.cli.main import main; main()", *args]


def start_pivot(
    args: list[str], domain: int, log: Path, env: dict[str, str] | None = None
) -> subprocess.Popen[bytes]:
    """Start ``pivot <args>`` on ``domain``, stdout+stderr to ``log``."""
    e = {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONPATH": str(REPO / "src"), **(env or {})}
    fh = log.open("wb")
    return subprocess.Popen(pivot_command(*args), env=e, stdout=fh, stderr=subprocess.STDOUT, cwd=log.parent)


def stop(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int:
    """SIGINT the process and wait for it (kill after ``timeout_s``)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return int(proc.returncode)
