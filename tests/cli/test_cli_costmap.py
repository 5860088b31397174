"""``pivot costmap`` in-process: JSON summary, run directory, npz and PNG, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app
from pivot_nav.costmap import Costmap
from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan


@pytest.fixture
def scan_file(tmp_path: Path) -> Path:
    scene = SyntheticScene(boxes=(SceneBox(center=(5.0, 0.0), size=(1.0, 1.0, 0.6)),))
    cloud = synthetic_scan(scene, rng=np.random.default_rng(7))
    pts = np.concatenate([cloud.xyz, np.zeros((len(cloud), 1), np.float32)], axis=1)
    path = tmp_path / "scan.npy"
    np.save(path, pts)
    return path


def test_costmap_json_and_outputs(tmp_path: Path, scan_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(
        build_app(),
        ["costmap", str(scan_file), "--pose", "0,0,1,0,0,0", "--set", "geometry.resolution=0.25", "--json"],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["shape"] == [160, 160] and out["resolution"] == 0.25
    assert out["points_in"] + out["dropped_nonfinite"] == 128 * 1024
    assert 0 < out["points_used"] < out["points_in"]
    assert 0 < out["lethal_fraction"] < 0.01
    assert 0.5 < out["unknown_fraction"] < 1.0
    assert 0 < out["mean_cost"] < 0.2
    assert out["elapsed_ms"] > 0
    stages = {"setup", "bin", "ground", "rays", "clear", "classify", "planes", "fuse", "costmap"}
    assert set(out["stages_ms"]) == stages
    run = Path(out["run_dir"])
    assert run.parent == Path("runs") and (Path("runs") / "latest").exists()
    assert "resolution: 0.25" in (run / "config.yaml").read_text()
    m = Costmap.load(out["npz"])
    assert Path(out["npz"]).parent == run and Path(out["png"]).read_bytes()[:4] == b"\x89PNG"
    assert m.lookup(np.array([[4.6, 0.0]]))["lethal"][0]
    assert m.lethal.mean() == pytest.approx(out["lethal_fraction"])


def test_costmap_out_is_the_run_directory_and_named_files_are_copies(
    tmp_path: Path, scan_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["costmap", str(scan_file), "--pose", "2,3,1", "--out", "maps/a"]
    argv += ["--npz", "m.npz", "--png", "m.png"]
    res = CliRunner().invoke(build_app(), argv)
    assert res.exit_code == 0, res.output
    assert "lethal" in res.stdout and "m.npz" in res.stdout
    run = tmp_path / "maps" / "a"
    names = {p.name for p in run.iterdir()}
    assert {"costmap.npz", "costmap.png", "costmap_solid.png", "summary.json", "config.yaml"} <= names
    summary = json.loads((run / "summary.json").read_text())
    assert summary["run_dir"] == "maps/a" and summary["npz"] == "maps/a/costmap.npz"
    assert summary["copies"] == ["m.npz", "m.png"]
    m = Costmap.load(tmp_path / "m.npz")
    assert m.origin == pytest.approx((2.0 - 20.0, 3.0 - 20.0))
    assert (tmp_path / "m.npz").read_bytes() == (run / "costmap.npz").read_bytes()
    assert (tmp_path / "m.png").stat().st_size > 1000
    assert not (tmp_path / "runs").exists()  # --out given: no runs/<timestamp>-costmap


def test_costmap_out_naming_a_file_or_npz_naming_a_directory_exits_2(
    tmp_path: Path, scan_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "old.npz").write_bytes(b"x")
    res = CliRunner().invoke(build_app(), ["costmap", str(scan_file), "--out", "old.npz", "--json"])
    assert res.exit_code == 2
    err = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert err["type"] == "ConfigError" and "names the run directory" in err["message"]
    assert (tmp_path / "old.npz").read_bytes() == b"x"
    (tmp_path / "d").mkdir()
    res = CliRunner().invoke(build_app(), ["costmap", str(scan_file), "--npz", "d", "--json"])
    assert res.exit_code == 2 and "--npz d is a directory" in res.stdout


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
        (["missing.bin"], 2, "does not exist"),
        (["SCAN", "--pose", "1,2"], 2, "--pose"),
        (["SCAN", "--set", "geometry.resolution=-1"], 2, "resolution"),
        (["SCAN", "--set", "geometry.nope=1"], 2, "nope"),
    ],
)
def test_costmap_bad_input_exits_2(
    tmp_path: Path, scan_file: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], code: int, needle: str
) -> None:
    monkeypatch.chdir(tmp_path)
    argv = ["costmap", *[str(scan_file) if a == "SCAN" else a for a in args]]
    res = CliRunner().invoke(build_app(), argv)
    assert res.exit_code == code
    assert needle in res.output


def test_costmap_json_error_object(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(build_app(), ["costmap", "missing.bin", "--json"])
    assert res.exit_code == 2
    err = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert err["type"] == "CloudError" and "missing.bin" in err["message"]


@pytest.mark.sample_data
def test_costmap_on_rellis_scan(tmp_path: Path, sample_data: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(build_app(), ["costmap", str(sample_data / "rellis3d" / "000104.bin"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["points_in"] + out["dropped_nonfinite"] == 131072
    assert 0.02 < out["lethal_fraction"] < 0.08  # measured 0.042


def test_a_cloud_out_of_reach_gives_an_unknown_map_and_says_why(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A scan whose points all lie 70-80 m away (a cloud in another frame, or no --pose).
    rng = np.random.default_rng(3)
    pts = np.concatenate([rng.uniform(70.0, 80.0, (500, 2)), rng.uniform(-1.0, 1.0, (500, 1))], axis=1)
    path = tmp_path / "far.npy"
    np.save(path, np.concatenate([pts, np.zeros((500, 1))], axis=1).astype(np.float32))
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(build_app(), ["costmap", str(path), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["points_used"] == 0 and out["unknown_fraction"] == 1.0
    assert out["mean_cost"] is None  # JSON null, never NaN
    (warning,) = out["warnings"]
    assert "no point was used" in warning and "geometry.max_range 60 m" in warning and "--pose" in warning
    plain = CliRunner().invoke(build_app(), ["costmap", str(path)], env={"COLUMNS": "300"})
    assert plain.exit_code == 0 and "mean cost -" in plain.output and "warning:" in plain.output
    # In reach, no warning.
    wide = ["--set", "geometry.max_range=150", "--set", "geometry.size_x=200", "--set", "geometry.size_y=200"]
    near = CliRunner().invoke(build_app(), ["costmap", str(path), "--json", *wide])
    assert json.loads(near.stdout.strip().splitlines()[-1])["warnings"] == []


@pytest.fixture(scope="module")
def teach_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short simulated teach drive (32 x 512 LiDAR, a scan every 1 m) as a ROS 2 bag directory."""
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.scenario.scenes import make_test_scenario
    from pivot_nav.sim.teach import run_teach

    cfg = PivotConfig()
    cfg.sim.lidar_rings, cfg.sim.lidar_columns = 32, 512
    bag = tmp_path_factory.mktemp("teach") / "bag"
    scenario = make_test_scenario("brush", 0, length=14.0, feature_at=9.0)
    run_teach(scenario, cfg, seed=1, bag=bag, scan_spacing_m=1.0)
    return bag


