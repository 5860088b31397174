"""One clock per bag, truncated bags and malformed prediction files (real bags in tmp_path)."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest

from pivot_nav.config import GroundingConfig
from pivot_nav.grounding import (
    FilePredictions,
    GroundingWarning,
    PredictionError,
    SignalError,
    ground,
    read_signals,
)
from pivot_nav.grounding.clock import TopicTimes, resolve_clock
from pivot_nav.grounding.synthetic import Patch, synthetic_drive, write_signals_bag

PATCHES = [Patch(8, 250, 0.3, 0.05), Patch(8, 700, 1.1, 0.25), Patch(8, 400, 0.6, 0.12)]
T0 = 1_700_000_000.0


@pytest.fixture(scope="module")
def drive():
    return synthetic_drive(PATCHES, rates_hz={"imu": 100.0}, t0=T0)


def _preds(res, seed=3):
    rng = np.random.default_rng(seed)
    return np.clip(res.normalised + rng.normal(0, 0.08, res.normalised.shape), 0, 1)


def test_sim_time_bag_grounds_with_the_figures_of_aligned_clocks(tmp_path, drive) -> None:
    # Aligned: header = log; sim time: header clock from 0 s, log clock at T0 (+ 5 ms receive latency).
    aligned = write_signals_bag(drive, tmp_path / "aligned", cmd_stamped=False)
    simtime = write_signals_bag(
        drive, tmp_path / "simtime", cmd_stamped=False, header_offset_s=T0, log_latency_s=0.005
    )
    ref = ground(read_signals(aligned))
    sig = read_signals(simtime)
    clock = sig.sources["_clock"]
    assert clock["shifted"] == ["cmd"] and clock["simulated_time"] is True
    assert clock["offset_s"] == pytest.approx(T0 + 0.005, abs=1e-6)
    assert sorted(clock["header_topics"]) == ["battery", "imu", "odom"]
    assert any("cmd (no header) moved onto the header clock" in n for n in sig.notes)
    # The battery's first stamp is exactly 0 s: real time on this clock, not "use log time".
    assert sig.battery is not None and sig.battery.t[0] == 0.0
    res = ground(sig)
    assert len(res.windows) == len(ref.windows) == 12
    np.testing.assert_allclose(res.windows.d, ref.windows.d, atol=1e-9)
    np.testing.assert_allclose(res.metrics.power_w, ref.metrics.power_w, rtol=1e-6)
    np.testing.assert_allclose(res.metrics.slip_mps, ref.metrics.slip_mps, rtol=1e-6, atol=1e-9)
    # The IMU grid at t ~ 1.7e9 s carries float rounding of ~0.2 us; near 0 s it carries none.
    np.testing.assert_allclose(res.metrics.vibration, ref.metrics.vibration, rtol=1e-3)
    preds = _preds(ref)
    a = ground(read_signals(aligned), predictions=preds).summary()
    b = ground(read_signals(simtime), predictions=preds).summary()
    for m in ("power", "vibration", "slip"):
        assert b["r2"][m] == pytest.approx(a["r2"][m], abs=1e-4)
        assert b["weights"][m] == pytest.approx(a["weights"][m], abs=1e-4)
    assert b["clock"]["shifted"] == ["cmd"]
    # --time-source bag: log time everywhere, the same drive again.
    bag_t = read_signals(simtime, GroundingConfig(time_source="bag"))
    assert bag_t.sources["_clock"]["time_source"] == "bag" and bag_t.sources["_clock"]["shifted"] == []
    np.testing.assert_allclose(ground(bag_t).metrics.as_array(), ref.metrics.as_array(), rtol=1e-3)


def test_zero_stamp_off_the_topics_clock_is_dropped_not_log_time() -> None:
    log = T0 + np.arange(10) * 0.1
    stamps = log - 0.002
    stamps[4] = 0.0  # a driver that forgot to stamp one message
    times, clock = resolve_clock({"battery": TopicTimes(stamps, log, True)})
    assert np.isnan(times["battery"][4]) and np.isfinite(np.delete(times["battery"], 4)).all()
    assert clock.dropped_zero == {"battery": 1} and not clock.simulated_time
    # On a simulated clock that starts at 0 s, the same zero stamp is the first sample's real time.
    sim = np.arange(10) * 0.1
    times, clock = resolve_clock({"battery": TopicTimes(sim, sim + 500.0, True)})
    assert times["battery"][0] == 0.0 and clock.dropped_zero == {} and clock.simulated_time


def test_truncated_bag_uses_the_readable_part_and_says_where(tmp_path, drive) -> None:
    path = write_signals_bag(drive, tmp_path / "cut")
    full = read_signals(path)
    mcap = next(p for p in os.listdir(path) if p.endswith(".mcap"))
    data = (path / mcap).read_bytes()
    (path / mcap).write_bytes(data[: int(len(data) * 0.6)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sig = read_signals(path)
    msgs = [str(w.message) for w in caught if issubclass(w.category, GroundingWarning)]
    assert len(msgs) == 1 and "is truncated: an incomplete record at byte" in msgs[0]
    assert sig.sources["_truncated"]["byte"] < len(data) * 0.6
    assert sig.imu is not None and full.imu is not None
    assert 0.2 * len(full.imu) < len(sig.imu) < 0.8 * len(full.imu)
    np.testing.assert_array_equal(sig.imu.values, full.imu.values[: len(sig.imu)])
    res = ground(sig)  # the readable part grounds like the start of the whole drive
    ref = ground(full)
    k = len(res.windows)
    assert 2 <= k < len(ref.windows)
    np.testing.assert_allclose(res.metrics.power_w[: k - 1], ref.metrics.power_w[: k - 1], rtol=1e-9)
    assert any("truncated" in n for n in res.notes)


def test_bag_without_odometry_is_a_clear_error(tmp_path, drive) -> None:
    from pivot_nav.grounding import Signals

    path = write_signals_bag(Signals(battery=drive.battery, imu=drive.imu), tmp_path / "noodom")
    with pytest.raises(SignalError, match="odometry is required"):
        ground(read_signals(path))


@pytest.mark.parametrize(
    ("cell", "match"),
    [
        ("1.5", r"row 3, column 'vibration': 1\.5 is outside \[0, 1\]"),
        ("nan", r"row 3, column 'vibration': 'nan'"),
        ("-0.2", r"row 3, column 'vibration': -0\.2 is outside"),
    ],
)
def test_prediction_file_out_of_range_or_nan_names_the_row(tmp_path, cell: str, match: str) -> None:
    rows = ["d,power,vibration,slip", "1,0.1,0.2,0.3", "3,0.2,0.3,0.4", f"5,0.3,{cell},0.5", "7,0.4,,0.6"]
    p = tmp_path / "preds.csv"
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(PredictionError, match=match):
        FilePredictions.load(p)
    rows[3] = "5,0.3,0.4,0.5"
    p.write_text("\n".join(rows) + "\n")
    ok = FilePredictions.load(p)  # an empty cell is a window without a prediction
    assert np.isnan(ok.scores[3, 1]) and ok.scores[2, 1] == 0.4
