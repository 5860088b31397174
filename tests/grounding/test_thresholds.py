"""Thresholds of tau from a calibration drive: the rule, calibration.yaml, semantic.thresholds_from."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from pivot_nav.config import PivotConfig, apply_overrides, load_config, save_config
from pivot_nav.errors import ConfigError
from pivot_nav.grounding import (
    ArrayPredictions,
    Calibration,
    ThresholdError,
    Thresholds,
    ground,
    thresholds_from_drive,
)
from pivot_nav.grounding.synthetic import Patch, synthetic_drive, write_signals_bag
from pivot_nav.semantic import classify


def _drive(n: int = 200, a: float = 0.1, b: float = 0.5, d: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """tau = a + b tau_ref + e with e = +d, -d, -d, +d, ...: orthogonal to 1 and tau_ref, so the
    least-squares line is exactly (a, b) and the residual sd exactly d sqrt(n / (n - 2))."""
    tau_ref = np.linspace(0.0, 1.0, n)
    e = d * np.resize([1.0, -1.0, -1.0, 1.0], n)
    return a + b * tau_ref + e, tau_ref


def _quantile(x: np.ndarray, q: float) -> float:
    """The linear-interpolation sample quantile, by hand."""
    s = np.sort(x)
    h = (len(s) - 1) * q
    lo = int(np.floor(h))
    return float(s[lo] + (h - lo) * (s[min(lo + 1, len(s) - 1)] - s[lo]))


def test_the_rule_gives_the_thresholds_its_formula_states() -> None:
    tau, tau_ref = _drive()
    t = thresholds_from_drive(tau, tau_ref)
    s = 0.02 * np.sqrt(200 / 198)
    assert t.n == 200 and t.q_clear == 0.5 and t.q_no_go == 0.99 and t.margin_sd == 1.0
    assert t.fit == pytest.approx((0.1, 0.5), abs=1e-12)
    assert t.residual_sd == pytest.approx(s, abs=1e-12)
    assert t.tau_q_clear == pytest.approx(_quantile(tau, 0.5), abs=1e-12)
    assert t.tau_q_no_go == pytest.approx(_quantile(tau, 0.99), abs=1e-12)
    assert t.clear == pytest.approx(_quantile(tau, 0.5) + s, abs=1e-12)
    assert t.no_go == pytest.approx(_quantile(tau, 0.99) + s, abs=1e-12)
    assert t.residual_sd == pytest.approx(0.0201008, abs=1e-7)
    assert 0 <= t.clear <= t.no_go < 1
    # No driven window scores above no_go here (the top 1 % is within the margin).
    assert t.above_no_go == int(np.sum(tau > t.no_go)) == 0
    # Other quantiles and margins: the same formula.
    t2 = thresholds_from_drive(tau, tau_ref, q_clear=0.25, q_no_go=0.9, margin_sd=2.0)
    assert t2.clear == pytest.approx(_quantile(tau, 0.25) + 2 * s, abs=1e-12)
    assert t2.no_go == pytest.approx(_quantile(tau, 0.9) + 2 * s, abs=1e-12)


def test_windows_without_a_score_are_dropped_and_zero_scatter_is_fine() -> None:
    tau, tau_ref = _drive(n=120)
    tau_nan = np.concatenate([tau, [np.nan, 0.5]])
    ref_nan = np.concatenate([tau_ref, [0.2, np.nan]])
    t = thresholds_from_drive(tau_nan, ref_nan)
    assert t.n == 120 and t.no_go == pytest.approx(thresholds_from_drive(tau, tau_ref).no_go, abs=1e-12)
    # tau exactly on a line of tau_ref: s = 0, the thresholds are the quantiles themselves.
    ref = np.linspace(0, 1, 150)
    exact = thresholds_from_drive(0.2 + 0.4 * ref, ref)
    assert exact.residual_sd == pytest.approx(0.0, abs=1e-12)
    assert exact.clear == pytest.approx(0.4)
    assert exact.no_go == pytest.approx(0.2 + 0.4 * _quantile(ref, 0.99))


def test_degenerate_drives_raise_a_typed_error_naming_the_problem() -> None:
    tau, tau_ref = _drive(n=200)
    with pytest.raises(ThresholdError, match=r"50 window\(s\) have both tau and tau_ref; .* at least 100"):
        thresholds_from_drive(tau[:50], tau_ref[:50])
    assert thresholds_from_drive(tau[:50], tau_ref[:50], min_windows=20).n == 50
    with pytest.raises(ThresholdError, match=r"tau is 0\.3 on every window"):
        thresholds_from_drive(np.full(200, 0.3), tau_ref)
    with pytest.raises(ThresholdError, match=r"tau_ref is 0\.5 on every window"):
        thresholds_from_drive(tau, np.full(200, 0.5))
    with pytest.raises(ThresholdError, match="at or above 1: nothing would ever be no-go"):
        thresholds_from_drive(np.linspace(0.3, 1.0, 200) + 0.02 * np.resize([1, -1, -1, 1], 200), tau_ref)
    with pytest.raises(ThresholdError, match="one value per window"):
        thresholds_from_drive(tau, tau_ref[:-1])
    with pytest.raises(ThresholdError, match="q_clear <= q_no_go"):
        thresholds_from_drive(tau, tau_ref, q_clear=0.9, q_no_go=0.5)
    with pytest.raises(ThresholdError, match=r"^0 window\(s\)"):
        thresholds_from_drive(np.full(200, np.nan), tau_ref)


def test_calibration_file_round_trip_and_older_files_without_thresholds(tmp_path: Path) -> None:
    tau, tau_ref = _drive()
    thr = thresholds_from_drive(tau, tau_ref)
    cal = Calibration.default()
    cal.thresholds = thr
    back = Calibration.load(cal.save(tmp_path / "calibration.yaml"))
    assert back.thresholds == thr
    data = yaml.safe_load((tmp_path / "calibration.yaml").read_text())
    assert data["thresholds"]["clear"] == pytest.approx(thr.clear) and data["thresholds"]["n"] == 200
    # A file written before thresholds existed loads, without them.
    del data["thresholds"]
    (tmp_path / "old.yaml").write_text(yaml.safe_dump(data))
    assert Calibration.load(tmp_path / "old.yaml").thresholds is None
    with pytest.raises(Exception, match=r"thresholds\.no_go is missing"):
        Thresholds.from_dict({k: v for k, v in thr.to_dict().items() if k != "no_go"})


# A drive over terrain patches whose metrics rise together (40 windows of 2 m).
PATCHES = [
    Patch(20, 200, 0.2, 0.05),
    Patch(20, 500, 1.0, 0.2),
    Patch(20, 300, 0.5, 0.1),
    Patch(20, 700, 1.5, 0.3),
]


def _preds(d: np.ndarray, seed: int = 0) -> np.ndarray:
    level = {0: 0.1, 1: 0.6, 2: 0.3, 3: 0.8}
    out = np.array([[level[min(int(x // 20), 3)]] * 3 for x in d])
    return np.clip(out + np.random.default_rng(seed).normal(0, 0.05, out.shape), 0, 1)


def test_the_grounding_writes_the_rules_thresholds_or_says_why_not() -> None:
    from pivot_nav.config import GroundingConfig

    sig = synthetic_drive(PATCHES, noise=0.01)
    d = ground(sig).windows.d
    res = ground(sig, GroundingConfig(thresholds_min_windows=20), predictions=ArrayPredictions(_preds(d)))
    assert res.tau is not None and res.calibration.thresholds is not None
    assert res.calibration.thresholds == thresholds_from_drive(res.tau, res.tau_ref, min_windows=20)
    assert res.summary()["thresholds"] == res.calibration.thresholds.to_dict()
    # The default rule needs 100 windows: no thresholds, and the note says why.
    short = ground(sig, GroundingConfig(), predictions=ArrayPredictions(_preds(d)))
    assert short.calibration.thresholds is None
    assert "the threshold rule needs at least 100" in short.calibration.thresholds_note
    assert any("at least 100" in n for n in short.notes)


def _calibration_file(tmp_path: Path, clear: float = 0.3, no_go: float = 0.6) -> Path:
    tau, tau_ref = _drive()
    thr = thresholds_from_drive(tau, tau_ref)
    cal = Calibration.default()
    cal.thresholds = Thresholds(**{**thr.__dict__, "clear": clear, "no_go": no_go})
    return cal.save(tmp_path / "calibration.yaml")


def test_thresholds_from_sets_the_classification_and_set_wins(tmp_path: Path) -> None:
    path = _calibration_file(tmp_path, clear=0.3, no_go=0.6)
    old = load_config(None, ["semantic.clear_max_tau=0.45", "semantic.caution_max_tau=0.75"]).semantic
    cfg = load_config(None, [f"semantic.thresholds_from={path}"])
    assert (cfg.semantic.clear_max_tau, cfg.semantic.caution_max_tau) == (0.3, 0.6)
    # tau between the old and the new thresholds classifies differently.
    assert classify(0.65, old) == "caution" and classify(0.65, cfg.semantic) == "no-go"
    assert classify(0.35, old) == "clear" and classify(0.35, cfg.semantic) == "caution"
    # A --set of a threshold wins over the file (a study's --vary does the same).
    mixed = load_config(None, [f"semantic.thresholds_from={path}", "semantic.caution_max_tau=0.8"])
    assert (mixed.semantic.clear_max_tau, mixed.semantic.caution_max_tau) == (0.3, 0.8)
    assert apply_overrides(cfg, ["semantic.caution_max_tau=0.7"]).semantic.caution_max_tau == 0.7
    fresh = apply_overrides(PivotConfig(), [f"semantic.thresholds_from={path}"])
    assert fresh.semantic.caution_max_tau == 0.6
    # In a config file, thresholds_from wins over the fields beside it; the saved config holds
    # the thresholds the run used and loads back to them.
    conf = tmp_path / "conf.yaml"
    conf.write_text(yaml.safe_dump({"semantic": {"thresholds_from": str(path), "caution_max_tau": 0.9}}))
    from_file = load_config(conf)
    assert from_file.semantic.caution_max_tau == 0.6
    saved = save_config(from_file, tmp_path / "saved.yaml")
    assert load_config(saved).semantic.caution_max_tau == 0.6
    # null: back to the fields.
    assert load_config(conf, ["semantic.thresholds_from=null"]).semantic.caution_max_tau == 0.9


def test_thresholds_from_a_bad_file_is_a_config_error_naming_it(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=f"calibration file {missing} does not exist"):
        load_config(None, [f"semantic.thresholds_from={missing}"])
    old = Calibration.default().save(tmp_path / "old.yaml")
    with pytest.raises(ConfigError, match=rf"calibration file {old} has no 'thresholds'"):
        load_config(None, [f"semantic.thresholds_from={old}"])
    cal = Calibration.default()
    cal.thresholds_note = "no thresholds: 12 window(s) have both tau and tau_ref"
    noted = cal.save(tmp_path / "noted.yaml")
    with pytest.raises(ConfigError, match="12 window"):
        load_config(None, [f"semantic.thresholds_from={noted}"])
    broken = tmp_path / "broken.yaml"
    broken.write_text("thresholds: {clear: high, no_go: 0.7}\n")
    with pytest.raises(ConfigError, match=r"thresholds.clear must be a number, got 'high'"):
        load_config(None, [f"semantic.thresholds_from={broken}"])
    # A --set threshold that contradicts the file's other one fails validation.
    path = _calibration_file(tmp_path, clear=0.3, no_go=0.6)
    with pytest.raises(ConfigError, match="clear_max_tau must not exceed caution_max_tau"):
        load_config(None, [f"semantic.thresholds_from={path}", "semantic.caution_max_tau=0.2"])


def test_cli_ground_writes_thresholds_that_thresholds_from_reads(tmp_path: Path, monkeypatch) -> None:
    from pivot_nav.cli.main import build_app

    monkeypatch.chdir(tmp_path)
    sig = synthetic_drive(PATCHES, noise=0.01)
    bag = write_signals_bag(sig, tmp_path / "bag")
    first = ground(sig)
    lines = ["d,power,vibration,slip"] + [
        f"{d},{p[0]},{p[1]},{p[2]}" for d, p in zip(first.windows.d, _preds(first.windows.d), strict=True)
    ]
    (tmp_path / "preds.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "g"
    args = ["ground", str(bag), "--predictions", "preds.csv", "--out", str(out), "--no-plots"]
    r = CliRunner().invoke(build_app(), [*args, "--json", "--set", "grounding.thresholds_min_windows=20"])
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    cal = Calibration.load(out / "calibration.yaml")
    assert cal.thresholds is not None and s["thresholds"] == cal.thresholds.to_dict()
    # The thresholds are the rule's on the windows the file lists.
    import csv

    rows = list(csv.DictReader((out / "windows.csv").open()))
    tau = np.array([float(x["tau"]) for x in rows])
    tau_ref = np.array([float(x["tau_ref"]) for x in rows])
    want = thresholds_from_drive(tau, tau_ref, min_windows=20)
    assert cal.thresholds.clear == pytest.approx(want.clear, abs=1e-6)
    assert cal.thresholds.no_go == pytest.approx(want.no_go, abs=1e-6)
    cfg = load_config(None, [f"semantic.thresholds_from={out / 'calibration.yaml'}"])
    assert cfg.semantic.caution_max_tau == pytest.approx(cal.thresholds.no_go)
    # The plain report prints them and how to use them.
    r2 = CliRunner().invoke(
        build_app(), [*args[:-3], "--out", str(tmp_path / "g2"), "--no-plots", "--set",
                      "grounding.thresholds_min_windows=20"], env={"COLUMNS": "200"},
    )  # fmt: skip
    assert r2.exit_code == 0, r2.output
    assert f"no-go tau > {want.no_go:.3f}" in r2.output and "semantic.thresholds_from=" in r2.output


def test_the_navigator_classifies_with_the_thresholds_of_the_file(tmp_path: Path) -> None:
    """tau 0.7: caution under the fields' defaults, no-go (a human is asked) under a file's 0.6."""
    from test_navigator import SCAN, FakeAssessor, FakePath, FakePlanner, FakeTracker, fake_costmapper, pose6

    from pivot_nav.navigation import Navigator, NavState
    from pivot_nav.navigation.clock import ManualClock

    path = _calibration_file(tmp_path, clear=0.3, no_go=0.6)

    def first_answer(cfg: PivotConfig) -> tuple[str, NavState]:
        cfg.navigation.roi_strip_m, cfg.navigation.query_ahead_m = 3.0, 0.0
        navi = Navigator(
            FakePath(60.0), cfg, assessor=FakeAssessor(scores=(0.7, 0.7, 0.7)),
            planner=FakePlanner(q_max=2.5), tracker=FakeTracker(), costmapper=fake_costmapper,
            semantic=True, clock=ManualClock(),
        )  # fmt: skip
        navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=0.0)
        step = navi.tick(SCAN, (2.0, 0.0, 0.0), pose6(2.0), t_s=8.0)
        assert step.queries and step.queries[0].tau == pytest.approx(0.7)
        return step.queries[0].cls, step.state

    assert first_answer(PivotConfig())[0] == "caution"
    cls, state = first_answer(load_config(None, [f"semantic.thresholds_from={path}"]))
    assert cls == "no-go" and state is NavState.INTERVENTION
