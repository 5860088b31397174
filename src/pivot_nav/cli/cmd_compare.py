"""``pivot compare``: the results of several ``pivot sim`` runs side by side, one table.

Each run directory's ``results.json`` is read and labelled by the operator's hand-back rule in
its ``config.yaml`` (``sim.operator.hand_back``; ``--label`` names them otherwise). The table has
one row per segment, method and run: autonomy, interventions (TP/FP), collisions, queries about
a region holding a stopper with no LiDAR return on it (``hidden_stopper_queries``), time. The
table is written as ``table.md`` into the run directory (``--out``), with the command and its
provenance, so ``pivot report`` puts it on the results page like any run.

With ``--seeds`` each run's results are computed again from its finished runs (``runs/`` and
``plan.json`` of its directory) over those world seeds only, so that runs over different sets
of worlds are compared on the worlds they share; nothing is run.
"""

from __future__ import annotations

import json
from dataclasses import replace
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


def _results_over(run_dir: Path, seeds: list[int]) -> dict[str, Any]:
    """``results.json`` of ``run_dir`` computed again from its finished runs of ``seeds`` only."""
    from pivot_nav.cli.cmd_sim import load_plan
    from pivot_nav.sim.evaluation import EvaluationError
    from pivot_nav.sim.runs import RunStore
    from pivot_nav.sim.study import StudyResult, plan_jobs, vlm_label

    cfg, spec = load_plan(run_dir)
    if spec.keys:
        raise EvaluationError(
            f"{run_dir} is a study over {', '.join(spec.keys)}; --seeds takes `pivot sim` runs"
        )
    missing = [s for s in seeds if s not in spec.seeds]
    if missing:
        raise EvaluationError(f"{run_dir} ran world seeds {list(spec.seeds)}; it has no run of {missing}")
    spec = replace(spec, seeds=tuple(seeds))
    points, jobs, owners = plan_jobs(spec)
    store = RunStore(Path(run_dir) / "runs", cfg)
    records = []
    for job in jobs:
        rec = store.load(job)
        if rec is None:
            raise EvaluationError(
                f"{run_dir} has no finished run {job.label()} under its plan's config; "
                f"finish it with `pivot sim --resume {run_dir}`"
            )
        records.append(rec)
    res = StudyResult(
        spec=spec, points=points, records=records, owners=owners,
        vlm=vlm_label(cfg, spec.assessor, spec.methods), cfg=cfg,
    )  # fmt: skip
    return res.results()


def compare(
    runs: Annotated[list[Path], typer.Argument(help="Run directories of `pivot sim` (results.json inside).")],
    label: Annotated[
        list[str] | None,
        typer.Option(help="Label of each run, in order (default: its sim.operator.hand_back)."),
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            metavar="<str>",
            help="Only these world seeds of each run (e.g. 100-109), from its finished runs.",
        ),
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
        if seeds is not None:
            from pivot_nav.sim.study import parse_seeds

            chosen = parse_seeds(seeds)
            read = [(lab, _results_over(r, chosen)) for (lab, _), r in zip(read, runs, strict=True)]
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
    "pivot compare runs/sim-0-19 runs/sim-0-9-off --seeds 0-9 --label on --label off --out runs/cmp",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot compare`` to the app."""
    app.command("compare", epilog=EXAMPLES)(compare)
