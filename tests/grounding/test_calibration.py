"""pivot calibrate: scan before each window, swept-strip ROI, fake OpenAI server, resume, dry run, Dask."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fakevlm import FakeVLM, Reply
from pivot_nav.cloud import PointCloud
from pivot_nav.grounding.synthetic import Patch, synthetic_drive, write_signals_bag

PATCHES = [
    Patch(6, 250, 0.3, 0.05),
    Patch(6, 750, 1.2, 0.25),
    Patch(6, 450, 0.7, 0.12),
    Patch(6, 300, 0.4, 0.2),
]
SMALL_VIEWS = [
    "--set",
    "semantic.render_width=96",
    "--set",
    "semantic.intensity_min_height=16",
    "--set",
    "semantic.render_point_px=1",
]


def _scan(rng: np.random.Generator) -> PointCloud:
    """A 16 x 64 organised ground scan ahead of the sensor (each one a little different)."""
    az = np.linspace(-np.pi, np.pi, 64, endpoint=False)
    rng_m = np.linspace(2.0, 14.0, 16)[:, None] * np.ones((1, 64))
    x = (rng_m * np.cos(az)).ravel()
    y = (rng_m * np.sin(az)).ravel()
    z = -0.9 + 0.02 * rng.standard_normal(x.size)
    xyz = np.stack([x, y, z], axis=1).astype(np.float32)
    return PointCloud(xyz=xyz, intensity=rng.uniform(0, 100, x.size).astype(np.float32), shape=(16, 64))


def write_drive(path: Path, seed: int = 0, *, patches=PATCHES, **kw) -> Path:
    sig = synthetic_drive(patches, rates_hz={"imu": 100.0}, seed=seed, noise=0.02)
    assert sig.odom is not None
    rng = np.random.default_rng(seed)
    t = sig.odom.t
    scans = [(float(ts), _scan(rng)) for ts in np.arange(t[0], t[-1], 0.5)]
    return write_signals_bag(sig, path, scans=scans, **kw)


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return write_drive(tmp_path_factory.mktemp("calib") / "drive")


def _answers(n: int, seed: int = 0) -> list[Reply]:
    rng = np.random.default_rng(seed)
    return [
        Reply.answer(
            {
                "vibration score": float(v),
                "power consumption score": float(p),
                "wheel slip score": float(s),
                "reasoning": "varied",
            }
        )
        for p, v, s in rng.uniform(0.05, 0.95, (n, 3))
    ]


def _cli(args: list[str]) -> dict:
    from pivot_nav.cli.main import build_app

    res = CliRunner().invoke(build_app(), args)
    assert res.stdout.strip(), res.output
    return json.loads(res.stdout.strip().splitlines()[-1])


def _plans(bag: Path):
    from pivot_nav.calibration import plan_windows, scan_times
    from pivot_nav.config import PivotConfig
    from pivot_nav.grounding import read_signals
    from pivot_nav.grounding.clock import BagClock
    from pivot_nav.grounding.pipeline import measure

    cfg = PivotConfig()
    m = measure(read_signals(bag), cfg.grounding, name="drive")
    st = scan_times(bag, BagClock.from_dict(m.sources["_clock"]))
    return (m, *plan_windows(m, st, cfg.calibration, cfg.grounding, width=1.38))


def test_plan_picks_the_scan_lookahead_before_each_window_and_the_swept_strip(bag, tmp_path) -> None:
    m, plans, notes = _plans(bag)
    assert len(m.windows) == 12
    # Windows [0,2] .. [4,6] m start less than lookahead - tolerance = 5 m in: no scan before them.
    assert [p.k for p in plans] == list(range(3, 12)) and "3 window(s) have no scan 6 m before" in notes[0]
    for p in plans:
        assert p.scan_d == pytest.approx(m.windows.d_start[p.k] - 6.0, abs=0.3)  # scans every ~0.5 m
        assert p.scan_time <= m.windows.t_start[p.k]
        roi = p.roi_robot()  # straight drive along +x: the strip is 6 to 8 m ahead, 1.38 m wide
        assert roi[:, 0].min() == pytest.approx(m.windows.d_start[p.k] - p.scan_d, abs=0.05)
        assert np.ptp(roi[:, 0]) == pytest.approx(2.0, abs=0.05)
        np.testing.assert_allclose([roi[:, 1].min(), roi[:, 1].max()], [-0.69, 0.69], atol=1e-6)
    # The same drive recorded on a simulated clock (headers from 0 s, log clock elsewhere):
    # the same scans for the same windows.
    sim = write_drive(tmp_path / "simtime", header_offset_s=1_700_000_000.0, log_latency_s=0.004)
    m2, plans2, _ = _plans(sim)
    assert m2.sources["_clock"]["simulated_time"] is True
    assert [(p.k, p.scan_index) for p in plans2] == [(p.k, p.scan_index) for p in plans]

    def box(ps):
        return [[*q.roi_world.min(axis=0), *q.roi_world.max(axis=0), *q.pose] for q in ps]

    np.testing.assert_allclose(box(plans2), box(plans), atol=1e-6)


def test_openai_one_query_per_window_resumes_after_failures_and_dry_run_counts(bag, tmp_path) -> None:
    cache = tmp_path / "cache"
    common = [
        str(bag),
        "--assessor",
        "openai",
        "--cache-dir",
        str(cache),
        "--retries",
        "0",
        "--json",
        "--no-plots",
        "--concurrency",
        "3",
        *SMALL_VIEWS,
    ]
    with FakeVLM() as vlm:
        dry = _cli(["calibrate", *common, "--base-url", vlm.url, "--dry-run", "--out", str(tmp_path / "dry")])
        assert len(vlm.requests) == 0
        assert dry["queries"] == 9 and dry["asked"] == 9 and dry["cached"] == 0 and dry["request_bytes"] > 0
        # First run: the server answers 5 requests, then fails every other one (HTTP 400, not retried).
        vlm.script(*_answers(5))
        vlm.set_default(Reply.status(400))
        first = _cli(["calibrate", *common, "--base-url", vlm.url, "--out", str(tmp_path / "a")])
        assert len(vlm.requests) == 9 and vlm.max_in_flight <= 3
        assert first["asked"] == 5 and first["failed"] == 4 and first["n"]["power"] == 5
        rows = (tmp_path / "a" / "predictions.csv").read_text().splitlines()
        assert (
            rows[0] == "bag,d,power,vibration,slip,query_id,latency_s,cached,simulated,error"
            and len(rows) == 10
        )
        assert sum("AssessmentError: HTTP 400" in r for r in rows) == 4
        again = _cli(
            ["calibrate", *common, "--base-url", vlm.url, "--dry-run", "--out", str(tmp_path / "dry2")]
        )
        assert again["cached"] == 5 and again["asked"] == 4 and len(vlm.requests) == 9
        # Rerun: only the 4 unanswered windows are asked.
        vlm.script(*_answers(4, seed=1))
        with_plots = [a for a in common if a != "--no-plots"]
        second = _cli(["calibrate", *with_plots, "--base-url", vlm.url, "--out", str(tmp_path / "b")])
        assert len(vlm.requests) == 13
        assert second["asked"] == 4 and second["cached"] == 5 and second["failed"] == 0
        assert second["n"] == {"power": 9, "vibration": 9, "slip": 9}
        assert abs(sum(second["weights"].values()) - 1.0) < 1e-9
        for name in ("calibration.yaml", "windows.csv", "predictions.csv", "summary.json"):
            assert (tmp_path / "b" / name).is_file()
        # The paper's figures: prediction vs measurement with R^2 per metric, tau vs tau_ref.
        assert set(second["figures"]) >= {"scatter_power", "scatter_vibration", "scatter_slip", "tau_compare"}
        assert all(Path(p).stat().st_size > 1000 for p in second["figures"].values())
        # Each request carried five images (the five views).
        assert all(len(r.images) == 5 for r in vlm.requests)


@pytest.mark.slow
def test_sim_assessor_on_a_teach_drive_matches_the_teach_predictions(tmp_path) -> None:
    """The same drive, assessed from its own scans: the answers and R^2 of pivot teach's predictions.

    The simulated VLM at its defaults (score noise from the paper's R^2, confusions): its errors
    belong to the terrain (the error field), so the two commands see the same errors where they
    look at the same ground (within a few hundredths here), and their R^2 agree.
    """
    import csv

    from pivot_nav.grounding import Calibration, thresholds_from_drive

    # A coarser LiDAR than the default (fewer columns), fine enough that each window has returns.
    small = ["--set", "sim.lidar_rings=64", "--set", "sim.lidar_columns=512"]
    teach_dir = tmp_path / "teach"
    args = ["--segment", "grass", "--seed", "1", "--scan-spacing", "1.0", "--out", str(teach_dir), "--json"]
    # --calibrate: pivot calibrate BAG --assessor sim on the drive, into teach/calibration/.
    teach = _cli(["teach", *args, *small, "--calibrate"])
    bag = teach["bag"]
    calib = teach["calibration"]
    c_dir = teach_dir / "calibration"
    assert calib["out"] == str(c_dir) and (c_dir / "config.yaml").is_file()
    assert calib["simulated"] is True and calib["queries"] >= 100 and calib["failed"] == 0
    # The thresholds in calibration.yaml are the rule's on the windows it lists; where the rule
    # cannot give any (on this short meadow drive a few no-evidence answers near 1 put the no-go
    # threshold above 1), the file says why, in the rule's own words.
    from pivot_nav.grounding.thresholds import ThresholdError

    cal = Calibration.load(c_dir / "calibration.yaml")
    win = list(csv.DictReader((c_dir / "windows.csv").open()))
    tau = np.array([float(r["tau"]) if r["tau"] else np.nan for r in win])
    tau_ref = np.array([float(r["tau_ref"]) for r in win])
    try:
        want = thresholds_from_drive(tau, tau_ref)
    except ThresholdError as exc:
        assert cal.thresholds is None and str(exc) in cal.thresholds_note
    else:
        assert cal.thresholds is not None and calib["thresholds"] == cal.thresholds.to_dict()
        assert cal.thresholds.n == want.n == calib["queries"]
        assert cal.thresholds.clear == pytest.approx(want.clear, abs=1e-6)
        assert cal.thresholds.no_go == pytest.approx(want.no_go, abs=1e-6)
    rows = list(csv.DictReader((c_dir / "predictions.csv").open()))
    assert len(rows) == calib["queries"] and all(r["simulated"] == "1" for r in rows)
    taught = {round(float(r["d"]), 3): r for r in csv.DictReader((teach_dir / "predictions.csv").open())}
    # Window by window, the same terrain under the same swept strip (odometry vs true track aside).
    mods = ("power", "vibration", "slip")
    diff = np.array(
        [[abs(float(r[m]) - float(taught[round(float(r["d"]), 3)][m])) for m in mods] for r in rows]
    )
    # Each answer comes from the returns of a scan (the evidence-limited VLM): pivot teach's
    # from a level scan off the path, calibrate's from the drive's own scan, so the two see
    # different returns of the same ground. Window by window they differ by a few hundredths
    # in vibration and slip, more in power (the mix of tall and short grass the returns show).
    print("median |diff|", np.median(diff, axis=0), "max", diff.max(axis=0))
    assert np.median(diff, axis=0).max() <= 0.12 and np.median(diff[:, 1:], axis=0).max() <= 0.03
    # R^2 over the same windows (the first windows have no scan 6 m before them).
    same = tmp_path / "teach_same.csv"
    keep = {round(float(r["d"]), 3) for r in rows}
    with same.open("w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=["d", "power", "vibration", "slip", "simulated"])
        wr.writeheader()
        wr.writerows(r for d, r in taught.items() if d in keep)
    ref = _cli(
        ["ground", bag, "--predictions", str(same), "--json", "--no-plots", "--out", str(tmp_path / "g")]
    )
    assert ref["n"] == calib["n"]
    for m in ("power", "vibration", "slip"):
        assert abs(calib["r2"][m] - ref["r2"][m]) <= 0.05, (m, calib["r2"], ref["r2"])


def test_sim_assessor_needs_the_teach_sidecar(bag, tmp_path) -> None:
    from pivot_nav.cli.main import build_app

    res = CliRunner().invoke(
        build_app(), ["calibrate", str(bag), "--assessor", "sim", "--json", "--out", str(tmp_path / "x")]
    )
    assert res.exit_code == 2
    err = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert err["type"] == "ConfigError" and "summary.json and config.yaml beside the bag" in err["message"]


def test_bag_without_scans_is_bad_input_naming_the_topics(tmp_path) -> None:
    from pivot_nav.cli.main import build_app

    path = write_signals_bag(synthetic_drive(PATCHES, rates_hz={"imu": 100.0}), tmp_path / "noscan")
    res = CliRunner().invoke(
        build_app(), ["calibrate", str(path), "--dry-run", "--json", "--out", str(tmp_path / "o")]
    )
    assert res.exit_code == 2
    err = json.loads(res.stdout.strip().splitlines()[-1])["error"]
    assert (
        err["type"] == "ScanError" and "no topic of type" in err["message"] and "/imu/data" in err["message"]
    )


@pytest.fixture(scope="module")
def cluster():
    import logging

    import distributed

    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=logging.ERROR,
    ) as c:
        yield c


def _eight_bags(root: Path) -> tuple[list[Path], Path]:
    """7 drives, one corrupt bag, and a predictions file with a bag column for the 7."""
    from pivot_nav.grounding import ground

    bags, lines = [], ["bag,d,power,vibration,slip"]
    rng = np.random.default_rng(5)
    for k in range(7):
        patches = [
            Patch(4, float(rng.uniform(200, 900)), float(rng.uniform(0.2, 1.5)), float(rng.uniform(0, 0.3)))
            for _ in range(3)
        ]
        sig = synthetic_drive(patches, rates_hz={"imu": 100.0}, seed=k)
        bags.append(write_signals_bag(sig, root / f"drive{k}"))
        res = ground(sig)
        pred = np.clip(res.normalised + rng.normal(0, 0.1, res.normalised.shape), 0, 1)
        lines += [f"drive{k},{d},{p[0]},{p[1]},{p[2]}" for d, p in zip(res.windows.d, pred, strict=True)]
    bad = root / "corrupt.mcap"
    bad.write_bytes(b"not an mcap file at all" * 100)
    bags.insert(3, bad)
    (root / "preds.csv").write_text("\n".join(lines) + "\n")
    return bags, root / "preds.csv"


def test_dask_eight_bags_on_two_workers_same_calibration_and_the_bad_bag_is_named(tmp_path, cluster) -> None:
    bags, preds = _eight_bags(tmp_path)
    args = ["ground", *map(str, bags), "--predictions", str(preds), "--json", "--no-plots"]
    local = _cli([*args, "--out", str(tmp_path / "local")])
    dist = _cli([*args, "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "dask")])
    assert set(local["failures"]) == set(dist["failures"]) == {str(bags[3])}
    assert "BagError" in dist["failures"][str(bags[3])] and "corrupt.mcap" in dist["failures"][str(bags[3])]
    assert dist["bags"] == [f"drive{k}" for k in range(7)]
    assert dist["windows"] == local["windows"] == 7 * 6
    for m in ("power", "vibration", "slip"):
        assert dist["r2"][m] == pytest.approx(local["r2"][m], abs=1e-12)
        assert dist["weights"][m] == pytest.approx(local["weights"][m], abs=1e-12)
    a = (tmp_path / "local" / "calibration.yaml").read_text().split("created:")[0]
    b = (tmp_path / "dask" / "calibration.yaml").read_text().split("created:")[0]
    assert a.replace(str(tmp_path / "local"), "") == b.replace(str(tmp_path / "dask"), "")
    windows = (tmp_path / "dask" / "windows.csv").read_text().splitlines()
    assert windows[0].startswith("bag,d,") and sum(r.startswith("drive6,") for r in windows) == 6


def _answer_of(body: dict, offset: int = 1) -> Reply:
    """A varied answer that is a function of the request (its views) and ``offset``, not of
    when it came."""
    import hashlib

    digest = hashlib.sha256(json.dumps(body, sort_keys=True).encode()).digest()
    return _answers(1, seed=int.from_bytes(digest[:8], "little") + offset)[0]


def test_dask_calibrate_two_bags_against_the_fake_server(tmp_path, cluster) -> None:
    """Two bags fanned out over a Dask cluster against a real HTTP server give what one process
    gives: the same 18 predictions and the same fit.

    Two workers ask at once, so the server answers each request by its content, not by its
    order (answers in script order would go to whichever window's request came first). Those
    answers are arbitrary and the views' PNG bytes differ with the machine's libraries, so the
    set (``offset``) is the first under which some modality correlates with the drives (weights
    can be formed), found on one process here: this test is of the fan-out, not of the fit."""
    import functools

    bags = [write_drive(tmp_path / f"d{k}", seed=k) for k in range(2)]

    def calibrate(offset: int, out: Path, *extra: str) -> tuple[dict, int]:
        with FakeVLM() as vlm:
            vlm.responder = functools.partial(_answer_of, offset=offset)
            s = _cli(
                ["calibrate", *map(str, bags), "--base-url", vlm.url, "--cache-dir", str(out / "c"),
                 "--json", "--no-plots", "--out", str(out / "o"), *extra, *SMALL_VIEWS]
            )  # fmt: skip
            return s, len(vlm.requests)

    for offset in range(1, 13):
        local, _ = calibrate(offset, tmp_path / f"local{offset}")
        if "error" not in local:
            break
        assert local["error"]["type"] == "CalibrationError", local
    else:
        pytest.fail("no answer set of 12 gave a correlating modality")
    s, asked = calibrate(offset, tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    assert asked == 18
    assert s.get("bags") == 2, s
    assert s["queries"] == 18 and s["asked"] == 18 and s["n"]["power"] == 18
    for key in ("n", "r", "weights", "thresholds"):
        assert key in s and s[key] == local[key], key
    assert sum(s["weights"].values()) == pytest.approx(1.0)

    def predictions(run: str) -> list[list[str]]:
        """predictions.csv's rows, each without its latency_s (a timing)."""
        rows = [r.split(",") for r in (tmp_path / run / "o" / "predictions.csv").read_text().splitlines()]
        at = rows[0].index("latency_s")
        return [r[:at] + r[at + 1 :] for r in rows]

    rows, local_rows = predictions("dask"), predictions(f"local{offset}")
    assert sorted({r[0] for r in rows[1:]}) == ["d0", "d1"]
    assert rows[0] == local_rows[0] and sorted(rows[1:]) == sorted(local_rows[1:])


def test_killed_run_resumes_asking_only_the_rest(bag, tmp_path) -> None:
    """Kill ``pivot calibrate`` halfway (SIGKILL, a real process), rerun: only the unanswered are asked."""
    import os
    import subprocess
    import sys
    import time

    cache = tmp_path / "cache"
    args = ["calibrate", str(bag), "--cache-dir", str(cache), "--concurrency", "1", "--json", "--no-plots",
            "--set", "calibration.batch_size=1", *SMALL_VIEWS]  # fmt: skip
    code = "import sys; from pivot_nav.cli.main import main; sys.argv[0] = 'pivot'; main()"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    with FakeVLM(default=_answers(1)[0]) as vlm:
        vlm.script(*(Reply(text=r.text, delay_s=0.2) for r in _answers(9)))
        proc = subprocess.Popen(
            [sys.executable, "-c", code, *args, "--base-url", vlm.url, "--out", str(tmp_path / "a")],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + 60
            while len(vlm.requests) < 4 and time.monotonic() < deadline and proc.poll() is None:
                time.sleep(0.05)
        finally:
            proc.kill()
            proc.wait()
        asked_before = len(vlm.requests)
        answered = len([p for p in cache.glob("*/*.json") if not p.name.startswith(".")])
        assert asked_before >= 4 and 3 <= answered < 9
        second = _cli([*args, "--base-url", vlm.url, "--out", str(tmp_path / "b")])
        assert len(vlm.requests) - asked_before == 9 - answered
    assert second["asked"] == 9 - answered and second["cached"] == answered and second["n"]["power"] == 9
