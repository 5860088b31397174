"""Sensitivity study: the grid, its CSV and figure, shared geometry runs, the CLI's input checks."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.evaluation import stopper_answers
from pivot_nav.sim.report import write_outputs
from pivot_nav.sim.runs import StudyError
from pivot_nav.sim.scenario import make_scene
from pivot_nav.sim.study import StudySpec, parse_seeds, parse_vary, run_study
from pivot_nav.sim.trial import run_trial
from pivot_nav.sim.vlm import draws_agree


def test_parse_vary_and_seeds() -> None:
    assert parse_vary(["sim.vlm.latency_s=2,4,8", "sim.vlm.model=a,b"]) == [
        ("sim.vlm.latency_s", [2, 4, 8]),
        ("sim.vlm.model", ["a", "b"]),
    ]
    assert parse_seeds("0-3") == [0, 1, 2, 3] and parse_seeds("5,1-2,5") == [5, 1, 2]
    for bad in (["sim.vlm.latency_s"], ["latency=1,2"], ["sim.vlm.latency_s=1,,2"], []):
        with pytest.raises(StudyError, match="vary"):
            parse_vary(bad)
    with pytest.raises(StudyError, match="twice"):
        parse_vary(["sim.vlm.latency_s=1", "sim.vlm.latency_s=2"])
    for bad_seeds in ("", "a", "4-2", "1,,2"):
        with pytest.raises(StudyError, match="accepted"):
            parse_seeds(bad_seeds)


def test_study_grid_writes_csv_and_figure_and_shares_geometry_runs(tmp_path: Path) -> None:
    cfg = apply_overrides(
        PivotConfig(),
        [*profile_overrides("fast"), "navigation.cruise_speed=0.46", "navigation.caution_speed=0.25"],
    )
    seen: list[tuple[float, int]] = []
    vary = tuple(parse_vary(["sim.vlm.false_stop_rate=0,1"]))
    spec = StudySpec(vary=vary, seeds=(0,), segment="tall-grass")
    res = run_study(cfg, spec, progress=lambda d, t: seen.append((d, t)))
    # Geometry does not ask the VLM: one run stands for both grid points; PIVOT runs at each.
    assert seen[-1] == (3, 3)
    assert len(res.runs[(0, "geometry")]) == len(res.runs[(1, "geometry")]) == 1
    assert res.runs[(0, "geometry")][0] is res.runs[(1, "geometry")][0]
    paths = write_outputs(tmp_path, res)
    with paths["csv"].open() as fh:
        rows = list(csv.DictReader(fh))
    complete = {(r["sim.vlm.false_stop_rate"], r["method"]): r for r in rows if r["segment"] == "complete"}
    assert set(complete) == {("0", "geometry"), ("0", "pivot"), ("1", "geometry"), ("1", "pivot")}
    assert all(r["vlm"] == ("simulated" if r["method"] == "pivot" else "none") for r in rows)
    # A VLM that stops at everything costs PIVOT its autonomy on traversable grass (FPs appear).
    assert float(complete[("1", "pivot")]["fp"]) > float(complete[("0", "pivot")]["fp"])
    assert float(complete[("1", "pivot")]["autonomy_mean"]) < float(complete[("0", "pivot")]["autonomy_mean"])
    assert complete[("0", "geometry")]["autonomy_mean"] == complete[("1", "geometry")]["autonomy_mean"]
    doc = json.loads(paths["json"].read_text())
    assert doc["vlm"] == "simulated" and doc["vary"]["sim.vlm.false_stop_rate"] == [0, 1]
    assert paths["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with paths["runs"].open() as fh:
        runs = list(csv.DictReader(fh))
    assert {r["method"] for r in runs} == {"geometry", "pivot"} and len(runs) == 4 * 2


def test_cli_study_rejects_bad_input_with_exit_2(tmp_path: Path) -> None:
    from pivot_nav.cli.main import build_app

    runner = CliRunner()
    app = build_app()
    for args in (
        ["--vary", "sim.vlm.latency_s"],
        ["--vary", "sim.vlm.nope=1,2"],
        ["--vary", "sim.vlm.stopper_miss_rate=0,2"],
        ["--vary", "sim.vlm.latency_s=1", "--seeds", "x"],
        ["--vary", "sim.vlm.latency_s=1", "--method", "lidar"],
    ):
        r = runner.invoke(app, ["study", *args, "--out", str(tmp_path / "run"), "--workers", "1"])
        assert r.exit_code == 2, (args, r.output)


def _door_cfg() -> PivotConfig:
    return apply_overrides(
        PivotConfig(),
        [*profile_overrides("fast"), "navigation.cruise_speed=0.46", "navigation.caution_speed=0.25"],
    )


def test_draws_agree_compares_every_decision_under_both_rates() -> None:
    rates = {"stopper_miss_rate": 0.0, "false_stop_rate": 0.0, "confusion_rate": 0.05}
    draws = [("stopper_miss_rate", 0.3), ("confusion_rate", 0.5)]
    assert draws_agree(draws, rates, {**rates, "stopper_miss_rate": 0.2})
    assert not draws_agree(draws, rates, {**rates, "stopper_miss_rate": 0.31})
    assert not draws_agree(draws, rates, {**rates, "confusion_rate": 0.6})
    # A rate no decision was taken on changes nothing; no decisions at all: always the same run.
    assert draws_agree(draws, rates, {**rates, "false_stop_rate": 1.0})
    assert draws_agree([], rates, {**rates, "stopper_miss_rate": 1.0})


@pytest.mark.slow
def test_a_run_stands_in_for_a_grid_point_only_when_it_is_the_same_run(tmp_path: Path) -> None:
    cfg = _door_cfg()
    scenarios = [make_scene("door", s, cfg) for s in (0, 1)]
    lowest = []
    for s, scenario in enumerate(scenarios):
        u = [
            v
            for name, v in run_trial(scenario, "pivot", s, cfg=cfg).vlm_draws or []
            if name == "stopper_miss_rate"
        ]
        assert u, "the door must be asked about"
        lowest.append(min(u))
    # Below every draw of both worlds: no miss, the same runs; above one draw of each: a miss.
    same, missed = min(lowest) / 2.0, (max(lowest) + 1.0) / 2.0

    def spec(rates: tuple[float, ...], reuse: bool = True, seeds: tuple[int, ...] = (0,)) -> StudySpec:
        vary = (("sim.vlm.stopper_miss_rate", rates),)
        return StudySpec(vary=vary, seeds=seeds, methods=("pivot",), segment="door", reuse=reuse)

    # On a local Dask cluster: the stand-ins are decided as the runs come back.
    res = run_study(cfg, spec((0.0, same, missed), seeds=(0, 1)), workers=2)
    assert (res.count("ran"), res.count("same")) == (4, 2)
    for w in range(2):
        base, reused, other = (res.runs[(pi, "pivot")][w].result for pi in range(3))
        assert reused is base and other is not base
        # Above the door's draw the VLM overlooks it: that point ran. Overlooked, the door is
        # answered as the returns around it (no-go "no-evidence" when it shows nothing else),
        # so the robot hits it or stops at it: never both.
        ev = [q["evidence"] for q in other.queries]
        assert any("closed-door" in e["returns"] and e["stopper"] is None for e in ev)
        seg = other.metrics.segments["complete"]
        assert seg.collisions + seg.tp >= 1 and not any(
            iv.collision and iv.true_positive for iv in other.interventions
        )
        assert base.metrics.segments["complete"].tp == 1 and base.metrics.segments["complete"].collisions == 0
    # The stand-in is exact: running that grid point gives the same run.
    reused = res.runs[(1, "pivot")][0].result
    direct = run_trial(
        scenarios[0], "pivot", 0, cfg=apply_overrides(cfg, [f"sim.vlm.stopper_miss_rate={same}"])
    )
    assert direct.metrics.to_dict() == reused.metrics.to_dict()
    assert np.array_equal(direct.track.xy, reused.track.xy) and direct.queries == reused.queries
    paths = write_outputs(tmp_path, res)
    with paths["runs"].open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["segment"] == "complete"]
    by_rate = {(float(r["sim.vlm.stopper_miss_rate"]), r["seed"]): r["same_as"] for r in rows}
    for seed in ("0", "1"):
        assert by_rate[(0.0, seed)] == by_rate[(missed, seed)] == ""
        assert by_rate[(same, seed)] == "sim.vlm.stopper_miss_rate=0.0"
    draws = {(float(r["sim.vlm.stopper_miss_rate"]), r["seed"]): r["stopper_draws"] for r in rows}
    assert float(draws[(0.0, "0")].split(";")[0]) == pytest.approx(lowest[0], abs=5e-4)
    doc = json.loads(paths["json"].read_text())
    assert (doc["runs_computed"], doc["runs_reused"]) == (4, 2)
    # Without reuse every point runs, and the results are the same.
    full = run_study(cfg, spec((0.0, same), reuse=False))
    assert (full.count("ran"), full.count("same")) == (2, 0)
    assert full.runs[(1, "pivot")][0].result.metrics.to_dict() == reused.metrics.to_dict()
    # With the planner's budget on the wall clock a run is not deterministic: nothing is reused.
    clocked = run_study(apply_overrides(cfg, ["planner.budget_edges_per_ms=null"]), spec((0.0, same)))
    assert (clocked.count("ran"), clocked.count("same")) == (2, 0)


def test_the_figure_bands_pool_every_run_at_a_value_over_the_other_keys(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from pivot_nav.sim.evaluation import SegmentMetrics
    from pivot_nav.sim.report import plot_study, pooled_spread
    from pivot_nav.sim.runs import RunRecord, TrialJob
    from pivot_nav.sim.study import StudyResult

    def run(auto_m: float, minutes: float) -> RunRecord:
        seg = SegmentMetrics("complete", 100.0, auto_m, 1, 1, 0, minutes * 60.0)
        job = TrialJob(world_seed=0, segment="door", method="pivot")
        return RunRecord(job, SimpleNamespace(metrics=SimpleNamespace(segments={"complete": seg})))

    spec = StudySpec(vary=(("a", (1, 2)), ("b", ("x", "y"))), seeds=(0, 1), methods=("pivot",))
    points = spec.points()
    # a=1: autonomy 90, 94 (b=x) and 96, 100 (b=y); a=2: one run per point.
    runs = {0: [run(90.0, 60.0), run(94.0, 62.0)], 1: [run(96.0, 64.0), run(100.0, 66.0)]}
    runs.update({2: [run(80.0, 50.0)], 3: [run(80.0, 50.0)]})
    records = [r for pi in range(4) for r in runs[pi]]
    study = StudyResult(spec, points, records, owners=[[pi] for pi in range(4) for _ in runs[pi]])
    band = pooled_spread(study, "pivot", "a", [1, 2], "autonomy")
    assert band is not None
    mean, std = band
    assert mean.tolist() == pytest.approx([95.0, 80.0])
    assert std.tolist() == pytest.approx([float(np.std([90, 94, 96, 100], ddof=1)), 0.0])
    by_b = pooled_spread(study, "pivot", "b", ["x", "y"], "time_min")
    assert by_b is not None and by_b[0].tolist() == pytest.approx([(60 + 62 + 50) / 3, (64 + 66 + 50) / 3])
    # A value without runs (a study read back from its CSV) has no band.
    assert pooled_spread(study, "pivot", "a", [1, 3], "autonomy") is None
    rows = [
        {
            "a": p.as_dict()["a"],
            "b": p.as_dict()["b"],
            "method": "pivot",
            "segment": "complete",
            "autonomy_mean": 90.0,
            "tp": 1.0,
            "fp": 0.0,
            "collisions": 0.0,
            "time_min_mean": 60.0,
        }
        for p in points
    ]
    png = plot_study(study, tmp_path / "study.png", rows=rows)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_threshold_sweep_counts_missed_stoppers_and_draws_the_tradeoff(tmp_path: Path) -> None:
    """A branch across the path: answered no-go under the default no-go threshold, caution (let
    through, a missed stopper) when the threshold is 1; tradeoff.png is written."""
    cfg = apply_overrides(
        PivotConfig(),
        [*profile_overrides("fast"), "sim.vlm.stopper_miss_rate=0", "sim.vlm.false_stop_rate=0"],
    )
    vary = tuple(parse_vary(["semantic.caution_max_tau=0.828,1.0"]))
    res = run_study(cfg, StudySpec(vary=vary, seeds=(0,), methods=("pivot",), segment="branch"))
    paths = write_outputs(tmp_path, res)
    with paths["csv"].open() as fh:
        rows = {r["semantic.caution_max_tau"]: r for r in csv.DictReader(fh) if r["segment"] == "complete"}
    assert set(rows) == {"0.828", "1.0"}
    low, high = rows["0.828"], rows["1.0"]
    assert float(low["stopper_queries"]) >= 1 and float(low["missed_stoppers"]) == 0
    assert float(high["stopper_queries"]) >= 1 and float(high["missed_stoppers"]) >= 1
    # The per-run counts are the ones the queries give against the scenario's stoppers.
    for rec in (res.runs[(pi, "pivot")][0] for pi in range(2)):
        sc = make_scene("branch", 0, apply_overrides(cfg, list(rec.job.overrides)))
        missed = sum(
            1 for q in rec.result.queries if q["class"] in ("clear", "caution") and q["tau"] > 0.9
        )  # a stopper's answer scores near 1; nothing else on this stretch does
        assert rec.stopper_counts("complete")[1] == missed
        assert rec.stoppers == stopper_answers(sc, rec.result.queries)
    assert paths["tradeoff"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with paths["runs"].open() as fh:
        runs = list(csv.DictReader(fh))
    assert {r["missed_stoppers"] for r in runs if r["semantic.caution_max_tau"] == "0.828"} == {"0"}
