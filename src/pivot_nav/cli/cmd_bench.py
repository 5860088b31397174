"""``pivot bench``: run the repository's benchmarks (``benchmarks/bench_*.py``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import typer

from pivot_nav.cli.common import EXIT_BAD_INPUT, err_console

__all__ = ["register"]


def bench(
    names: list[str] = typer.Argument(None, help="Benchmarks to run (e.g. costmap planner); default all."),
    root: Path = typer.Option(Path("benchmarks"), help="Folder holding bench_*.py (a source checkout)."),
) -> None:
    """Run the benchmarks and print their figures (targets are quoted, never asserted).

    Example: ``pivot bench costmap planner``
    """
    runner = root / "run_all.py"
    if not runner.is_file():
        err_console.print(
            f"[red]error:[/] {runner} not found: benchmarks live in a source checkout of pivot-nav; "
            "run this from the repository root or pass --root"
        )
        raise typer.Exit(EXIT_BAD_INPUT)
    proc = subprocess.run([sys.executable, str(runner), *(names or [])], check=False)
    raise typer.Exit(proc.returncode)


def register(app: typer.Typer) -> None:
    """Add ``pivot bench`` to the app."""
    app.command("bench")(bench)
