"""Helpers shared by the CLI subcommands: config loading, run directories, error exits."""

from __future__ import annotations

import json
import os
import shlex
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer
from rich.console import Console

from pivot_nav.config import PivotConfig, load_config
from pivot_nav.errors import PivotError
from pivot_nav.io.rundir import RunDir

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILED",
    "ConfigOption",
    "JsonOption",
    "SetOption",
    "console",
    "err_console",
    "exit_on_error",
    "load_cli_config",
    "make_run",
    "parse_floats",
    "print_json",
    "print_thresholds",
]

EXIT_BAD_INPUT = 2
EXIT_FAILED = 3

# Options every command shares.
ConfigOption = Annotated[
    Path | None,
    typer.Option(
        "--config",
        help="YAML config (sections robot, geometry, planner, semantic, grounding, navigation, sim).",
    ),
]
SetOption = Annotated[
    list[str] | None, typer.Option("--set", help="Override section.field=value (repeatable).")
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")]

# Piped output (CI logs, `| tee`) has no terminal width; give wide tables room to stay whole.
_PIPE_WIDTH = None if sys.stdout.isatty() or "COLUMNS" in os.environ else 160
console = Console(width=_PIPE_WIDTH)
err_console = Console(stderr=True)

T = TypeVar("T")


def load_cli_config(
    config: Path | None, overrides: list[str] | None, *, profile: str | None = None
) -> PivotConfig:
    """Load a shipped ``--profile`` (under everything else), ``--config`` and ``--set`` overrides."""
    return load_config(config, overrides or [], profile=profile)


def make_run(cfg: PivotConfig, name: str, out: Path | None = None) -> RunDir:
    """Create the run directory (``runs/<timestamp>-name`` or ``out``) with the config used.

    Raises:
        ConfigError: ``out`` exists and is not a directory.
    """
    command = " ".join(shlex.quote(a) for a in ["pivot", *sys.argv[1:]])
    if out is not None:
        out = Path(out)
        if out.exists() and not out.is_dir():
            from pivot_nav.errors import ConfigError

            raise ConfigError(
                f"--out {out} is a file; --out names the run directory (files have options of their own)"
            )
        out.mkdir(parents=True, exist_ok=True)
        from pivot_nav.config import save_config

        save_config(cfg, out / "config.yaml")
        (out / "command.txt").write_text(command + "\n", encoding="utf-8")
        from pivot_nav.io.rundir import write_provenance

        write_provenance(out, command)
        return RunDir(out)
    return RunDir.create("runs", name=name, config=cfg, command=command)


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout (no rich markup)."""
    from pivot_nav.jsonable import json_default

    sys.stdout.write(json.dumps(obj, default=json_default) + "\n")
    sys.stdout.flush()


def print_thresholds(thr: dict[str, Any] | None, calibration: Path | None = None) -> None:
    """Print the recommended thresholds of a calibration (``Thresholds.to_dict()``; None: none)."""
    if thr is None:
        console.print("thresholds: none (see the note below)")
        return
    console.print(
        f"thresholds: clear tau <= {thr['clear']:.3f}, no-go tau > {thr['no_go']:.3f}  (from {thr['n']} "
        f"windows: Q{thr['q_clear']:g} tau {thr['tau_q_clear']:.3f}, Q{thr['q_no_go']:g} tau "
        f"{thr['tau_q_no_go']:.3f}, + {thr['margin_sd']:g} x residual sd {thr['residual_sd']:.3f})"
    )
    if calibration is not None:
        console.print(f"  use: --set semantic.thresholds_from={calibration}")
    console.print(
        f"  or:  --set semantic.clear_max_tau={thr['clear']:.3f} "
        f"--set semantic.caution_max_tau={thr['no_go']:.3f}"
    )


def parse_floats(text: str, n: int | tuple[int, ...], what: str) -> list[float]:
    """Parse ``"a,b,c"`` into floats, accepting the counts in ``n``; exit 2 otherwise."""
    counts = (n,) if isinstance(n, int) else n
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in counts or not all(v == v and abs(v) != float("inf") for v in vals):
        err_console.print(
            f"[red]error:[/] {what} must be {' or '.join(map(str, counts))} finite "
            f"comma-separated numbers, got {text!r}"
        )
        raise typer.Exit(EXIT_BAD_INPUT)
    return vals


@contextmanager
def exit_on_error(json_mode: bool = False, code: int = EXIT_BAD_INPUT) -> Iterator[None]:
    """Turn a :class:`PivotError` into a message and exit ``code`` (JSON on stdout in --json)."""
    try:
        yield
    except PivotError as exc:
        if json_mode:
            print_json({"error": {"type": type(exc).__name__, "message": str(exc)}})
        else:
            err_console.print(f"[red]error ({type(exc).__name__}):[/] {exc}")
        raise typer.Exit(code) from None
