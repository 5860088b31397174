"""Sim-in-the-loop over real DDS: ``pivot ros run`` and ``pivot ros sim`` as two processes.

The scene (``hedge-manikin``): a brush hedge across the path (geometry reads it as a wall, the
simulated VLM's answer clears it, the robot drives through) and a manikin in a walled passage
(no-go, intervention; the simulated operator drives past it and calls ``~/resume``; the robot
completes the route). Simulated time (``/clock``, ``use_sim_time``) runs at twice wall time (at
4x a loaded machine fell behind the clock: the robot saw the passage late and was handed over
twice).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rosbus import Bus, next_domain, start_pivot, stop

FAST = [
    "--set", "sim.lidar_columns=512",
    "--set", "planner.budget_ms=50",
    "--set", "planner.inflation_radius=0.85",
    "--set", "planner.circumscribed_cost=0.5",
    "--set", "geometry.size_x=30",
    "--set", "geometry.size_y=30",
    "--set", "sim.rates.imu_hz=10",
    "--set", "sim.rates.battery_hz=1",
    "--set", "navigation.cruise_speed=1.0",  # test speed: 40 m in well under a minute of wall time
]  # fmt: skip
SIM = ["--set", "ros.sim_rate=2", "--set", "ros.sim_scan_hz=5", "--set", "ros.operator_reaction_s=2"]


def test_hedge_is_cleared_and_manikin_is_handed_to_the_operator(tmp_path: Path) -> None:
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import BatteryState, Imu, PointCloud2

    domain = next_domain()
    bus = Bus(domain)  # a third process listening to what the simulated robot publishes
    clock = bus.record(Clock, "/clock")
    imu = bus.record(Imu, "imu/data", qos_profile_sensor_data)
    battery = bus.record(BatteryState, "battery")
    points = bus.record(PointCloud2, "points", qos_profile_sensor_data)
    node = start_pivot(
        # Stop-and-ask (the paper's flow): the robot holds at each blockage for its answer, so
        # the sequence below (hedge asked, cleared; manikin asked, no-go, handed over) is fixed.
        ["ros", "run", "--assessor", "sim", "--scene", "hedge-manikin", "--seed", "0", *FAST,
         "--set", "navigation.query_ahead_m=0",
         "--out", str(tmp_path / "node"), "--ros-args", "-p", "use_sim_time:=true"],
        domain,
        tmp_path / "node.log",
    )  # fmt: skip
    try:
        sim = start_pivot(
            ["ros", "sim", "--scene", "hedge-manikin", "--seed", "0", *FAST, *SIM, "--json",
             "--out", str(tmp_path / "sim"), "--max-time", "150"],
            domain,
            tmp_path / "sim.log",
        )  # fmt: skip
        try:
            rc = sim.wait(timeout=120)
        except subprocess.TimeoutExpired:
            stop(sim)
            pytest.fail("pivot ros sim did not finish: " + (tmp_path / "sim.log").read_text(errors="replace"))
    finally:
        node_rc = stop(node)
        bus.close()
    sim_log = (tmp_path / "sim.log").read_text(errors="replace")
    assert rc == 0, sim_log
    assert node_rc == 0, (tmp_path / "node.log").read_text(errors="replace")
    out = json.loads((tmp_path / "sim" / "summary.json").read_text())
    events = [json.loads(line) for line in (tmp_path / "node" / "events.jsonl").read_text().splitlines()]

    assert out["completed"] and out["collisions"] == 0
    assert out["progress_m"] >= out["route_m"] - 1.0
    # The hedge (6-9.5 m): asked about first (again as more of it came into view, and the ground
    # the LiDAR reveals behind it), traversable (clear or caution: the hedge scores about 0.4,
    # caution under the default clear threshold), and the robot drove through it on its own.
    at = [(q, q["centroid"][0]) for q in out["queries"]]
    hedge = [q for q, x in at if 5.0 <= x < 24.0]
    manikin = [q for q, x in at if 24.0 <= x <= 35.0]
    assert len(hedge) + len(manikin) == len(at), at
    assert hedge and 5.0 <= hedge[0]["centroid"][0] <= 11.0, out["queries"]
    assert all(q["class"] in ("clear", "caution") and not q["failed"] for q in hedge), out["queries"]
    # The manikin (30 m, in a passage): no-go, one intervention, necessary, after the hedge.
    assert manikin and any(q["class"] == "no-go" for q in manikin)
    (iv,) = out["interventions"]
    assert iv["reason"] == "no-go" and iv["true_positive"], (iv, out["queries"])
    assert iv["start_m"] > 10.0 and iv["end_m"] > 30.0
    assert out["resumes"] == [{"success": True, "message": "resumed", "t_s": out["resumes"][0]["t_s"]}]
    # The node's own log tells the same story, in order, on simulated time.
    kinds = [e["kind"] for e in events if e["kind"] in ("query", "intervention", "resume")]
    assert kinds.count("intervention") == 1 and kinds[-2:] == ["intervention", "resume"]
    nogo = [e for e in events if e["kind"] == "query" and e["class"] == "no-go"]
    assert nogo and events.index(nogo[0]) < next(
        i for i, e in enumerate(events) if e["kind"] == "intervention"
    )
    resume = next(e for e in events if e["kind"] == "resume")
    assert resume["t_s"] == pytest.approx(out["resumes"][0]["t_s"], abs=0.5)
    assert resume["p_m"] >= iv["end_m"] - 1.0
    # The taught path came over its topic; before it the node only said it was not ready (scans
    # can arrive first when DDS discovery is slow).
    first = next(i for i, e in enumerate(events) if e["kind"] == "taught-path")
    assert events[first]["source"] == "topic"
    assert all(e["kind"] == "not-ready" for e in events[:first]), events[:first]
    # The robot's other streams were on the bus: simulated time, IMU, battery, Ouster-like scans.
    stamps = [m.clock.sec + 1e-9 * m.clock.nanosec for m in clock.msgs]
    assert stamps and max(stamps) >= out["sim_time_s"] - 1.0
    az = [m.linear_acceleration.z for m in imu.msgs]  # gravity plus terrain vibration
    assert len(az) >= 10 and abs(float(np.mean(az)) - 9.81) < 0.5
    assert battery.msgs and battery.msgs[-1].voltage > 40.0
    scan = points.last()
    assert [f.name for f in scan.fields][:6] == ["x", "y", "z", "intensity", "ring", "t"]
    assert scan.height == 64 and scan.width == 512
