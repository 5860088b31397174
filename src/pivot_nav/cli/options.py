"""The CLI's option layer: every option that more than one command takes, defined once.

Choices are enums (typer lists them in ``--help`` and rejects anything else with the allowed
values). The shared meanings:

- ``--out DIR``: always the run directory (default ``runs/<timestamp>-<command>``); a command
  that writes a named file gives that file an option of its own.
- ``--workers N``: worker processes. 1 runs in this process; N > 1 starts a local Dask
  cluster of N workers where the command fans out.
- ``--scheduler tcp://HOST:PORT``: an existing Dask cluster instead of a local one.
- ``--seed S``: one world, scene or trial seed; default ``sim.seed`` of the config.
- ``--seeds A-B,C``: several world seeds; default: ``--seed`` alone.

Every command's ``--help`` ends with real examples: ``epilog=examples(...)`` at registration.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from pivot_nav.cli.common import ConfigOption, JsonOption, SetOption
from pivot_nav.sim.kinds import Fault, Method, MethodChoice, Segment, SegmentChoice

__all__ = [
    "Api",
    "ApiOption",
    "Assessor",
    "AssessorOption",
    "ConfigOption",
    "Fault",
    "FaultOption",
    "JsonOption",
    "Method",
    "MethodChoice",
    "MethodOption",
    "OutOption",
    "Scene",
    "SceneOption",
    "SchedulerOption",
    "SeedOption",
    "SeedsOption",
    "Segment",
    "SegmentChoice",
    "SegmentOption",
    "SetOption",
    "TimeSource",
    "TimeSourceOption",
    "WorkersOption",
    "examples",
    "resolve_seed",
]


class Assessor(StrEnum):
    """A VLM assessor backend: an OpenAI-compatible endpoint, recorded answers, or the simulator's."""

    OPENAI = "openai"
    REPLAY = "replay"
    SIM = "sim"


class Api(StrEnum):
    """The OpenAI-compatible API an assessor speaks (``semantic.api``)."""

    RESPONSES = "responses"
    CHAT = "chat"


class TimeSource(StrEnum):
    """Message time of a bag (``grounding.time_source``): header stamps, or log time everywhere."""

    HEADER = "header"
    BAG = "bag"


class Scene(StrEnum):
    """A simulated scene (``pivot_nav.sim.scenario.make_scene``): a route segment, ``hedge-manikin``,
    or a one-feature test stretch (``pivot_nav.sim.scenario.TEST_KINDS``)."""

    ALL = "all"
    BUILDING = "building"
    GRASS = "grass"
    WOODS = "woods"
    PARKING_LOT = "parking-lot"
    HEDGE_MANIKIN = "hedge-manikin"
    TALL_GRASS = "tall-grass"
    DOOR = "door"
    BRANCH = "branch"
    ASPHALT = "asphalt"
    BRUSH = "brush"
    WALL = "wall"
    MANIKIN = "manikin"
    MUD = "mud"
    GRAVEL = "gravel"
    SNOW = "snow"
    SHORT_GRASS = "short-grass"
    LEAF_LITTER = "leaf-litter"
    CONCRETE = "concrete"
    MIXED = "mixed"
    ROCK_IN_GRASS = "rock-in-grass"


OutOption = Annotated[
    Path | None,
    typer.Option("--out", help="Run directory (default runs/<timestamp>-<command>)."),
]
WorkersOption = Annotated[
    int,
    typer.Option(
        "--workers",
        min=1,
        help="Worker processes: 1 runs here; N > 1 starts a local Dask cluster of N workers.",
    ),
]
SchedulerOption = Annotated[
    str | None,
    typer.Option("--scheduler", help="An existing Dask scheduler, tcp://HOST:PORT (instead of --workers)."),
]
SeedOption = Annotated[
    int | None, typer.Option("--seed", help="World, scene or trial seed (default sim.seed of the config).")
]
SeedsOption = Annotated[
    str | None,
    typer.Option("--seeds", help="World seeds, e.g. 0-9 or 0,3,5 (default: --seed alone)."),
]
MethodOption = Annotated[
    MethodChoice, typer.Option("--method", help="Navigation method: geometry, pivot or both.")
]
SegmentOption = Annotated[
    SegmentChoice, typer.Option("--segment", help="Route segment, or all of them in route order.")
]
AssessorOption = Annotated[
    Assessor | None,
    typer.Option("--assessor", help="VLM assessor backend (default semantic.assessor of the config)."),
]
FaultOption = Annotated[
    Fault | None, typer.Option("--fault", help="Fault injected into the VLM endpoint (none by default).")
]
ApiOption = Annotated[
    Api | None, typer.Option("--api", help="API of the endpoint (default semantic.api of the config).")
]
TimeSourceOption = Annotated[
    TimeSource | None,
    typer.Option(
        "--time-source",
        help="Message time: header (one clock per bag) or bag (log time) (default grounding.time_source).",
    ),
]
SceneOption = Annotated[
    Scene | None,
    typer.Option("--scene", help="Simulated scene: a route segment, hedge-manikin or a test stretch."),
]


def examples(*lines: str) -> str:
    """The ``Examples`` block a command's ``--help`` ends with (typer's ``epilog``).

    Each line is one command as a user types it; a ``# comment`` after it says what it does.
    """
    import re

    from rich.markup import escape

    body = "\n".join(escape(re.sub(r"\s+#", "   #", line.strip())) for line in lines)
    return f"Examples:\n\n{body}"


def resolve_seed(seed: int | None, config_seed: int) -> int:
    """The seed a command runs with: ``--seed`` when given, else the config's ``sim.seed``."""
    return int(config_seed if seed is None else seed)
