"""``pivot compare``: two hand-back rules' runs side by side, from their run directories."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app
from pivot_nav.config import PivotConfig, save_config
from pivot_nav.sim.evaluation import Track, results_document, trial_metrics


def _run_dir(path, hand_back: str, *, hidden: int, collisions: list[float]):
    cfg = PivotConfig()
    cfg.sim.operator.hand_back = hand_back  # type: ignore[assignment]
    path.mkdir()
    save_config(cfg, path / "config.yaml")
    t = np.linspace(0.0, 100.0, 11)
    track = Track(
        t_s=t, p_m=np.linspace(0.0, 50.0, 11), manual=np.zeros(11, bool),
        held=np.zeros(11, bool), caution=np.zeros(11, bool),
    )  # fmt: skip
    trials = [
        trial_metrics(
            track,
            [("grass", 0.0, 50.0)],
            [],
            method="pivot",
            seed=0,
            collisions=collisions,
            vlm_queries=4,
            query_p_m=[5.0, 10, 20, 30],
            hidden_p_m=[10.0] * hidden,
        )
    ]
    (path / "results.json").write_text(json.dumps(results_document(trials, wall_s=1.0)), encoding="utf-8")


def test_compare_puts_both_hand_back_rules_side_by_side(tmp_path) -> None:
    _run_dir(tmp_path / "a", "navigator", hidden=2, collisions=[])
    _run_dir(tmp_path / "b", "planner", hidden=3, collisions=[25.0])
    res = CliRunner().invoke(
        build_app(), ["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "cmp")]
    )
    out = tmp_path / "cmp" / "table.md"
    assert (tmp_path / "cmp" / "provenance.json").is_file()
    assert res.exit_code == 0, res.output
    rows = [r for r in out.read_text().splitlines() if r.startswith("| ") and "PIVOT" in r]
    # grass and complete, each under both rules, labelled from each run's config.yaml
    assert len(rows) == 4
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert [c[2] for c in cells] == ["navigator", "planner", "navigator", "planner"]
    assert [(c[5], c[6]) for c in cells[:2]] == [("0", "2"), ("1", "3")]  # collisions, hidden-stopper queries
    assert "Hidden-stopper queries" in out.read_text()


def test_compare_names_a_directory_without_results(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(build_app(), ["compare", str(tmp_path / "empty"), "--json"])
    assert res.exit_code == 2
    assert "no results.json" in json.loads(res.output)["error"]["message"]


@pytest.mark.closed_loop
def test_seeds_compare_runs_over_the_worlds_they_share(tmp_path) -> None:
    app = build_app()
    base = ["sim", "--segment", "building", "--method", "geometry", "--no-bags"]
    base += ["--set", "sim.trial.max_time_s=40"]
    for name, seeds in (("both", "0-1"), ("one", "1")):
        res = CliRunner().invoke(app, [*base, "--seeds", seeds, "--out", str(tmp_path / name)])
        assert res.exit_code == 0, res.output
    # World 1 out of the two-world run is the one-world run, row for row.
    sub = CliRunner().invoke(
        app, ["compare", str(tmp_path / "both"), "--seeds", "1", "--out", str(tmp_path / "sub")]
    )
    assert sub.exit_code == 0, sub.output
    alone = CliRunner().invoke(app, ["compare", str(tmp_path / "one"), "--out", str(tmp_path / "alone")])
    assert alone.exit_code == 0, alone.output
    table = (tmp_path / "sub" / "table.md").read_text()
    assert table == (tmp_path / "alone" / "table.md").read_text()
    assert "Building Segment" in table
    # A seed the run does not hold, and a directory without a plan, are named.
    bad = CliRunner().invoke(app, ["compare", str(tmp_path / "one"), "--seeds", "0", "--json"])
    assert bad.exit_code == 2 and "has no run of [0]" in json.loads(bad.output)["error"]["message"]
    (tmp_path / "one" / "plan.json").unlink()
    res = CliRunner().invoke(app, ["compare", str(tmp_path / "one"), "--seeds", "1", "--json"])
    assert res.exit_code == 2 and "plan.json" in json.loads(res.output)["error"]["message"]
