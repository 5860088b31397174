"""``pivot sim``: closed-loop trials of geometry-only vs PIVOT over the simulated route.

``pivot sim`` is ``pivot study`` with no axes: both build a study (:mod:`pivot_nav.sim.study`),
run it here, on a local Dask cluster (``--workers N``) or on an existing one (``--scheduler``),
and write its run directory (:mod:`pivot_nav.sim.report`). ``--seeds`` builds one world per seed
(``--trials`` repeats on each) and reports mean +- std over every run. The run directory gets
``results.json``, ``table.md``, ``runs.csv`` (every run), ``route_map.png`` (the first world),
``trials.json``, one ROS 2 bag per trial under ``bags/``, one file per finished run under
``runs/`` and the config used; each names the VLM that answered. An interrupted run finishes
with ``--resume RUN_DIR``. Closed-loop speed settings (LiDAR columns, planner budget, costmap
size, recording rates) come from the ``fast`` profile (``--profile none`` for the plain
defaults); ``--config`` and ``--set`` win. The profile also has the simulated VLM answer
(``semantic.assessor: sim``); ``--assessor`` names another.
"""

from __future__ import annotations

import json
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
from pivot_nav.cli.options import (
    AssessorOption,
    ConfigOption,
    FaultOption,
    JsonOption,
    MethodChoice,
    MethodOption,
    OutOption,
    SchedulerOption,
    SeedOption,
    SeedsOption,
    SegmentChoice,
    SegmentOption,
    SetOption,
    WorkersOption,
    examples,
    resolve_seed,
)

__all__ = [
    "DEFAULT_PROFILE",
    "ProfileOption",
    "ResumeOption",
    "register",
    "run_study_command",
    "sim",
    "worlds",
]

#: The profile the simulator's commands run with unless ``--profile`` names another (see
#: ``pivot_nav/config/profiles/fast.yaml``: settings for speed; the footprint margin the closed
#: loop needs is the planner's own default).
DEFAULT_PROFILE = "fast"

#: The study's plan in its run directory: what ``--resume`` runs again.
PLAN_FILE = "plan.json"


