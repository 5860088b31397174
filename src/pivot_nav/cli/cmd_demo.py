"""``pivot demo``: one trial of geometry-only and of PIVOT over the whole simulated route.

The simulated VLM answers (labelled "sim-vlm (simulated)"); the two trials run one after the
other here, or side by side on a local Dask cluster with ``--workers 2`` (``make demo``). Prints
the paper-style table and writes the route map and a bag per trial; it is ``pivot sim`` with one
trial per method.
"""

from __future__ import annotations

from typing import Any

import typer

from pivot_nav.cli.cmd_sim import DEFAULT_PROFILE, ProfileOption, run_study_command
from pivot_nav.cli.options import (
    ConfigOption,
    JsonOption,
    OutOption,
    SeedOption,
    SegmentChoice,
    SegmentOption,
    SetOption,
    WorkersOption,
    examples,
    resolve_seed,
)

__all__ = ["demo", "register"]

_EPILOG = examples(
    "pivot demo --workers 2              # both trials side by side (make demo)",
    "pivot demo --out demo/              # one after the other, into demo/",
    "pivot demo --segment grass --json",
)


def demo(
    seed: SeedOption = None,
    segment: SegmentOption = SegmentChoice.ALL,
    workers: WorkersOption = 1,
    out: OutOption = None,
    json_out: JsonOption = False,
    config: ConfigOption = None,
    overrides: SetOption = None,
    profile: ProfileOption = DEFAULT_PROFILE,
) -> None:
    """Geometry-only vs PIVOT on the simulated 1277 m route: table, map, bags."""
    from pivot_nav.sim.study import StudySpec

    def spec(cfg: Any) -> StudySpec:
        seeds = (resolve_seed(seed, cfg.sim.seed),)
        return StudySpec(seeds=seeds, trials=1, segment=str(segment), assessor="sim", bags=True)

    run_study_command(
        name="demo", spec=spec, workers=workers, scheduler=None, out=out, resume=None,
        json_out=json_out, config=config, overrides=overrides, profile=profile,
        title=f"PIVOT demo: {segment} route, seed {{seed}}, one trial per method",
    )  # fmt: skip


def register(app: typer.Typer) -> None:
    """Add ``pivot demo``."""
    app.command("demo", epilog=_EPILOG)(demo)
