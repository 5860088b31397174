"""Sensitivity study: the grid, its CSV and figure, shared geometry runs, the CLI's input checks."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.experiment import ExperimentError, parse_seeds
from pivot_nav.sim.study import parse_vary, run_study, write_study

pytest.importorskip("pivot_nav.semantic")


def test_parse_vary_and_seeds() -> None:
    assert parse_vary(["sim.vlm.latency_s=2,4,8", "sim.vlm.model=a,b"]) == [
        ("sim.vlm.latency_s", [2, 4, 8]),
        ("sim.vlm.model", ["a", "b"]),
    ]
    assert parse_seeds("0-3") == [0, 1, 2, 3] and parse_seeds("5,1-2,5") == [5, 1, 2]
    for bad in (["sim.vlm.latency_s"], ["latency=1,2"], ["sim.vlm.latency_s=1,,2"], []):
        with pytest.raises(ExperimentError, match="vary"):
            parse_vary(bad)
    with pytest.raises(ExperimentError, match="twice"):
        parse_vary(["sim.vlm.latency_s=1", "sim.vlm.latency_s=2"])
    for bad_seeds in ("", "a", "4-2", "1,,2"):
        with pytest.raises(ExperimentError, match="accepted"):
            parse_seeds(bad_seeds)


def test_study_grid_writes_csv_and_figure_and_shares_geometry_runs(tmp_path: Path) -> None:
    cfg = apply_overrides(
        PivotConfig(),
        [*profile_overrides("fast"), "navigation.cruise_speed=0.46", "navigation.caution_speed=0.25"],
    )
    seen: list[tuple[int, int]] = []
    res = run_study(
        cfg,
        parse_vary(["sim.vlm.false_stop_rate=0,1"]),
        seeds=[0],
        trials=1,
        workers=1,
        test_kind="tall-grass",
        progress=lambda d, t: seen.append((d, t)),
    )
    # Geometry does not ask the VLM: one run stands for both grid points; PIVOT runs at each.
    assert seen[-1] == (3, 3)
    assert len(res.runs[(0, "geometry")]) == len(res.runs[(1, "geometry")]) == 1
    assert res.runs[(0, "geometry")][0][1] is res.runs[(1, "geometry")][0][1]
    paths = write_study(tmp_path, res)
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
