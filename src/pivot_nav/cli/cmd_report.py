"""``pivot report``: the results page, generated from run directories.

Each run directory (of ``pivot sim``, ``pivot demo``, ``pivot study``, ``pivot compare`` or
``make bench``) becomes a section: its
title (``title.txt`` in the run directory, else its name), the command and commit it came from,
its table as written (``table.md``, or ``study.csv``), its figures (copied beside the page) and
its ``notes.md`` if it has one.
"""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Annotated

import typer

from pivot_nav.cli.common import console, exit_on_error, print_json
from pivot_nav.cli.options import JsonOption, examples

__all__ = ["register", "report"]


def report(
    runs: Annotated[list[Path], typer.Argument(help="Run directories, in the order of the page's sections.")],
    out: Annotated[
        Path, typer.Option(help="Directory the page (and its figures, under <page stem>/) is written to.")
    ] = Path("docs"),
    page: Annotated[str, typer.Option(help="File name of the page inside --out.")] = "results.md",
    title: Annotated[str, typer.Option(help="The page's heading.")] = "Results",
    intro: Annotated[
        Path | None, typer.Option(help="A Markdown file whose text opens the page, under its heading.")
    ] = None,
    json_out: JsonOption = False,
) -> None:
    """Write a Markdown results page from run directories: tables as the runs wrote them.

    --out is the directory the page goes to (docs/ for the user's guide), --page its file name.
    """
    from pivot_nav.io.report import ReportError, write_report

    command = " ".join(shlex.quote(a) for a in ["pivot", *sys.argv[1:]])
    with exit_on_error(json_out):
        text = None
        if intro is not None:
            if not intro.is_file():
                raise ReportError(f"intro file {intro} does not exist")
            text = intro.read_text(encoding="utf-8")
        path = write_report(runs, out, page=page, title=title, intro=text, command=command)
    if json_out:
        print_json({"page": str(path), "runs": [str(r) for r in runs]})
        return
    console.print(f"results page: {path} ({len(runs)} run(s))")


EXAMPLES = examples(
    "pivot report runs/demo runs/sim-0-9 runs/sweep --out docs --intro docs/results.intro.md",
    'pivot report runs/latest --out site-results --page latest.md --title "Last run"',
    "pivot report runs/bench-20270101-120000 --out docs --page benchmarks.md --title Benchmarks "
    "--intro docs/benchmarks.intro.md",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot report`` to the app."""
    app.command("report", epilog=EXAMPLES)(report)
