"""The ``pivot`` command: one module per subcommand, registered here.

The options several commands share are defined once in :mod:`pivot_nav.cli.options`; every
command's ``--help`` ends with examples. Benchmarks are not a command: they are a developer
tool of the source checkout (``make bench``, ``benchmarks/run_all.py``).
"""

from __future__ import annotations

import importlib

import typer

from pivot_nav.cli.options import examples

__all__ = ["app", "build_app", "main"]

app = typer.Typer(
    name="pivot",
    help="PIVOT: LiDAR-only off-road navigation with physically grounded VLM fallback.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    epilog=examples(
        "pivot demo                                   # geometry-only vs PIVOT over the simulated route",
        "pivot costmap scan.pcd --json                # the costmap of one scan",
        "pivot costmap --help                         # any command: its options and examples",
    ),
)


@app.callback()
def _root() -> None:
    """PIVOT: LiDAR-only off-road navigation with a physically grounded VLM fallback."""


# Subcommand modules; each defines ``register(app)``.
_COMMANDS = (
    "demo",
    "costmap",
    "plan",
    "assess",
    "ground",
    "calibrate",
    "teach",
    "vlm_noise",
    "sim",
    "study",
    "report",
    "compare",
    "ros",
)


_registered = False


def build_app() -> typer.Typer:
    """The ``pivot`` typer app with every subcommand registered (idempotent)."""
    global _registered
    if _registered:
        return app
    for name in _COMMANDS:
        importlib.import_module(f"pivot_nav.cli.cmd_{name}").register(app)
    _registered = True
    return app


def main() -> None:
    """Entry point of the ``pivot`` console script."""
    build_app()()
