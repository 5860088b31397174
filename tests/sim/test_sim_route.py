"""Simulator task and logs: route, ground truth, teach bags, determinism, grounding, sim VLM, CLI."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from pivot_nav.config import PivotConfig
from pivot_nav.io import list_topics, open_bag
from pivot_nav.sim.errors import ScenarioError
from pivot_nav.sim.scenario import SEGMENTS, make_route, make_test_scenario
from pivot_nav.sim.teach import run_teach


def test_route_has_the_papers_segments_and_ground_truth() -> None:
    sc = make_route(4, "all")
    assert [s.name for s in sc.segments] == ["building", "grass", "woods", "parking-lot"]
    for seg in sc.segments:
        assert seg.length == pytest.approx(SEGMENTS[seg.name], abs=0.05)
    assert sc.length == pytest.approx(1277.0, abs=0.2)
    # Stoppers are non-traversable ground truth, vegetation and curbs traversable.
    for ob in sc.obstacles:
        if ob.kind == "stopper":
            assert ob.traversable is False and ob.name in sc.stoppers
            assert not sc.is_traversable_region(ob.polygon)
        elif ob.kind in ("vegetation", "curb", "ground"):
            assert ob.traversable is True, ob.name
    assert set(sc.stoppers) == {o.name for o in sc.obstacles if o.kind == "stopper"}
    # The teach world has the stoppers removed, and the taught path itself is free there.
    teach = sc.teach_world()
    for ob in sc.obstacles:
        if ob.kind == "stopper":
            assert teach.traversable_at(ob.polygon.mean(axis=0, keepdims=True)).all()
    assert teach.traversable_at(sc.taught_path).all()


def test_segments_are_terrain_fields_drawn_per_seed() -> None:
    kinds: dict[str, list[str]] = {}
    grass_share = []
    for seed in range(10):
        for name in ("grass", "woods", "building") if seed < 3 else ("building",):
            sc = make_route(seed, name)
            assert {o.segment for o in sc.obstacles} <= {name}
            kinds.setdefault(name, []).append(",".join(sorted(sc.stoppers)))
            if name == "grass":
                # Most of the taught path runs through tall grass, in stretches tens of metres long.
                mats = sc.world.object_material_at(sc.taught_path)
                grass_share.append(float((mats == sc.world.materials.id("tall-grass")).mean()))
                veg = [o for o in sc.obstacles if o.name.startswith("tall-grass")]
                assert veg
                s0 = [sc.project(o.polygon[0])[0] for o in veg]
                s1 = [sc.project(o.polygon[len(o.polygon) // 2 - 1])[0] for o in veg]
                assert max(b - a for a, b in zip(s0, s1, strict=True)) >= 20.0
                # Height varies inside a field (not one box of grass).
                tops = sc.world.obj_top - sc.world.ground_z
                sel = sc.world.obj_mat == sc.world.materials.id("tall-grass")
                assert float(np.nanstd(tops[sel])) > 0.02
    assert min(grass_share) > 0.5
    # The stoppers drawn differ between seeds (a probability per segment, not a fixed count).
    assert len(set(kinds["woods"])) > 1 and len(set(kinds["building"])) > 1
    assert kinds["grass"] == [""] * 3  # nothing stops a robot in the meadow


def test_route_is_reproducible_per_seed() -> None:
    a, b, c = make_route(7, "grass"), make_route(7, "grass"), make_route(8, "grass")
    np.testing.assert_array_equal(a.taught_path, b.taught_path)
    assert [o.s_m for o in a.obstacles] == [o.s_m for o in b.obstacles]
    np.testing.assert_array_equal(a.world.obj_mat, b.world.obj_mat)
    assert [round(o.s_m, 3) for o in a.obstacles] != [round(o.s_m, 3) for o in c.obstacles]
    with pytest.raises(ScenarioError, match="accepted"):
        make_route(0, "lake")
    with pytest.raises(ScenarioError, match="accepted"):
        make_test_scenario("lava", 0)


def _messages(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open_bag(bag) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, bytes(raw)))
    return out


def _small_cfg() -> PivotConfig:
    cfg = PivotConfig()
    cfg.sim.lidar_rings = 32
    cfg.sim.lidar_columns = 512
    return cfg


def test_teach_bag_topics_types_and_determinism(tmp_path: Path) -> None:
    cfg = _small_cfg()
    sc = make_test_scenario("door", 2, length=12.0, feature_at=6.0)
    r1 = run_teach(sc, cfg, seed=5, bag=tmp_path / "a", scan_spacing_m=2.0)
    run_teach(sc, cfg, seed=5, bag=tmp_path / "b", scan_spacing_m=2.0)
    # The door is open during teach: the drive goes through without a collision.
    assert r1.collisions == 0 and r1.distance_m == pytest.approx(11.7, abs=0.4)
    with open_bag(tmp_path / "a") as reader:
        topics = {t.topic: (t.msgtype, t.count) for t in list_topics(reader)}
    assert topics["/battery"][0] == "sensor_msgs/msg/BatteryState"
    assert topics["/imu/data"][0] == "sensor_msgs/msg/Imu"
    assert topics["/cmd_vel"][0] == "geometry_msgs/msg/TwistStamped"
    assert topics["/odom"][0] == "nav_msgs/msg/Odometry"
    assert topics["/ouster/points"][0] == "sensor_msgs/msg/PointCloud2"
    assert topics["/tf"][0] == "tf2_msgs/msg/TFMessage"
    # Rates: 200 / 50 / 20 / 10 Hz over the drive.
    dur = r1.duration_s
    assert topics["/imu/data"][1] == pytest.approx(200 * dur, abs=3)
    assert topics["/odom"][1] == pytest.approx(50 * dur, abs=2)
    assert topics["/cmd_vel"][1] == pytest.approx(20 * dur, abs=2)
    assert topics["/battery"][1] == pytest.approx(10 * dur, abs=2)
    assert topics["/ouster/points"][1] == r1.scans == 6
    assert r1.counts == {k: v[1] for k, v in topics.items()}
    assert _messages(tmp_path / "a") == _messages(tmp_path / "b")
    r3 = run_teach(sc, cfg, seed=6, bag=tmp_path / "c", scan_spacing_m=2.0)
    assert _messages(tmp_path / "c")["/imu/data"] != _messages(tmp_path / "a")["/imu/data"]
    assert r3.scans == 6


def test_scans_in_the_bag_decode_with_material(tmp_path: Path) -> None:
    """Every scan_every-th scan goes into a real bag and reads back with its material field."""
    from pivot_nav.cloud.ros import decode_pointcloud2
    from pivot_nav.io.bags import open_bag
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.recorder import BagRecorder

    cfg = _small_cfg()
    sc = make_test_scenario("wall", 0)
    env = SimEnvironment(sc, cfg, seed=0)
    cloud = env.scan(record=False)
    rec = BagRecorder(tmp_path / "bag", scan_every=2)
    for k in range(3):
        rec.scan(k * 100_000_000, cloud)
    rec.close()
    assert rec.counts["/ouster/points"] == 2  # scans 0 and 2
    with open_bag(tmp_path / "bag") as reader:
        conns = [c for c in reader.connections if c.topic == "/ouster/points"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=conns)]
    assert len(msgs) == 2 and msgs[0].header.frame_id == "os_sensor"
    back = decode_pointcloud2(msgs[0])
    assert back.shape == (32, 512)
    np.testing.assert_array_equal(back.fields["material"], cloud.fields["material"])
    np.testing.assert_allclose(back.intensity, cloud.intensity)
    assert int(np.isnan(back.xyz[:, 0]).sum()) == int(np.isnan(cloud.xyz[:, 0]).sum())


def test_teach_bag_with_sim_predictions_gives_positive_r(tmp_path: Path) -> None:
    from pivot_nav import grounding

    cfg = PivotConfig()
    sc = make_test_scenario("mixed", 1, length=180.0)
    res = run_teach(
        sc, cfg, seed=1, bag=tmp_path / "bag", predictions=tmp_path / "pred.csv", scan_spacing_m=1e9
    )
    with (tmp_path / "pred.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert set(rows[0]) >= {"d", "power", "vibration", "slip", "simulated"}
    assert all(r["simulated"] == "1" for r in rows)
    assert len(rows) == len(res.predictions) >= 80
    signals = grounding.read_signals(tmp_path / "bag", cfg.grounding)
    out = grounding.ground(
        signals, cfg.grounding, predictions=grounding.FilePredictions.load(tmp_path / "pred.csv")
    )
    # The default noise gives the paper's R^2 over the route's windows (test_vlm_noise); this
    # mixed scene spreads wider (nine terrains in 180 m), so its R^2 run higher, but against
    # the simulated measurements each is clearly positive and short of an oracle's (0.98-0.99).
    for m in ("power", "vibration", "slip"):
        corr = out.correlations[m]
        assert corr is not None and corr.r > 0.0 and 0.25 <= corr.r**2 <= 0.95, (m, corr)
    w = out.calibration.weights
    for m in ("power", "vibration", "slip"):
        assert 0.15 < w[m] < 0.55


def test_sim_assessor_is_registered_and_reads_ground_truth() -> None:
    """It answers from the materials the simulated scan's returns in the ROI carry."""
    import pivot_nav.sim  # noqa: F401  (registers "sim")
    from pivot_nav import semantic
    from pivot_nav.sim.teach import WindowScans
    from pivot_nav.transforms import from_frame2d

    assert "sim" in semantic.available_assessors()
    sc_g, sc_a = make_test_scenario("tall-grass", 0), make_test_scenario("asphalt", 0)
    cfg = PivotConfig()
    cfg.sim.vlm.noise = 0.0
    cfg.sim.vlm.noise_relative = (0.0, 0.0, 0.0)
    cfg.sim.vlm.confusion_rate = 0.0
    roi = np.array([[3.0, -1.0], [5.0, -1.0], [5.0, 1.0], [3.0, 1.0]])
    pose = (17.5, 0.0, 0.0)
    scores = {}
    for name, sc in (("grass", sc_g), ("asphalt", sc_a)):
        path = np.asarray(sc.taught_path, dtype=np.float64)
        scans = WindowScans(sc.world, path, np.arange(len(path), dtype=np.float64), cfg, seed=0)
        query = scans.query_from(pose, from_frame2d(roi, pose))
        assessor = semantic.make_assessor("sim", cfg.semantic, world=sc.world, sim_cfg=cfg.sim, seed=0)
        a = assessor.assess(query)
        assert sum(a.evidence["returns"].values()) > 50
        assert a.simulated is True and "simulated" in a.model and assessor.simulated
        assert a.latency_s > 0.0
        scores[name] = (a.power, a.vibration, a.slip)
    assert all(g > a for g, a in zip(scores["grass"], scores["asphalt"], strict=True))
    assert scores["asphalt"][0] == pytest.approx(0.06, abs=0.01)


def test_cli_teach_writes_bag_path_and_summary(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from pivot_nav.cli.main import build_app

    monkeypatch.chdir(tmp_path)
    args = ["teach", "--segment", "grass", "--seed", "3", "--out", "teach", "--json", "--scan-spacing", "40"]
    args += ["--set", "sim.lidar_rings=32", "--set", "sim.lidar_columns=512"]
    res = CliRunner().invoke(build_app(), args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["route_length_m"] == pytest.approx(221.0, abs=0.1)
    assert out["distance_m"] == pytest.approx(221.0, abs=3.0)
    assert out["messages"]["/ouster/points"] == 6
    assert out["predictions_source"] == "sim-vlm (simulated)"
    assert Path("teach/bag/metadata.yaml").is_file()
    assert Path("teach/taught_path.csv").read_text().startswith("x,y")
    bad = CliRunner().invoke(build_app(), ["teach", "--segment", "lake", "--json"], env={"COLUMNS": "300"})
    assert bad.exit_code == 2  # the parser's: segments are a choice
    assert "'lake' is not one of 'all', 'building', 'grass', 'woods', 'parking-lot'" in bad.output
