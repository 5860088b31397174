"""``pivot compare``: the results of several ``pivot sim`` runs side by side, one table.

Each run directory's ``results.json`` is read and labelled by the operator's hand-back rule in
its ``config.yaml`` (``sim.operator.hand_back``; ``--label`` names them otherwise). The table has
one row per segment, method and run: autonomy, interventions (TP/FP), collisions, queries about
a region holding a stopper with no LiDAR return on it (``hidden_stopper_queries``), time. The
table is written as ``table.md`` into the run directory (``--out``), with the command and its
provenance, so ``pivot report`` puts it on the results page like any run.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from pivot_nav.cli.common import console, exit_on_error, print_json
from pivot_nav.cli.options import JsonOption, OutOption, examples

__all__ = ["compare", "register"]


def _read_run(run_dir: Path) -> tuple[str, dict[str, Any]]:
    from pivot_nav.config import load_config
    from pivot_nav.sim.evaluation import EvaluationError

    res_path = Path(run_dir) / "results.json"
    if not res_path.is_file():
        raise EvaluationError(f"{run_dir} has no results.json; give the run directories of `pivot sim`")
    try:
        results = json.loads(res_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise EvaluationError(f"{res_path} is not JSON: {exc}") from None
    if not isinstance(results, dict) or "segments" not in results:
        raise EvaluationError(f"{res_path} is not the results.json of `pivot sim` (no 'segments')")
    cfg_path = Path(run_dir) / "config.yaml"
    label = load_config(cfg_path, []).sim.operator.hand_back if cfg_path.is_file() else Path(run_dir).name
    return str(label), results


def compare(
    runs: Annotated[list[Path], typer.Argument(help="Run directories of `pivot sim` (results.json inside).")],
    label: Annotated[
        list[str] | None,
        typer.Option(help="Label of each run, in order (default: its sim.operator.hand_back)."),
    ] = None,
    out: OutOption = None,
    json_out: JsonOption = False,
) -> None:
    """Several runs' results side by side (e.g. the two operator hand-back rules).

    The run directory (--out) gets table.md, which `pivot report` puts on the results page.
    """
    from pivot_nav.sim.evaluation import EvaluationError, format_handback_table

    with exit_on_error(json_out):
        read = [_read_run(r) for r in runs]
        if label:
            if len(label) != len(read):
                raise EvaluationError(
                    f"{len(label)} --label for {len(read)} run directories; give one per run"
                )
            read = [(lab, res) for lab, (_, res) in zip(label, read, strict=True)]
        table = format_handback_table(read)
        run = _run_dir(out)
        (run / "table.md").write_text(table, encoding="utf-8")
    if json_out:
        print_json(
            {
                "runs": [{"label": lab, "dir": str(d)} for (lab, _), d in zip(read, runs, strict=True)],
                "table": table,
                "out": str(run),
            }
        )
    else:
        console.print(table, markup=False, highlight=False)


def _run_dir(out: Path | None) -> Path:
    """The run directory (created, with command.txt and provenance.json)."""
    import shlex
    import sys

    from pivot_nav.io.rundir import RunDir, write_provenance
    from pivot_nav.sim.evaluation import EvaluationError

    command = " ".join(shlex.quote(a) for a in ["pivot", *sys.argv[1:]])
    if out is None:
        return RunDir.create("runs", name="compare", command=command).path
    if out.exists() and not out.is_dir():
        raise EvaluationError(f"--out {out} is a file; --out names the run directory")
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(command + "\n", encoding="utf-8")
    write_provenance(out, command)
    return out


EXAMPLES = examples(
    "pivot compare runs/sim-navigator runs/sim-planner --out runs/handback   # then: pivot report ...",
    "pivot compare runs/A runs/B --label before --label after --json",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot compare`` to the app."""
    app.command("compare", epilog=EXAMPLES)(compare)
