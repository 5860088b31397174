"""The ``pivot`` command: one module per subcommand, registered here.

Examples::

    pivot demo
    pivot costmap scan.pcd --png map.png --json
    pivot plan map.npz --path taught.csv --start 0,0,0 --json
    pivot assess scan.bin --roi "4,-1;7,-1;7,1;4,1" --dry-run --views-dir views/
    pivot ground drive/ --window 2.0 --predictions preds.csv --out grounding/
    pivot teach --segment grass --seed 1 --out teach/
    pivot sim --method both --trials 5 --workers 2
    pivot compare runs/A runs/B --out runs/handback
    pivot report runs/demo runs/handback --out docs
"""

from __future__ import annotations

import importlib

import typer

__all__ = ["app", "build_app", "main"]

app = typer.Typer(
    name="pivot",
    help="PIVOT: LiDAR-only off-road navigation with physically grounded VLM fallback.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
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
    "bench",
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
