"""``pivot plan`` in-process: ok and no_path JSON, PNG, bad input exit codes."""

from __future__ import annotations

import json
import shlex
import sys

import numpy as np
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app
from pivot_nav.costmap import Costmap


def _setup(tmp_path, wall: bool = False):
    cm = Costmap.empty(size_x=30, size_y=20, resolution=0.2, center=(10.1, 0.1))
    if wall:
        X, _Y = cm.cell_centers()
        cm.lethal[(X > 7.9) & (X < 8.3)] = True
    npz = cm.save(tmp_path / "map.npz")
    csv = tmp_path / "taught.csv"
    csv.write_text("x,y\n0,0\n30,0\n")
    return npz, csv


def test_plan_ok_json_and_png(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    npz, csv = _setup(tmp_path)
    args = ["plan", str(npz), "--path", str(csv), "--start", "2,0,0", "--json", "--png", "p.png"]
    res = CliRunner().invoke(build_app(), args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["status"] == "ok" and out["source"] == "bitstar"
    assert out["cost"] == 12.0 and out["length"] == 12.0
    # Timed after an untimed warm-up on the same problem.
    assert out["warm_up_ms"] > 0 and 0 < out["first_solution_ms"] <= out["elapsed_ms"]
    assert out["path"][0] == [2.0, 0.0] and out["path"][-1] == [14.0, 0.0]
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert (tmp_path / "runs" / "latest" / "plan.json").is_file()


def test_plan_out_is_the_run_directory(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    npz, csv = _setup(tmp_path)
    args = ["plan", str(npz), "--path", str(csv), "--start", "2,0,0", "--json", "--out", "plans/one"]
    monkeypatch.setattr(sys, "argv", ["pivot", *args])  # the command line command.txt records
    res = CliRunner().invoke(build_app(), args)
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    run = tmp_path / "plans" / "one"
    assert out["run_dir"] == "plans/one" and not (tmp_path / "runs").exists()
    saved = json.loads((run / "plan.json").read_text())
    assert saved["status"] == "ok" and saved["cost"] == out["cost"] == 12.0
    assert (run / "config.yaml").is_file()
    assert (run / "command.txt").read_text() == shlex.join(["pivot", *args]) + "\n"
    (tmp_path / "f.txt").write_text("")
    bad = CliRunner().invoke(build_app(), [*args[:-1], "f.txt"])
    assert bad.exit_code == 2 and "names the run directory" in bad.stdout


def test_plan_no_path_lists_blocking_cells(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    npz, csv = _setup(tmp_path, wall=True)
    res = CliRunner().invoke(
        build_app(), ["plan", str(npz), "--path", str(csv), "--start", "2,0,0", "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["status"] == "no_path"
    cells = np.array(out["blocking_cells"])
    assert len(cells) == 2 * 25
    assert out["path"] == []


def test_plan_bad_input_exit_2(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    npz, csv = _setup(tmp_path)
    app = build_app()
    far = CliRunner().invoke(app, ["plan", str(npz), "--path", str(csv), "--start", "2,4,0", "--json"])
    assert far.exit_code == 2
    assert "PlanningError" in far.stdout
    bad_budget = CliRunner().invoke(
        app, ["plan", str(npz), "--path", str(csv), "--start", "2,0,0", "--budget-ms", "0", "--json"]
    )
    assert bad_budget.exit_code == 2
    missing = CliRunner().invoke(
        app, ["plan", str(tmp_path / "nope.npz"), "--path", str(csv), "--start", "2,0,0"]
    )
    assert missing.exit_code == 2
    bad_start = CliRunner().invoke(app, ["plan", str(npz), "--path", str(csv), "--start", "2,0"])
    assert bad_start.exit_code == 2
