"""Known-answer tests of the grounding metrics, scalers, correlations, weights and calibration files."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from pivot_nav.config import GroundingConfig
from pivot_nav.grounding import (
    ArrayPredictions,
    AssessorPredictions,
    Calibration,
    CalibrationError,
    FilePredictions,
    GroundingWarning,
    PredictionError,
    Scaler,
    Series,
    compensate_gravity,
    ground,
    make_windows,
    mean_over,
    pearson,
    power_metric,
    slip_metric,
    travelled_distance,
    vibration_metric,
    weights_from_r,
    weights_from_r2,
)
from pivot_nav.grounding.synthetic import Patch, synthetic_drive
from pivot_nav.transforms import rotation_rpy


def _straight_odom(duration: float, speed: float = 1.0, rate: float = 50.0, t0: float = 100.0) -> Series:
    t = np.arange(int(duration * rate) + 1) / rate
    return Series.from_columns(t0 + t, x=speed * t, y=0 * t, z=0 * t, u_odo=np.full(len(t), speed))


def _windows(duration: float = 20.0, **kw: float):
    odom = _straight_odom(duration)
    return odom, make_windows(odom, window_m=kw.get("window_m", 2.0), stride_m=kw.get("stride_m", 2.0))


def test_windows_follow_distance_and_skip_stationary_time() -> None:
    # Drive 5 m at 1 m/s, stand 30 s (with 1 cm jitter), drive 5 m more.
    t1 = np.arange(0, 5, 0.02)
    ts = np.arange(5, 35, 0.02)
    t2 = np.arange(35, 40.02, 0.02)
    rng = np.random.default_rng(0)
    x = np.concatenate([t1, 5 + rng.normal(0, 0.003, len(ts)), 5 + (t2 - 35)])
    odom = Series.from_columns(np.concatenate([t1, ts, t2]), x=x, y=0 * x)
    w = make_windows(odom, window_m=2.0, stride_m=2.0, min_step_m=0.02)
    assert w.total_distance_m == pytest.approx(10.0, abs=0.1)
    assert len(w) + len(w.skipped) == 5
    # The window over the stop at d = 5 m spans the stop and is skipped as stationary; the others last ~2 s.
    assert [round(s.d, 1) for s in w.skipped] == [5.0]
    assert "stationary" in w.skipped[0].reason
    np.testing.assert_allclose(w.duration, 2.0, atol=0.05)


def test_constant_voltage_and_current_give_exactly_v_times_i() -> None:
    _, w = _windows()
    t = 100.0 + np.arange(0, 20.05, 0.1)
    bat = Series.from_columns(t, voltage=np.full(len(t), 48.0), current=np.full(len(t), 12.5))
    p, sign = power_metric(bat, w)
    assert sign == 1
    np.testing.assert_array_equal(p, 48.0 * 12.5)
    # ROS reports a discharging current as negative: auto sign gives positive power.
    neg = Series.from_columns(t, voltage=np.full(len(t), 48.0), current=np.full(len(t), -12.5))
    p2, sign2 = power_metric(neg, w)
    assert sign2 == -1
    np.testing.assert_array_equal(p2, 600.0)


def test_power_boundaries_are_interpolated() -> None:
    # P(t) = 10 t (linear): the mean over [a, b] is 5 (a + b) exactly, whatever the sampling.
    t = np.array([0.0, 0.7, 1.3, 3.1, 4.0])
    y = 10 * t
    m = mean_over(t, y, np.array([0.2, 1.0]), np.array([2.5, 3.9]))
    np.testing.assert_allclose(m, [5 * (0.2 + 2.5), 5 * (1.0 + 3.9)], rtol=1e-12)
    # Zero-order hold: y = 1 on [0, 1), 3 on [1, 2): mean over [0.5, 1.5] is 2.
    assert mean_over(
        np.array([0.0, 1.0, 2.0]), np.array([1.0, 3.0, 5.0]), np.array([0.5]), np.array([1.5]), hold=True
    )[0] == pytest.approx(2.0)


@pytest.mark.parametrize("freq", [5.0, 12.0, 25.0])
def test_sinusoid_in_band_gives_a_squared_over_two_per_axis(freq: float) -> None:
    _, w = _windows(40.0)
    fs, amp = 200.0, 0.8
    t = 100.0 + np.arange(int(40 * fs) + 1) / fs
    s = amp * np.sin(2 * np.pi * freq * t)
    imu = Series.from_columns(
        t, ax=s, ay=0 * t, az=np.full(len(t), 9.80665), qx=0 * t, qy=0 * t, qz=0 * t, qw=1 + 0 * t
    )
    vib, info = vibration_metric(imu, w, band_hz=(1.0, 30.0))
    assert info.gravity == "orientation"
    np.testing.assert_allclose(vib, amp**2 / 2, rtol=0.02)
    # Three axes with the same sinusoid: the sum is three times A^2/2.
    imu3 = Series.from_columns(t, ax=s, ay=s, az=9.80665 + s, qx=0 * t, qy=0 * t, qz=0 * t, qw=1 + 0 * t)
    vib3, _ = vibration_metric(imu3, w, band_hz=(1.0, 30.0))
    np.testing.assert_allclose(vib3, 3 * amp**2 / 2, rtol=0.02)


def test_sinusoid_out_of_band_gives_about_zero() -> None:
    _, w = _windows(40.0)
    fs, amp = 200.0, 0.8
    t = 100.0 + np.arange(int(40 * fs) + 1) / fs
    for f in (60.0, 0.2):
        s = amp * np.sin(2 * np.pi * f * t)
        imu = Series.from_columns(t, ax=s, ay=0 * t, az=0 * t)
        vib, _ = vibration_metric(imu, w, band_hz=(1.0, 30.0), gravity="none")
        assert np.max(vib) < 1e-3 * amp**2 / 2


def test_segment_welch_matches_scipy_on_the_same_samples() -> None:
    from scipy.signal import welch

    rng = np.random.default_rng(3)
    fs, n = 100.0, 1000
    t = np.arange(n) / fs
    a = rng.normal(size=(n, 3))
    imu = Series.from_columns(t, ax=a[:, 0], ay=a[:, 1], az=a[:, 2])
    odom = Series.from_columns(t, x=t.copy(), y=0 * t)
    w = make_windows(odom, window_m=t[-1] - 1e-9, stride_m=1.0, min_step_m=0.0)
    vib, info = vibration_metric(imu, w, band_hz=(2.0, 40.0), gravity="none", nperseg=64)
    f, pxx = welch(a, fs=fs, nperseg=64, noverlap=32, axis=0, detrend="linear")
    vib_c, _ = vibration_metric(imu, w, band_hz=(2.0, 40.0), gravity="none", nperseg=64, detrend="constant")
    _, pxx_c = welch(a, fs=fs, nperseg=64, noverlap=32, axis=0, detrend="constant")
    band = (f >= 2.0) & (f <= 40.0)
    expected = pxx[band].sum() * (f[1] - f[0])
    assert info.nperseg == 64
    assert vib[0] == pytest.approx(expected, rel=1e-9)
    assert vib_c[0] == pytest.approx(pxx_c[band].sum() * (f[1] - f[0]), rel=1e-9)


def test_gravity_removed_under_tilted_orientations() -> None:
    rng = np.random.default_rng(7)
    n = 500
    rpy = rng.uniform(-0.6, 0.6, size=(n, 3))
    motion = rng.normal(0, 0.3, size=(n, 3))
    acc = np.empty((n, 3))
    quats = np.empty((n, 4))
    for k in range(n):
        R = rotation_rpy(*rpy[k])
        acc[k] = motion[k] + R.T @ np.array([0.0, 0.0, 9.80665])
        quats[k] = _quat_from_matrix(R)
    t = np.arange(n) / 100.0
    imu = Series.from_columns(
        t,
        ax=acc[:, 0],
        ay=acc[:, 1],
        az=acc[:, 2],
        qx=quats[:, 0],
        qy=quats[:, 1],
        qz=quats[:, 2],
        qw=quats[:, 3],
    )
    comp, method = compensate_gravity(imu)
    assert method == "orientation"
    np.testing.assert_allclose(comp, motion, atol=1e-9)


def test_lowpass_gravity_estimate_without_orientation() -> None:
    fs = 200.0
    t = np.arange(int(20 * fs)) / fs
    g_body = 9.80665 * np.array([np.sin(0.3), 0.0, np.cos(0.3)])
    vib = 0.5 * np.sin(2 * np.pi * 10 * t)
    imu = Series.from_columns(t, ax=g_body[0] + vib, ay=0 * t, az=g_body[2] + 0 * t)
    comp, method = compensate_gravity(imu, mode="auto")
    assert method.startswith("lowpass")
    inner = slice(400, -400)  # filter edges aside
    assert np.abs(comp[inner].mean(axis=0)).max() < 0.01
    np.testing.assert_allclose(comp[inner, 0], vib[inner], atol=0.02)


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    w = np.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return np.array([x, y, z, w])


def test_known_speed_gap_gives_that_slip() -> None:
    odom, w = _windows(20.0)
    odom = Series.from_columns(odom.t, x=odom.col("x"), y=odom.col("y"), u_odo=np.full(len(odom), 0.75))
    tc = 100.0 + np.arange(0, 20.05, 0.05)
    cmd = Series.from_columns(tc, u_cmd=np.full(len(tc), 1.0))
    slip, u_cmd, u_odo = slip_metric(cmd, odom, w)
    np.testing.assert_allclose(slip, 0.25, atol=1e-12)
    np.testing.assert_allclose(u_cmd, 1.0)
    np.testing.assert_allclose(u_odo, 0.75)


def test_travelled_distance_ignores_jitter() -> None:
    rng = np.random.default_rng(1)
    xy = rng.normal(0, 0.002, size=(1000, 2))
    assert travelled_distance(xy, min_step_m=0.02)[-1] < 0.05
    assert travelled_distance(xy, min_step_m=0.0)[-1] > 2.0


def test_paper_r2_give_paper_weights() -> None:
    w = weights_from_r2({"power": 0.74, "vibration": 0.67, "slip": 0.57})
    assert [round(w[m], 2) for m in ("power", "vibration", "slip")] == [0.37, 0.34, 0.29]
    w2, notes = weights_from_r({"power": np.sqrt(0.74), "vibration": np.sqrt(0.67), "slip": np.sqrt(0.57)})
    assert w2 == pytest.approx(w)
    assert notes == []
    assert Calibration.default().weights_tuple() == (0.37, 0.34, 0.29)


def test_negative_r_gets_zero_weight_with_a_warning() -> None:
    with pytest.warns(GroundingWarning, match="slip: R = -0.500 is negative"):
        w, notes = weights_from_r({"power": 0.6, "vibration": 0.8, "slip": -0.5})
    assert w == pytest.approx({"power": 0.36, "vibration": 0.64, "slip": 0.0})
    assert len(notes) == 1
    # Missing modality (no battery): weights over the rest.
    w3, _ = weights_from_r({"power": None, "vibration": 0.5, "slip": 0.5})
    assert w3 == pytest.approx({"power": 0.0, "vibration": 0.5, "slip": 0.5})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GroundingWarning)
        with pytest.raises(CalibrationError, match="no modality has a positive correlation"):
            weights_from_r({"power": -0.2, "vibration": None, "slip": -0.1})


def test_pearson_errors_are_typed_never_nan() -> None:
    with pytest.raises(CalibrationError, match="2 window"):
        pearson([0.1, 0.2], [0.3, 0.4], what="power")
    with pytest.raises(CalibrationError, match="predictions are constant"):
        pearson([0.5, 0.5, 0.5, 0.5], [0.1, 0.2, 0.3, 0.4], what="power")
    with pytest.raises(CalibrationError, match="1 window"):
        pearson([0.1, np.nan, np.nan], [0.3, 0.4, 0.5], what="slip")
    c = pearson([0.0, 0.5, 1.0, 0.25], [0.0, 1.0, 2.0, 0.5])
    assert (c.r, c.r2, c.n) == (pytest.approx(1.0), pytest.approx(1.0), 4)


def test_scalers_minmax_percentile_and_clipping() -> None:
    v = np.arange(101.0)
    mm = Scaler.fit(v)
    assert (mm.lo, mm.hi) == (0.0, 100.0)
    np.testing.assert_allclose(mm.transform([-5.0, 50.0, 150.0, np.nan]), [0.0, 0.5, 1.0, np.nan])
    pc = Scaler.fit(v, kind="percentile", percentiles=(10, 90))
    assert (pc.lo, pc.hi) == (10.0, 90.0)
    assert pc.transform([50.0])[0] == 0.5
    assert Scaler.from_dict(pc.to_dict()) == pc


# A drive over four patches whose three metrics rise together; predictions know the patch.
PATCHES = [
    Patch(8, 200, 0.2, 0.05),
    Patch(8, 500, 1.0, 0.2),
    Patch(8, 300, 0.5, 0.1),
    Patch(8, 700, 1.5, 0.3),
]


def _preds_for(res_d: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    level = {0: (0.1, 0.1, 0.1), 1: (0.6, 0.6, 0.6), 2: (0.3, 0.35, 0.3), 3: (0.9, 0.9, 0.9)}
    out = np.array([level[min(int(d // 8), 3)] for d in res_d])
    return np.clip(out + rng.normal(0, noise, out.shape), 0, 1)


def test_ground_end_to_end_on_a_synthetic_drive() -> None:
    sig = synthetic_drive(PATCHES, noise=0.01)
    cfg = GroundingConfig(window_m=2.0, stride_m=2.0)
    first = ground(sig, cfg)
    assert len(first.windows) == 16
    # Windows entirely inside patch 1 (d in [8, 16]) measure its power and slip.
    inside = (first.windows.d_start >= 8.05) & (first.windows.d_end <= 15.95)
    np.testing.assert_allclose(first.metrics.power_w[inside], 500.0, rtol=1e-9)
    np.testing.assert_allclose(first.metrics.slip_mps[inside], 0.2, atol=1e-9)
    np.testing.assert_allclose(first.metrics.vibration[inside], 3 * 1.0**2 / 2, rtol=0.03)
    assert first.calibration.weights_source == "paper"
    res = ground(sig, cfg, predictions=ArrayPredictions(_preds_for(first.windows.d, 0.05)))
    assert set(res.available) == {"power", "vibration", "slip"}
    for m in ("power", "vibration", "slip"):
        c = res.correlations[m]
        assert c is not None and c.n == 16 and c.r > 0.9
    assert sum(res.calibration.weights.values()) == pytest.approx(1.0)
    assert res.tau is not None and res.tau_ref_corr is not None and res.tau_ref_corr.r > 0.9
    # tau is the weighted sum of the predictions.
    w = np.array(res.calibration.weights_tuple())
    np.testing.assert_allclose(res.tau, res.predictions @ w)
    # Reusing the calibration keeps its scalers and weights.
    again = ground(sig, cfg, predictions=res.predictions, calibration=res.calibration)
    assert again.calibration.weights == res.calibration.weights
    np.testing.assert_allclose(again.normalised, res.normalised)


def test_ground_prediction_errors() -> None:
    sig = synthetic_drive(PATCHES)
    cfg = GroundingConfig()
    with pytest.raises(CalibrationError, match="no window has a prediction"):
        ground(sig, cfg, predictions=np.full((16, 3), np.nan))
    with pytest.raises(CalibrationError, match="constant"):
        ground(sig, cfg, predictions=np.full((16, 3), 0.5))
    few = np.full((16, 3), np.nan)
    few[:2] = 0.3
    with pytest.raises(CalibrationError, match="need at least 3"):
        ground(sig, cfg, predictions=few)
    with pytest.raises(PredictionError, match=r"\[0, 1\]"):
        ground(sig, cfg, predictions=np.full((16, 3), 1.5))
    with pytest.raises(PredictionError, match="shape"):
        ground(sig, cfg, predictions=np.zeros((3, 3)))


def test_prediction_file_alignment_csv_and_jsonl(tmp_path) -> None:
    sig = synthetic_drive(PATCHES)
    base = ground(sig, GroundingConfig())
    d = base.windows.d
    preds = _preds_for(d)
    csv_path = tmp_path / "p.csv"
    lines = ["d,power,vibration,slip,geometry"]
    # Rows slightly off-centre (within dd/2), one row far away (ignored), and a blank cell (missing).
    for k, (di, row) in enumerate(zip(d, preds, strict=True)):
        slip = "" if k == 3 else f"{row[2]}"
        lines.append(f"{di + 0.4},{row[0]},{row[1]},{slip},{k / 20}")
    lines.append("500.0,0.5,0.5,0.5,0.1")
    csv_path.write_text("\n".join(lines) + "\n")
    fp = FilePredictions.load(csv_path)
    got = fp.predict(base.windows)
    np.testing.assert_allclose(got[:, :2], preds[:, :2])
    assert np.isnan(got[3, 2])
    assert "1 prediction row(s)" in fp.notes[0]
    np.testing.assert_allclose(fp.geometry(base.windows), np.arange(16) / 20)
    jl = tmp_path / "p.jsonl"
    jl.write_text(
        "\n".join(
            json.dumps({"d": float(a), "power": float(b[0]), "vibration": float(b[1]), "slip": float(b[2])})
            for a, b in zip(d, preds, strict=True)
        )
    )
    np.testing.assert_allclose(FilePredictions.load(jl).predict(base.windows), preds)
    bad = tmp_path / "bad.csv"
    bad.write_text("d,power,vibration\n1,0.2,0.3\n")
    with pytest.raises(PredictionError, match=r"lacks column\(s\) \['slip'\]"):
        FilePredictions.load(bad)


def test_assessor_adapter_plugs_into_ground() -> None:
    from pivot_nav.errors import PivotError

    sig = synthetic_drive(PATCHES)
    base = ground(sig, GroundingConfig())
    preds = _preds_for(base.windows.d)

    class FakeAssessment:
        def __init__(self, p: np.ndarray) -> None:
            self.power, self.vibration, self.slip = (float(v) for v in p)

    class FakeAssessor:
        name = "fake"
        simulated = True

        def assess(self, query: int) -> FakeAssessment:
            if query == 5:
                raise PivotError("timeout")
            return FakeAssessment(preds[query])

    src = AssessorPredictions(FakeAssessor(), make_query=lambda windows, k: k)
    res = ground(sig, GroundingConfig(), predictions=src)
    assert res.predictions is not None
    assert np.isnan(res.predictions[5]).all()
    assert res.correlations["power"] is not None and res.correlations["power"].n == 15
    assert any("timeout" in n for n in res.notes)


def test_calibration_round_trip_and_validation(tmp_path) -> None:
    sig = synthetic_drive(PATCHES)
    res = ground(sig, GroundingConfig(), predictions=_preds_for(ground(sig).windows.d, 0.05))
    p = res.calibration.save(tmp_path / "calibration.yaml")
    import yaml

    data = yaml.safe_load(p.read_text())
    for key in ("weights", "r", "r2", "p_value", "n", "scalers", "window_m", "band_hz", "sources"):
        assert key in data
    back = Calibration.load(p)
    assert back.weights == pytest.approx(res.calibration.weights)
    assert back.scalers == res.calibration.scalers
    assert back.n == res.calibration.n
    assert back.band_hz == res.calibration.band_hz
    (tmp_path / "bad.yaml").write_text("weights: {power: 0.5, vibration: 0.6, slip: 0.2}\n")
    with pytest.raises(CalibrationError, match="sum to 1"):
        Calibration.load(tmp_path / "bad.yaml")
    (tmp_path / "nan.yaml").write_text("weights: {power: .nan, vibration: 0.5, slip: 0.5}\n")
    with pytest.raises(CalibrationError, match="finite"):
        Calibration.load(tmp_path / "nan.yaml")
    with pytest.raises(CalibrationError, match="does not exist"):
        Calibration.load(tmp_path / "none.yaml")