def test_costmap_fuses_a_bags_scans_over_its_odometry(
    tmp_path: Path, teach_bag: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    app = build_app()
    one = CliRunner().invoke(app, ["costmap", str(teach_bag), "--index", "8", "--json", "--out", "one"])
    assert one.exit_code == 0, one.output
    single = json.loads(one.stdout.strip().splitlines()[-1])
    args = ["costmap", str(teach_bag), "--topic", "/ouster/points", "--index", "8", "--accumulate", "6"]
    res = CliRunner().invoke(app, [*args, "--json", "--out", "fused"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["scans"] == 6 and single["scans"] == 1
    assert out["keyframes"] == 6 and out["points_remembered"] > 0
    # Six scans a metre apart see far more of the grid than the last alone.
    assert out["unknown_fraction"] < single["unknown_fraction"] - 0.1
    assert 0 < out["observed_fraction"] <= 1 and 0 <= out["median_solid_factor"] <= 1
    m = Costmap.load(out["npz"])
    assert np.isfinite(m.solid_factor).mean() == pytest.approx(out["observed_fraction"])
    assert (m.observations[np.isfinite(m.solid_factor)] > 0).all()
    assert Path(out["png"]).is_file() and Path(out["solid_png"]).is_file()
    assert json.loads(Path("fused/summary.json").read_text())["scans"] == 6


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--topic", "/nope"], "'/nope' not found"),
        (["--index", "99"], "accepted: -14..13"),
        (["--accumulate", "0"], "at least 1"),
        (["--odom-topic", "/imu/data"], "nav_msgs/msg/Odometry"),
    ],
)
def test_costmap_bag_bad_input_exits_2_with_what_is_accepted(
    tmp_path: Path, teach_bag: Path, monkeypatch: pytest.MonkeyPatch, extra: list[str], needle: str
) -> None:
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(build_app(), ["costmap", str(teach_bag), "--accumulate", "3", *extra, "--json"])
    assert res.exit_code == 2, res.output
    err = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert err["type"] == "CloudTopicError" and needle in err["message"], err


def test_costmap_bag_without_odometry_exits_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.recorder import BagRecorder
    from pivot_nav.sim.scenario.scenes import make_test_scenario

    cfg = PivotConfig()
    cfg.sim.lidar_rings, cfg.sim.lidar_columns = 32, 512
    cloud = SimEnvironment(make_test_scenario("wall", 0), cfg, seed=0).scan(record=False)
    rec = BagRecorder(tmp_path / "scans")
    rec.scan(100_000_000, cloud)
    rec.close()
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(build_app(), ["costmap", "scans", "--accumulate", "1", "--json"])
    assert res.exit_code == 2, res.output
    err = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert "odometry" in err["message"] and "nav_msgs/msg/Odometry" in err["message"], err
