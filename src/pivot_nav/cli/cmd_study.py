"""``pivot study``: a sensitivity study of the closed loop over a grid of configuration values.

Examples::

    pivot study --vary sim.vlm.stopper_miss_rate=0,0.05,0.1,0.2 --vary sim.vlm.latency_s=2,4,8 --seeds 0-4
    pivot study --vary sim.vlm.false_stop_rate=0,0.1 --segment woods --seeds 0-2 --workers 2
    pivot study --vary semantic.caution_max_tau=0.55,0.65,0.75,0.85 --method pivot --seeds 0-9

Every grid point runs each method on each world seed (``--trials`` times); the run directory gets
``study.csv`` (mean and std per grid point, method and segment), ``runs.csv`` (every run),
``study.json``, ``study.png`` (autonomy, interventions TP/FP, collisions and time against each
varied parameter, one line per method), ``tradeoff.png`` (false stops per run against missed
stoppers and collisions per run, one point per value: the trade-off a no-go threshold chooses;
a missed stopper is a query about a stopper answered clear or caution) and the config used.
A PIVOT run is reused for a grid point whose simulated-VLM rates would take every one of its
answers the same way (the same deterministic run; ``runs.csv`` column ``same_as``); ``--no-reuse``
runs every point. Closed-loop speed settings default to the ``fast`` profile (``--profile``);
``--config`` and ``--set`` win.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer

from pivot_nav.cli.cmd_sim import DEFAULT_PROFILE, ProfileOption
from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    console,
    err_console,
    exit_on_error,
    load_cli_config,
    make_run,
    print_json,
)

__all__ = ["register", "study"]


def study(
    vary: Annotated[
        list[str], typer.Option("--vary", help="An axis of the grid: section.field=v1,v2,... (repeatable).")
    ],
    seeds: Annotated[str, typer.Option(help="World seeds, one world each: 0-4, 0,3,5-7.")] = "0-4",
    trials: Annotated[int, typer.Option(help="Trials per method, world and grid point.")] = 1,
    method: Annotated[str, typer.Option(help="geometry, pivot or both.")] = "both",
    segment: Annotated[str, typer.Option(help="all, building, grass, woods or parking-lot.")] = "all",
    workers: Annotated[
        int | None, typer.Option(help="Parallel worker processes (default: the available cores).")
    ] = None,
    reuse: Annotated[
        bool,
        typer.Option(
            help=(
                "Reuse a run for a grid point whose VLM rates would decide every answer of it the "
                "same way (it is the same run); --no-reuse runs every point."
            )
        ),
    ] = True,
    out: Annotated[Path | None, typer.Option(help="Run directory (default runs/<timestamp>-study).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print study.json on stdout.")] = False,
    config: Annotated[Path | None, typer.Option("--config", help="YAML config file.")] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override section.field=value (repeatable).")
    ] = None,
    profile: ProfileOption = DEFAULT_PROFILE,
) -> None:
    """Run the closed loop over a grid of settings; write a CSV and a figure."""
    import json

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from pivot_nav.sim.experiment import parse_seeds
    from pivot_nav.sim.study import parse_vary, run_study, write_study

    if method not in ("geometry", "pivot", "both"):
        err_console.print(f"[red]error:[/] --method must be geometry, pivot or both, got {method!r}")
        raise typer.Exit(EXIT_BAD_INPUT)
    methods = ["geometry", "pivot"] if method == "both" else [method]
    with exit_on_error(json_out):
        cfg = load_cli_config(config, overrides, profile=profile)
        axes = parse_vary(vary)
        worlds = parse_seeds(seeds)
    n_workers = workers if workers is not None else max(1, len(os.sched_getaffinity(0)))
    run = make_run(cfg, "study", out)
    progress = Progress(
        TextColumn("[bold]study"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeElapsedColumn(),
        console=err_console,
        disable=json_out,
    )
    task = progress.add_task("study", total=None)

    def on_progress(done: int, total: int) -> None:
        progress.update(task, completed=done, total=total)

    with progress:
        with exit_on_error(json_out, code=EXIT_BAD_INPUT):
            from pivot_nav.config import apply_overrides
            from pivot_nav.sim.experiment import _validate

            _validate(methods, trials, segment, n_workers, None)
            for key, values in axes:  # every value must be a valid setting before anything runs
                for v in values:
                    apply_overrides(cfg, [f"{key}={json.dumps(v)}"])
        with exit_on_error(json_out, code=EXIT_FAILED):
            res = run_study(
                cfg,
                axes,
                seeds=worlds,
                methods=methods,
                trials=trials,
                segment=segment,
                workers=n_workers,
                progress=on_progress,
                reuse=reuse,
            )
    paths = write_study(run.path, res)
    if json_out:
        print_json(json.loads(paths["json"].read_text(encoding="utf-8")))
        return
    points = len(res.points)
    console.print(
        f"study: {points} grid point(s) x {len(worlds)} world(s) x {trials} trial(s), methods "
        f"{', '.join(methods)} — VLM: {res.vlm}; wall time {res.wall_s:.1f} s on {n_workers} worker(s)"
    )
    console.print(
        f"runs: {res.computed} ran, {res.reused} reused (the same run: every VLM rate decision of it "
        "comes out the same at that grid point)"
    )
    console.print(
        f"run directory: {run.path}   csv: {paths['csv'].name}   figures: {paths['figure'].name}, "
        f"{paths['tradeoff'].name}"
    )


def register(app: typer.Typer) -> None:
    """Add ``pivot study``."""
    app.command("study")(study)
