"""``pivot study``: a sensitivity study of the closed loop over a grid of configuration values.

Every grid point runs each method on each world seed (``--trials`` times), in this process, on a
local Dask cluster (``--workers N``) or on an existing one (``--scheduler tcp://HOST:PORT``); the
run directory gets ``study.csv`` (mean and std per grid point, method and segment), ``runs.csv``
(every run), ``study.json``, ``study.png`` (autonomy, interventions TP/FP, collisions and time
against each varied parameter, one line per method), ``tradeoff.png`` (false stops per run
against missed stoppers and collisions per run, one point per value: the trade-off a no-go
threshold chooses; a missed stopper is a query about a stopper answered clear or caution), one
file per finished run under ``runs/`` and the config used. A PIVOT run is reused for a grid
point whose simulated-VLM rates would take every one of its answers the same way (the same
deterministic run; ``runs.csv`` column ``same_as``); ``--no-reuse`` runs every point. An
interrupted study finishes with ``--resume RUN_DIR``. Closed-loop speed settings default to the
``fast`` profile (``--profile``); ``--config`` and ``--set`` win. ``pivot sim`` is this study
with no axes.
"""

from __future__ import annotations

from typing import Annotated, Any

import typer

from pivot_nav.cli.cmd_sim import DEFAULT_PROFILE, ProfileOption, ResumeOption, run_study_command, worlds
from pivot_nav.cli.common import exit_on_error
from pivot_nav.cli.options import (
    ConfigOption,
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
)

__all__ = ["register", "study"]

_EPILOG = examples(
    "pivot study --vary sim.vlm.stopper_miss_rate=0,0.1,0.2 --segment building --seeds 0-2 --workers 2",
    "pivot study --vary semantic.caution_max_tau=0.55,0.65,0.75,0.85 --seeds 0-9 --scheduler tcp://10.0.0.5:8786",
    "pivot study --resume runs/20270101-120000-study --workers 2   # finish an interrupted study",
)


def study(
    vary: Annotated[
        list[str] | None,
        typer.Option("--vary", help="An axis of the grid: section.field=v1,v2,... (repeatable)."),
    ] = None,
    seed: SeedOption = None,
    seeds: SeedsOption = None,
    trials: Annotated[int, typer.Option(min=1, help="Trials per method, world and grid point.")] = 1,
    method: MethodOption = MethodChoice.BOTH,
    segment: SegmentOption = SegmentChoice.ALL,
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    reuse: Annotated[
        bool,
        typer.Option(
            help=(
                "Reuse a run for a grid point whose VLM rates would decide every answer of it the "
                "same way (it is the same run); --no-reuse runs every point."
            )
        ),
    ] = True,
    out: OutOption = None,
    resume: ResumeOption = None,
    json_out: JsonOption = False,
    config: ConfigOption = None,
    overrides: SetOption = None,
    profile: ProfileOption = DEFAULT_PROFILE,
) -> None:
    """Run the closed loop over a grid of settings; write a CSV and a figure."""
    from pivot_nav.sim.study import StudySpec, parse_vary

    axes: list[tuple[str, list[Any]]] = []
    if resume is None or vary:
        with exit_on_error(json_out):
            axes = parse_vary(vary or [])
            if resume is not None:
                from pivot_nav.sim.runs import StudyError

                raise StudyError("--resume runs the grid of RUN_DIR: give no --vary")

    def spec(cfg: Any) -> StudySpec:
        return StudySpec(
            vary=tuple((k, tuple(v)) for k, v in axes),
            seeds=tuple(worlds(seed, seeds, cfg.sim.seed)),
            methods=tuple(method.methods()),
            trials=trials,
            segment=str(segment),
            assessor=cfg.semantic.assessor,
            reuse=reuse,
        )

    run_study_command(
        name="study", spec=spec, workers=workers, scheduler=scheduler, out=out, resume=resume,
        json_out=json_out, config=config, overrides=overrides, profile=profile,
    )  # fmt: skip


def register(app: typer.Typer) -> None:
    """Add ``pivot study``."""
    app.command("study", epilog=_EPILOG)(study)