def load_plan(run_dir: str | Path) -> tuple[Any, Any]:
    """The base config and the study spec of a `pivot sim` or `pivot study` run directory.

    Raises:
        StudyError: no readable ``plan.json`` of such a run in ``run_dir``.
    """
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.runs import StudyError
    from pivot_nav.sim.study import StudySpec

    plan_path = Path(run_dir) / PLAN_FILE
    try:
        plan = json.loads(plan_path.read_text(encoding="utf-8"))
        return PivotConfig.model_validate(plan["config"]), StudySpec.from_dict(plan["spec"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise StudyError(
            f"{plan_path} is not the plan of a `pivot sim` or `pivot study` run directory ({exc})"
        ) from None


ProfileOption = Annotated[
    str,
    typer.Option(
        "--profile",
        help="Shipped config profile under --config and --set: fast (for speed, the simulated VLM) or none.",
    ),
]
ResumeOption = Annotated[
    Path | None,
    typer.Option(
        "--resume",
        help=(
            "Finish the interrupted run in this run directory: only its missing runs run. Its "
            "plan and config are read from there; only --workers, --scheduler and --json apply."
        ),
    ),
]
_EPILOG = examples(
    "pivot sim --segment building --seeds 0-3 --workers 2 --no-bags   # four worlds, two processes",
    "pivot sim --seeds 0-9 --scheduler tcp://10.0.0.5:8786 --no-bags  # ten worlds on a Dask cluster",
    "pivot sim --resume runs/20270101-120000-sim --workers 2          # finish an interrupted run",
)


def worlds(seed: int | None, seeds: str | None, config_seed: int) -> list[int]:
    """The world seeds of ``--seed`` / ``--seeds`` (default: the config's ``sim.seed``).

    Raises:
        StudyError: both given, or not a seed list.
    """
    from pivot_nav.sim.runs import StudyError
    from pivot_nav.sim.study import parse_seeds

    if seed is not None and seeds is not None:
        raise StudyError("give --seed (one world) or --seeds (several), not both")
    return parse_seeds(seeds) if seeds is not None else [resolve_seed(seed, config_seed)]


def run_study_command(
    *,
    name: str,
    spec: Any,
    workers: int,
    scheduler: str | None,
    out: Path | None,
    resume: Path | None,
    json_out: bool,
    config: Path | None,
    overrides: list[str] | None,
    profile: str = DEFAULT_PROFILE,
    title: str | None = None,
) -> dict[str, Any]:
    """The one body of ``pivot sim``, ``pivot study`` and ``pivot demo``: run, write, print.

    ``spec`` is a :class:`~pivot_nav.sim.study.StudySpec`, or a callable of the loaded config
    that returns one (so that its seeds may default to the config's); ``title`` the table's
    caption (``{seed}``: the first world seed). Returns what ``--json`` prints:
    ``results.json`` without axes, ``study.json`` with them.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from pivot_nav.io.rundir import RunDir
    from pivot_nav.sim.report import write_outputs
    from pivot_nav.sim.runs import RunStore, StudyError, check_workers
    from pivot_nav.sim.study import run_study

    with exit_on_error(json_out, code=EXIT_BAD_INPUT):
        if resume is not None:
            if config is not None or overrides:
                raise StudyError("--resume runs the plan and config of RUN_DIR: give no --config or --set")
            cfg, spec = load_plan(resume)
            run = RunDir(Path(resume))
        else:
            check_workers(workers, scheduler)
            cfg = load_cli_config(config, overrides, profile=profile)
            spec = spec(cfg) if callable(spec) else spec
            spec.check(cfg)
            run = make_run(cfg, name, out)
            plan = {"command": name, "spec": spec.to_dict(), "config": cfg.model_dump(mode="json")}
            run.write_json(PLAN_FILE, plan)
    progress = Progress(
        TextColumn(f"[bold]{name}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("runs"),
        TimeElapsedColumn(),
        console=err_console,
        disable=json_out,
    )
    task = progress.add_task(name, total=None)

    def on_progress(done: float, total: int) -> None:
        progress.update(task, completed=done, total=total)

    store = RunStore(run.path / "runs", cfg)
    try:
        with progress, exit_on_error(json_out, code=EXIT_BAD_INPUT):
            res = run_study(
                cfg, spec, workers=workers, scheduler=scheduler, progress=on_progress, store=store,
                bag_dir=run.path / "bags",
            )  # fmt: skip
    except KeyboardInterrupt:
        err_console.print(
            f"interrupted: the finished runs are in {store.root}; finish with "
            f"`pivot {name if name != 'demo' else 'sim'} --resume {run.path}`"
        )
        raise typer.Exit(130) from None
    with exit_on_error(json_out, code=EXIT_FAILED):
        paths = write_outputs(run.path, res)
    doc: dict[str, Any] = json.loads(paths["results" if not res.keys else "json"].read_text(encoding="utf-8"))
    if json_out:
        print_json(doc)
        return doc
    for rec in res.failed:
        err_console.print(f"[red]run {rec.job.label()} failed:[/] {rec.error}")
    counts = (
        f"runs: {res.count('ran')} ran, {res.count('file')} resumed from {store.root.name}/, "
        f"{res.count('same')} reused, {len(res.failed)} failed"
    )
    if not res.keys:
        _print_sim(res, doc, paths, title, counts, run.path)
    else:
        _print_study(res, paths, counts, run.path, workers, scheduler)
    return doc


def _print_sim(
    res: Any, doc: dict[str, Any], paths: dict[str, Path], title: str | None, counts: str, run: Path
) -> None:
    from pivot_nav.sim.evaluation import format_table_rich
    from pivot_nav.sim.report import format_compute

    seeds = res.seeds
    where = f"seed {seeds[0]}" if len(seeds) == 1 else f"{len(seeds)} worlds (seeds {seeds[0]}-{seeds[-1]})"
    caption = f"{res.spec.segment} route, {res.trials} trial(s) per method and world, {where}"
    caption = title.format(seed=seeds[0]) if title else caption
    console.print(format_table_rich(doc, title=f"{caption} — VLM: {res.vlm}"))
    console.print(
        f"VLM queries: {doc['vlm_queries']}   wall time: {res.wall_s:.1f} s   run directory: {run}   "
        f"map: {paths['map'].name}   runs: {paths['runs'].name}"
    )
    console.print(counts)
    for line in format_compute(doc.get("compute", {})):
        console.print(line)


def _print_study(
    res: Any, paths: dict[str, Path], counts: str, run: Path, workers: int, scheduler: str | None
) -> None:
    where = scheduler if scheduler is not None else f"{workers} worker(s)"
    console.print(
        f"study: {len(res.points)} grid point(s) x {len(res.seeds)} world(s) x {res.trials} trial(s), "
        f"methods {', '.join(res.methods)} — VLM: {res.vlm}; wall time {res.wall_s:.1f} s on {where}"
    )
    console.print(f"{counts} (reused: every VLM rate decision of the run comes out the same there)")
    console.print(
        f"run directory: {run}   csv: {paths['csv'].name}   figures: {paths['figure'].name}, "
        f"{paths['tradeoff'].name}"
    )


def sim(
    method: MethodOption = MethodChoice.BOTH,
    trials: Annotated[
        int | None, typer.Option(min=1, help="Trials per method and world (default 5, or 1 with --seeds).")
    ] = None,
    seed: SeedOption = None,
    seeds: SeedsOption = None,
    assessor: AssessorOption = None,
    segment: SegmentOption = SegmentChoice.ALL,
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    fault: FaultOption = None,
    out: OutOption = None,
    resume: ResumeOption = None,
    no_bags: Annotated[bool, typer.Option("--no-bags", help="Do not write a bag per trial.")] = False,
    json_out: JsonOption = False,
    config: ConfigOption = None,
    overrides: SetOption = None,
    profile: ProfileOption = DEFAULT_PROFILE,
) -> None:
    """Run closed-loop trials of geometry-only vs PIVOT; print the paper's table."""
    from pivot_nav.sim.study import StudySpec

    def spec(cfg: Any) -> StudySpec:
        return StudySpec(
            seeds=tuple(worlds(seed, seeds, cfg.sim.seed)),
            methods=tuple(method.methods()),
            trials=trials if trials is not None else (5 if seeds is None else 1),
            segment=str(segment),
            assessor=cfg.semantic.assessor if assessor is None else str(assessor),
            fault=fault,
            bags=not no_bags,
        )

    run_study_command(
        name="sim", spec=spec, workers=workers, scheduler=scheduler, out=out, resume=resume,
        json_out=json_out, config=config, overrides=overrides, profile=profile,
    )  # fmt: skip


def register(app: typer.Typer) -> None:
    """Add ``pivot sim``."""
    app.command("sim", epilog=_EPILOG)(sim)
