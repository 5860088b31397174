"""``pivot sim``: closed-loop trials of geometry-only vs PIVOT over the simulated route.

Examples::

    pivot sim --method both --trials 5 --workers 2
    pivot sim --seeds 0-9 --trials 1 --workers 2
    pivot sim --segment grass --seeds 0-2 --trials 1 --workers 1
    pivot sim --segment grass --trials 1 --json
    pivot sim --method pivot --fault vlm-timeout --segment woods
    pivot sim --assessor openai --set semantic.base_url=http://localhost:8000/v1 --segment grass

``--seeds`` builds one world per seed (``--trials`` repeats on each) and reports mean +- std
over every run. The run directory gets ``results.json``, ``table.md``, ``runs.csv`` (every run),
``route_map.png`` (the first world), ``trials.json``, one ROS 2 bag per trial under ``bags/`` and
the config used; each names the VLM that answered. Closed-loop speed settings (LiDAR
columns, planner budget, costmap size, recording rates) come from the ``fast`` profile
(``--profile none`` for the plain defaults); ``--config`` and ``--set`` win.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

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

__all__ = ["DEFAULT_PROFILE", "ProfileOption", "register", "run_sim_command", "sim"]

#: The profile the simulator's commands run with unless ``--profile`` names another (see
#: ``pivot_nav/config/profiles/fast.yaml``: settings for speed; the footprint margin the closed
#: loop needs is the planner's own default).
DEFAULT_PROFILE = "fast"

ProfileOption = Annotated[
    str,
    typer.Option(
        "--profile", help="Shipped config profile under --config and --set: fast (for speed) or none."
    ),
]


def _methods(method: str) -> list[str]:
    if method == "both":
        return ["geometry", "pivot"]
    if method in ("geometry", "pivot"):
        return [method]
    err_console.print(f"[red]error:[/] --method must be geometry, pivot or both, got {method!r}")
    raise typer.Exit(EXIT_BAD_INPUT)


def run_sim_command(
    *,
    name: str,
    method: str,
    trials: int,
    seed: int,
    assessor: str,
    segment: str,
    workers: int,
    fault: str | None,
    out: Path | None,
    json_out: bool,
    config: Path | None,
    overrides: list[str] | None,
    bags: bool = True,
    title: str | None = None,
    seeds: str | None = None,
    profile: str = DEFAULT_PROFILE,
) -> dict[str, Any]:
    """Shared body of ``pivot sim`` and ``pivot demo``: run, print, write; returns results.json."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from pivot_nav.sim.evaluation import format_table_rich
    from pivot_nav.sim.experiment import (
        build_scenario,
        format_compute,
        parse_seeds,
        run_experiment,
        write_outputs,
    )

    methods = _methods(method)
    with exit_on_error(json_out, code=EXIT_BAD_INPUT):
        worlds = parse_seeds(seeds) if seeds is not None else [int(seed)]
    with exit_on_error(json_out):
        cfg = load_cli_config(config, overrides, profile=profile)
    run = make_run(cfg, name, out)
    total = trials * len(methods) * len(worlds)
    with exit_on_error(json_out, code=EXIT_BAD_INPUT):
        from pivot_nav.sim.experiment import _validate

        _validate(methods, trials, segment, workers, fault)
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} m"),
        TimeElapsedColumn(),
        console=err_console,
        disable=json_out,
        transient=False,
    )
    tasks: dict[int, Any] = {}
    labels = [
        f"{m} #{k}" if len(worlds) == 1 else f"seed {w} {m} #{k}"
        for w in worlds
        for k in range(trials)
        for m in methods
    ]

    def on_progress(job: int, p: float, length: float) -> None:
        if job not in tasks:
            tasks[job] = progress.add_task(labels[job] if job < len(labels) else str(job), total=length)
        progress.update(tasks[job], completed=min(p, length))

    with progress, exit_on_error(json_out, code=EXIT_FAILED):
        exp = run_experiment(
            cfg,
            methods=methods,
            trials=trials,
            seeds=worlds,
            segment=segment,
            assessor=assessor,
            fault=fault,
            workers=workers,
            bag_dir=run.path / "bags" if bags else None,
            progress=on_progress,
        )
    if total and len(exp.trials) != total:  # pragma: no cover - defensive
        raise typer.Exit(EXIT_FAILED)
    scenario = build_scenario(seed=worlds[0], segment=segment, cfg_json=cfg.model_dump_json())
    paths = write_outputs(run.path, exp, scenario)
    if json_out:
        print_json(exp.results)
    else:
        where = f"seed {worlds[0]}" if len(worlds) == 1 else f"seeds {seeds} ({len(worlds)} worlds)"
        caption = title or f"{segment} route, {trials} trial(s) per method and world, {where}"
        caption += f" — VLM: {exp.vlm}"
        console.print(format_table_rich(exp.results, title=caption))
        queries = exp.results["vlm_queries"]
        console.print(
            f"VLM queries: {queries}   wall time: {exp.wall_s:.1f} s   "
            f"run directory: {run.path}   map: {paths['map'].name}   runs: {paths['runs'].name}"
        )
        for line in format_compute(exp.results.get("compute", {})):
            console.print(line)
    return exp.results


def sim(
    method: Annotated[str, typer.Option(help="geometry, pivot or both.")] = "both",
    trials: Annotated[
        int | None, typer.Option(help="Trials per method and world (default 5, or 1 with --seeds).")
    ] = None,
    seed: Annotated[int, typer.Option(help="World seed (when --seeds is not given).")] = 0,
    seeds: Annotated[
        str | None,
        typer.Option(help="World seeds, one world each: 0-9, 0,3,5-7; trial k on world s: env seed s+1000k."),
    ] = None,
    assessor: Annotated[str, typer.Option(help="PIVOT's assessor: sim, openai or replay.")] = "sim",
    segment: Annotated[str, typer.Option(help="all, building, grass, woods or parking-lot.")] = "all",
    workers: Annotated[int, typer.Option(help="Parallel worker processes.")] = 1,
    fault: Annotated[
        str | None, typer.Option(help="Inject an assessor fault: vlm-timeout or vlm-garbage.")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Run directory (default runs/<timestamp>-sim).")] = None,
    no_bags: Annotated[bool, typer.Option("--no-bags", help="Do not write a bag per trial.")] = False,
    json_out: Annotated[bool, typer.Option("--json", help="Print results.json on stdout.")] = False,
    config: Annotated[Path | None, typer.Option("--config", help="YAML config file.")] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override section.field=value (repeatable).")
    ] = None,
    profile: ProfileOption = DEFAULT_PROFILE,
) -> None:
    """Run closed-loop trials of geometry-only vs PIVOT; print the paper's table."""
    run_sim_command(
        name="sim",
        method=method,
        trials=trials if trials is not None else (5 if seeds is None else 1),
        seed=seed,
        assessor=assessor,
        segment=segment,
        workers=workers,
        fault=fault,
        out=out,
        json_out=json_out,
        config=config,
        overrides=overrides,
        profile=profile,
        bags=not no_bags,
        seeds=seeds,
    )


def register(app: typer.Typer) -> None:
    """Add ``pivot sim``."""
    app.command("sim")(sim)
