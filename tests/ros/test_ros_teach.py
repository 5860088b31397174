"""``pivot ros teach`` over real DDS: odometry of a drive in, the taught-path CSV out."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from pivot_nav.planning import TaughtPath
from pivot_nav.ros.convert import header, quaternion_from_yaw
from rosbus import Bus, next_domain, start_pivot, stop, wait_until


def test_teach_records_a_point_every_step_metres(tmp_path: Path) -> None:
    from nav_msgs.msg import Odometry

    domain = next_domain()
    bus = Bus(domain)
    out = tmp_path / "taught.csv"
    run_dir = tmp_path / "run"
    proc = start_pivot(
        ["ros", "teach", "--path-csv", str(out), "--out", str(run_dir), "--step", "0.5", "--json"],
        domain,
        tmp_path / "teach.log",
    )
    pub = bus.publisher(Odometry, "odom", 10)
    try:
        assert wait_until(lambda: pub.get_subscription_count() > 0, 30.0), (
            tmp_path / "teach.log"
        ).read_text()
        # A quarter circle of radius 4 m driven at ~2 m/s, odometry at 100 Hz (0.02 m apart).
        # The robot stands at the start for 2 s (as when the recorder is started; also time for
        # DDS to match the two ends on a loaded host, so no moving sample is lost), then drives.
        s = np.concatenate([np.zeros(200), np.arange(0.0, 0.5 * math.pi * 4.0, 0.02)])
        for sk in s:
            a = sk / 4.0
            o = Odometry()
            o.header = header(time.time_ns(), "odom")
            o.pose.pose.position.x, o.pose.pose.position.y = 4.0 * math.sin(a), 4.0 * (1 - math.cos(a))
            o.pose.pose.orientation = quaternion_from_yaw(a)
            pub.publish(o)
            time.sleep(0.01)
        expected = int(s[-1] / 0.5)
        assert wait_until(lambda: out.is_file() and len(out.read_text().splitlines()) >= expected, 10.0), (
            tmp_path / "teach.log"
        ).read_text()
    finally:
        rc = stop(proc)
        bus.close()
    assert rc == 0, (tmp_path / "teach.log").read_text()
    # stdout and stderr share the log; rclpy may print a shutdown note after the JSON summary.
    lines = (tmp_path / "teach.log").read_text().strip().splitlines()
    summary = json.loads(next(ln for ln in reversed(lines) if ln.startswith("{")))
    xy = np.loadtxt(out, delimiter=",", skiprows=1)
    assert summary["points"] == len(xy) and summary["step_m"] == 0.5
    assert summary["path_csv"] == str(out) and summary["run_dir"] == str(run_dir)
    assert json.loads((run_dir / "summary.json").read_text()) == summary
    assert (run_dir / "config.yaml").is_file()
    gaps = np.hypot(*np.diff(xy, axis=0).T)
    assert gaps.min() >= 0.5 - 1e-3 and gaps.max() <= 0.5 + 0.1  # every step, none skipped
    assert np.hypot(*xy[0]) < 0.05
    r = np.hypot(xy[:, 0], xy[:, 1] - 4.0)
    # On the driven circle. Odometry is best effort: samples lost on a loaded host are bridged
    # by the chord between the two either side (fresh-clone runs lost 0.8 and 2 m of them), and
    # a chord of up to 3 m lies within 9 / (8 * 4) = 28 cm inside a 4 m circle; nothing may lie
    # outside it, and most points are on it.
    assert r.max() <= 4.0 + 0.005 and r.min() >= 4.0 - 0.29, r
    assert np.mean(np.abs(r - 4.0) < 0.01) >= 0.5, r
    path = TaughtPath.from_csv(out)  # what pivot ros run --taught-path reads
    assert path.length == pytest.approx(summary["length_m"], rel=0.02)


def test_teach_keeps_the_spacing_where_odometry_samples_are_lost(tmp_path: Path) -> None:
    import rclpy
    from nav_msgs.msg import Odometry

    from pivot_nav.config import load_config
    from pivot_nav.ros.teach import TeachRecorder

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    try:
        with (tmp_path / "taught.csv").open("w", encoding="utf-8") as fh:
            rec = TeachRecorder(load_config(), out=fh, step=0.5, context=ctx)
            # A straight drive along x at 0.02 m per sample; every sample between 1.00 and 2.98 m
            # is lost (a 2 m gap), and later a single sample 1.3 m on (two steps in one).
            xs = [*np.arange(0.0, 1.0, 0.02), *np.arange(3.0, 5.0, 0.02), 6.3]
            for x in xs:
                o = Odometry()
                o.pose.pose.position.x = float(x)
                o.pose.pose.orientation.w = 1.0
                rec._on_odom(o)
            rec.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    xy = np.loadtxt(tmp_path / "taught.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(xy[:, 0], np.arange(0.0, 6.01, 0.5), atol=2e-3)
    np.testing.assert_allclose(xy[:, 1], 0.0)
    assert rec.length_m == pytest.approx(6.0, abs=1e-2)
