"""The results page generated from run directories (pivot report) and run provenance."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app
from pivot_nav.io import provenance, write_provenance
from pivot_nav.io.report import ReportError, read_run, write_report

TABLE = (
    "| Route | m | Method | Autonomy % |\n|---|---|---|---|\n"
    "| Grass | 221 | Geometry / PIVOT | 1.5 / 100.0 |\n\nVLM: simulated; world seeds 0\n"
)


def _png(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path)
    plt.close(fig)


def _sim_run(root: Path, name: str = "20261224-sim") -> Path:
    run = root / name
    run.mkdir(parents=True)
    (run / "table.md").write_text(TABLE, encoding="utf-8")
    (run / "command.txt").write_text("pivot sim --seeds 0 --segment grass\n", encoding="utf-8")
    write_provenance(run, "pivot sim --seeds 0 --segment grass")
    _png(run / "route_map.png")
    return run


def _study_run(root: Path) -> Path:
    run = root / "20261224-study"
    run.mkdir(parents=True)
    (run / "study.csv").write_text(
        "semantic.caution_max_tau,method,fp,collisions\n0.65,pivot,0.2,0\n0.85,pivot,0,0.1\n",
        encoding="utf-8",
    )
    (run / "title.txt").write_text("Threshold sweep\n", encoding="utf-8")
    (run / "notes.md").write_text(
        "The no-go threshold trades false stops against misses.\n", encoding="utf-8"
    )
    return run


def test_page_holds_each_runs_table_command_commit_figures_and_notes(tmp_path: Path) -> None:
    sim, study = _sim_run(tmp_path / "runs"), _study_run(tmp_path / "runs")
    page = write_report([sim, study], tmp_path / "docs", command="pivot report ... --out docs")
    text = page.read_text(encoding="utf-8")
    assert page == tmp_path / "docs" / "results.md"
    assert TABLE.rstrip("\n") in text  # the run's table, verbatim
    assert "`pivot sim --seeds 0 --segment grass`" in text
    assert "## 20261224-sim" in text and "## Threshold sweep" in text
    assert "| semantic.caution_max_tau | method | fp | collisions |" in text
    assert "| 0.85 | pivot | 0 | 0.1 |" in text
    assert "The no-go threshold trades false stops against misses." in text
    fig = tmp_path / "docs" / "results" / "20261224-sim" / "route_map.png"
    assert fig.is_file() and fig.stat().st_size == (sim / "route_map.png").stat().st_size
    assert "](results/20261224-sim/route_map.png)" in text
    assert text.index("## 20261224-sim") < text.index("## Threshold sweep")  # the order given
    # Generated again from the same runs, the page is the same.
    again = write_report([sim, study], tmp_path / "docs2", command="pivot report ... --out docs")
    assert again.read_text(encoding="utf-8") == text


def test_provenance_names_the_commit_of_a_git_checkout(tmp_path: Path) -> None:
    import pivot_nav

    src = Path(pivot_nav.__file__).resolve().parent
    head = subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True)
    prov = provenance("pivot demo")
    assert prov["command"] == "pivot demo" and prov["python"].count(".") == 2
    if head.returncode == 0:
        assert prov["commit"] == head.stdout.strip()
        assert isinstance(prov["dirty"], bool)
    else:
        assert prov["commit"] is None
    sec = read_run(_sim_run(tmp_path))
    assert sec.provenance["command"] == "pivot sim --seeds 0 --segment grass"
    assert sec.kind == "sim" and [f.name for f in sec.figures] == ["route_map.png"]


def test_provenance_names_the_cpu_the_kernels_were_compiled_for(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Runs are deterministic per CPU (numba compiles for the host), so a run says which."""
    import llvmlite.binding as llvm
    import numba
    import numpy as np

    monkeypatch.delenv("NUMBA_CPU_NAME", raising=False)
    prov = provenance("pivot demo")
    assert prov["cpu"] == llvm.get_host_cpu_name() and prov["cpu"]
    assert (prov["numpy"], prov["numba"]) == (np.__version__, numba.__version__)
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")  # numba's own override: compiled for that
    assert provenance()["cpu"] == "generic"
    run = _sim_run(tmp_path)
    write_provenance(run, "pivot sim --seeds 0 --segment grass")
    page = write_report([run], tmp_path / "docs", command="pivot report").read_text(encoding="utf-8")
    assert "CPU `generic`" in page


def test_bad_run_directories_are_named(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match="does not exist"):
        read_run(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReportError, match=r"table\.md .*study\.csv"):
        read_run(tmp_path / "empty")
    with pytest.raises(ReportError, match="at least one"):
        write_report([], tmp_path / "out")


def test_cli_writes_the_page_and_exits_2_on_a_bad_run(tmp_path: Path) -> None:
    runner = CliRunner()
    app = build_app()
    sim = _sim_run(tmp_path / "runs")
    res = runner.invoke(app, ["report", str(sim), "--out", str(tmp_path / "docs"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert Path(out["page"]).read_text(encoding="utf-8").startswith("# Results\n\nGenerated by `pivot")
    bad = runner.invoke(app, ["report", str(tmp_path / "missing"), "--out", str(tmp_path / "d"), "--json"])
    assert bad.exit_code == 2
    assert json.loads(bad.output)["error"]["type"] == "ReportError"
