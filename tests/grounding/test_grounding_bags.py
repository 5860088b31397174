"""Grounding through real bags (ROS 2 mcap/sqlite3, ROS 1) and logs, the Husky drive, bad inputs, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from pivot_nav.config import GroundingConfig
from pivot_nav.errors import BagError
from pivot_nav.grounding import (
    ClockJumpError,
    InsufficientDataError,
    Series,
    Signals,
    ground,
    read_signals,
)
from pivot_nav.grounding.synthetic import Patch, synthetic_drive, write_signals_bag
from pivot_nav.io.logs import write_log

PATCHES = [Patch(6, 300, 0.4, 0.1), Patch(6, 600, 1.2, 0.25)]


@pytest.fixture(scope="module")
def drive() -> Signals:
    return synthetic_drive(PATCHES, rates_hz={"imu": 100.0})


def _bag_path(tmp_path, storage: str):
    return tmp_path / ("drive.bag" if storage == "ros1" else f"drive_{storage}")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "ros1"])
def test_bag_round_trip_auto_topics_bulk_equals_per_message(tmp_path, drive: Signals, storage: str) -> None:
    path = write_signals_bag(drive, _bag_path(tmp_path, storage), storage=storage)  # type: ignore[arg-type]
    sig = read_signals(path)
    assert sig.missing == []
    assert {n: sig.sources[n]["topic"] for n in ("battery", "imu", "cmd", "odom")} == {
        "battery": "/battery", "imu": "/imu/data", "cmd": "/cmd_vel", "odom": "/odom",
    }  # fmt: skip
    assert all(
        sig.sources[n]["decode"] == "bulk" and sig.sources[n]["found"] == "auto"
        for n in ("battery", "imu", "cmd", "odom")
    )
    slow = read_signals(path, GroundingConfig(bulk_decode=False))
    assert slow.sources["imu"]["decode"] == "per-message"
    for name in ("battery", "imu", "cmd", "odom"):
        fast_s, slow_s, ref = sig.get(name), slow.get(name), drive.get(name)
        assert fast_s is not None and slow_s is not None and ref is not None
        np.testing.assert_array_equal(fast_s.values, slow_s.values)
        np.testing.assert_allclose(fast_s.t, ref.t, atol=2e-9)
        for col in ref.columns:
            np.testing.assert_allclose(fast_s.col(col), ref.col(col), rtol=1e-6 if name == "battery" else 0)
    res = ground(sig)
    inside = (res.windows.d_start >= 6.05) & (res.windows.d_end <= 11.95)
    np.testing.assert_allclose(res.metrics.power_w[inside], 600.0, rtol=1e-5)
    np.testing.assert_allclose(res.metrics.slip_mps[inside], 0.25, atol=1e-9)
    np.testing.assert_allclose(res.metrics.vibration[inside], 3 * 1.2**2 / 2, rtol=0.03)


def test_named_topics_untwisted_cmd_and_missing_topic_lists_topics(tmp_path, drive: Signals) -> None:
    names = {"battery": "/bms/state", "imu": "/sensors/imu", "cmd": "/nav/cmd", "odom": "/lidar/odom"}
    path = write_signals_bag(drive, tmp_path / "named", topics=names, cmd_stamped=False)
    sig = read_signals(path, topics=names)
    assert {n: sig.sources[n]["found"] for n in names} == dict.fromkeys(names, "named")
    assert (
        sig.sources["cmd"]["msgtype"] == "geometry_msgs/msg/Twist" and sig.sources["cmd"]["decode"] == "bulk"
    )
    assert sig.cmd is not None and np.all(sig.cmd.col("u_cmd") == 1.0)
    with pytest.raises(BagError) as err:
        read_signals(path, topics={"imu": "/imu/data"})
    msg = str(err.value)
    assert (
        "'/imu/data' not found" in msg and "/sensors/imu [sensor_msgs/msg/Imu" in msg and "/bms/state" in msg
    )
    with pytest.raises(BagError, match="has type sensor_msgs/msg/Imu"):
        read_signals(path, topics={"odom": "/sensors/imu"})


def test_bag_without_battery_still_gives_vibration_and_slip(tmp_path, drive: Signals) -> None:
    no_bat = Signals(imu=drive.imu, cmd=drive.cmd, odom=drive.odom)
    path = write_signals_bag(no_bat, tmp_path / "nobat", storage="sqlite3")
    res = ground(read_signals(path))
    assert res.missing_signals == ["battery"] and res.missing_metrics == ["power"]
    assert np.isnan(res.metrics.power_w).all() and np.isfinite(res.metrics.vibration).all()
    rng = np.random.default_rng(0)
    preds = np.clip(res.normalised + rng.normal(0, 0.05, res.normalised.shape), 0, 1)
    preds[:, 0] = 0.5
    fitted = ground(read_signals(path), predictions=np.nan_to_num(preds, nan=0.5))
    assert fitted.calibration.weights["power"] == 0.0
    assert fitted.calibration.weights["vibration"] + fitted.calibration.weights["slip"] == pytest.approx(1.0)
    assert fitted.summary()["r2"]["power"] is None


def test_csv_and_parquet_logs(tmp_path, drive: Signals) -> None:
    files = []
    for name in ("battery", "imu", "cmd", "odom"):
        s = drive.get(name)
        assert s is not None
        files.append(write_log(tmp_path / f"{name}.csv", {"t": s.t, **{c: s.col(c) for c in s.columns}}))
    sig = read_signals(files)
    assert sig.missing == [] and sig.sources["imu"]["decode"] == "log"
    res_csv = ground(sig)
    res_ref = ground(drive)
    np.testing.assert_allclose(res_csv.metrics.as_array(), res_ref.metrics.as_array(), rtol=1e-12)
    pq = pytest.importorskip("pyarrow")
    assert pq is not None
    o = drive.odom
    assert o is not None
    p = write_log(tmp_path / "odom.parquet", {"t": o.t, "x": o.col("x"), "y": o.col("y")})
    only = read_signals([p])
    assert only.odom is not None and only.odom.columns == ("x", "y") and len(only.odom) == len(o)


def test_husky_bag(sample_data) -> None:
    bag = sample_data / "husky-bag" / "test1.bag"
    if not bag.is_file():
        pytest.skip("husky-bag/test1.bag not in the sample data")
    sig = read_signals(bag)
    assert sig.sources["imu"]["decode"] == "bulk" and sig.sources["odom"]["decode"] == "bulk"
    assert sig.sources["imu"]["count"] == 11865 and sig.sources["odom"]["count"] == 3952
    res = ground(sig)
    s = res.summary()
    # The wheel odometry integrates to 358.8 m (its twist integrates to the same); the GPS track spans ~146 m.
    assert s["distance_m"] == pytest.approx(358.8, abs=0.5)
    assert s["windows"] + s["skipped"] == 179 and s["windows"] >= 170
    assert s["missing"] == {"signals": ["battery", "cmd"], "metrics": ["power", "slip"]}
    assert np.isfinite(res.metrics.vibration).all() and (res.metrics.vibration > 0).all()
    assert s["vibration"]["gravity"] == "orientation"
    assert s["vibration"]["band_hz"][1] == pytest.approx(15.0, abs=0.05)  # capped at Nyquist of the 30 Hz IMU
    np.testing.assert_allclose(res.tau_ref, res.normalised[:, 1])


def test_cli_ground_reports_the_husky_bag_in_plain_text(sample_data, tmp_path, monkeypatch) -> None:
    from pivot_nav.cli.main import build_app

    bag = sample_data / "husky-bag" / "test1.bag"
    if not bag.is_file():
        pytest.skip("husky-bag/test1.bag not in the sample data")
    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(build_app(), ["ground", str(bag), "--no-plots"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert "178 windows over 358.8 m, 1 skipped (stationary: 1)" in r.output
    assert "imu: /imu/data (11865 samples" in r.output and "odom: /husky_velocity_controller/odom" in r.output
    assert "missing: signals battery, cmd; cannot compute power, slip" in r.output
    assert f"inputs: {bag}" in r.output


def _odom(t: np.ndarray) -> Series:
    return Series.from_columns(t, x=t - t[0], y=0 * t, u_odo=np.ones(len(t)))


def test_bad_inputs_unsorted_duplicated_nan_jump_short() -> None:
    t = np.arange(0, 20, 0.02)
    imu_t = np.arange(0, 20, 0.005)
    acc = np.column_stack([0.3 * np.sin(2 * np.pi * 8 * imu_t), 0 * imu_t, 9.80665 + 0 * imu_t])
    imu = Series.from_columns(imu_t, ax=acc[:, 0], ay=acc[:, 1], az=acc[:, 2])
    clean = ground(Signals(imu=imu, odom=_odom(t)))
    # Swap two neighbours, duplicate one stamp, put NaN in two samples: same windows and metrics.
    it = imu_t.copy()
    a = acc.copy()
    it[[100, 101]] = it[[101, 100]]
    a[[100, 101]] = a[[101, 100]]
    it = np.insert(it, 500, it[500])
    a = np.insert(a, 500, a[500], axis=0)
    a[2000, 1] = np.nan
    messy = Series.from_columns(it, ax=a[:, 0], ay=a[:, 1], az=a[:, 2])
    res = ground(Signals(imu=messy, odom=_odom(t)))
    assert any("sorted 1 out-of-order" in n for n in res.notes)
    assert any("dropped 1 sample(s) with a duplicated timestamp" in n for n in res.notes)
    assert any("dropped 1 sample(s) with NaN" in n for n in res.notes)
    np.testing.assert_allclose(res.metrics.vibration, clean.metrics.vibration, rtol=2e-3)
    # A clock jump back by 5 s.
    jt = imu_t.copy()
    jt[2000:] -= 5.0
    with pytest.raises(ClockJumpError, match=r"imu: time jumps back by 4\.995 s at sample 2000"):
        ground(Signals(imu=Series.from_columns(jt, ax=acc[:, 0], ay=acc[:, 1], az=acc[:, 2]), odom=_odom(t)))
    # A forward gap of 3 s in the IMU: windows touching it are skipped with the reason.
    keep = (imu_t < 9.0) | (imu_t > 12.0)
    gap = ground(Signals(imu=Series(imu_t[keep], acc[keep], ("ax", "ay", "az")), odom=_odom(t)))
    assert len(gap.windows) == len(clean.windows) - 3  # [8, 10], [10, 12], [12, 14] m at 1 m/s
    assert all("imu gap of 3.01" in s.reason for s in gap.windows.skipped)
    # Shorter than one window.
    with pytest.raises(InsufficientDataError, match=r"less than one 2\.0 m window"):
        ground(Signals(imu=imu, odom=_odom(np.arange(0, 1.5, 0.02))))


def test_cli_ground_writes_outputs_and_json(tmp_path, monkeypatch, drive: Signals) -> None:
    from pivot_nav.cli.main import build_app

    monkeypatch.chdir(tmp_path)
    path = write_signals_bag(drive, tmp_path / "bag")
    first = ground(drive)
    rng = np.random.default_rng(2)
    preds = np.clip(first.normalised + rng.normal(0, 0.05, first.normalised.shape), 0, 1)
    lines = ["d,power,vibration,slip,geometry"] + [
        f"{d},{p[0]},{p[1]},{p[2]},{g}"
        for d, p, g in zip(first.windows.d, preds, np.linspace(0, 1, len(preds)), strict=True)
    ]
    (tmp_path / "preds.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "g"
    runner = CliRunner()
    args = [
        "ground",
        str(path),
        "--predictions",
        "preds.csv",
        "--out",
        str(out),
        "--json",
        "--topics",
        "imu=/imu/data",
    ]
    r = runner.invoke(build_app(), args)
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    assert s["windows"] == len(first.windows) and s["missing"]["metrics"] == []
    assert set(s["weights"]) == {"power", "vibration", "slip"} and sum(
        s["weights"].values()
    ) == pytest.approx(1.0)
    assert s["tau_ref_corr"]["r"] > 0.8
    for f in ("windows.csv", "calibration.yaml", "config.yaml", "scatter_power.png", "scatter_vibration.png",
              "scatter_slip.png", "tau_vs_tau_ref.png"):  # fmt: skip
        assert (out / f).is_file(), f
    header = (out / "windows.csv").read_text().splitlines()[0].split(",")
    assert header[:10] == ["d", "t_start", "t_end", "power_w", "vibration", "slip_mps", "power_norm",
                           "vibration_norm", "slip_norm", "tau_ref"]  # fmt: skip
    assert header[10:14] == ["pred_power", "pred_vibration", "pred_slip", "tau"]
    from pivot_nav.grounding import Calibration

    cal = Calibration.load(out / "calibration.yaml")
    assert cal.weights == pytest.approx(s["weights"])
    # Bad input: exit 2 with the topic list; a missing predictions file too.
    r2 = runner.invoke(build_app(), ["ground", str(path), "--topics", "odom=/nope", "--json"])
    assert r2.exit_code == 2 and "/odom [nav_msgs/msg/Odometry" in json.loads(r2.stdout)["error"]["message"]
    r3 = runner.invoke(build_app(), ["ground", str(path), "--predictions", "missing.csv"])
    assert r3.exit_code == 2
    # The plain report (no --json) names every signal's topic, the inputs and the table.
    r4 = runner.invoke(
        build_app(),
        ["ground", str(path), "--predictions", "preds.csv", "--no-plots", "--topics", "imu=/imu/data"],
        env={"COLUMNS": "200"},
    )
    assert r4.exit_code == 0, r4.output
    assert f"{s['windows']} windows" in r4.output and "imu: /imu/data" in r4.output
    assert f"inputs: {path}" in r4.output, r4.output
    assert "grounding" in r4.output and "weights: " in r4.output
