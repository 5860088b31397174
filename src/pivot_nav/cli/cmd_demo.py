"""``pivot demo``: one trial of geometry-only and of PIVOT over the whole simulated route.

The simulated VLM answers (labelled "sim-vlm (simulated)"); the two trials run side by side on
two worker processes. Prints the paper-style table and writes the route map. Examples::

    pivot demo
    pivot demo --workers 1 --out demo/
    pivot demo --segment grass --json
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pivot_nav.cli.cmd_sim import DEFAULT_PROFILE, ProfileOption, run_sim_command

__all__ = ["demo", "register"]


def demo(
    seed: Annotated[int, typer.Option(help="Route and environment seed.")] = 0,
    segment: Annotated[str, typer.Option(help="all, building, grass, woods or parking-lot.")] = "all",
    workers: Annotated[int, typer.Option(help="Parallel worker processes (one per method).")] = 2,
    out: Annotated[Path | None, typer.Option(help="Run directory (default runs/<timestamp>-demo).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print results.json on stdout.")] = False,
    config: Annotated[Path | None, typer.Option("--config", help="YAML config file.")] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override section.field=value (repeatable).")
    ] = None,
    profile: ProfileOption = DEFAULT_PROFILE,
) -> None:
    """Geometry-only vs PIVOT on the simulated 1277 m route: table, map, bags."""
    run_sim_command(
        name="demo",
        method="both",
        trials=1,
        seed=seed,
        assessor="sim",
        segment=segment,
        workers=workers,
        fault=None,
        out=out,
        json_out=json_out,
        config=config,
        overrides=overrides,
        profile=profile,
        bags=True,
        title=f"PIVOT demo: {segment} route, seed {seed}, one trial per method",
    )


def register(app: typer.Typer) -> None:
    """Add ``pivot demo``."""
    app.command("demo")(demo)
