"""A results page generated from run directories (``pivot report``).

Each run directory a ``pivot sim``, ``pivot demo`` or ``pivot study`` wrote becomes one section
of a Markdown page: its title, the command and the commit it came from (``command.txt``,
``provenance.json``), its table as the run wrote it (``table.md``; a study's ``study.csv`` as a
table), its figures (every PNG in the run directory, copied beside the page) and, when the run
directory holds one, the text of its ``notes.md``. Nothing in a section is typed by hand except
that note, so the page cannot drift from the runs: generating it again from the same directories
gives the same page.
"""

from __future__ import annotations

import csv
import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_nav.errors import PivotError

__all__ = ["ReportError", "RunSection", "read_run", "write_report"]


class ReportError(PivotError, ValueError):
    """A run directory that cannot be reported (missing, or holding no table)."""


@dataclass(frozen=True)
class RunSection:
    """What one run directory contributes to the page."""

    path: Path
    title: str
    command: str | None
    provenance: dict[str, Any]
    table: str
    figures: tuple[Path, ...]
    notes: str | None
    kind: str


def _first_line(path: Path) -> str | None:
    if not path.is_file():
        return None
    text = path.read_text(encoding="utf-8").strip()
    return text.splitlines()[0] if text else None


def _csv_table(path: Path) -> str:
    """A CSV file as a Markdown table (cells as written)."""
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ReportError(f"{path} is empty")
    head, body = rows[0], rows[1:]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines) + "\n"


def read_run(path: str | Path, *, title: str | None = None) -> RunSection:
    """Read one run directory.

    Args:
        path: a run directory of ``pivot sim``, ``pivot demo`` or ``pivot study``.
        title: the section's heading (default: ``title.txt`` in the run directory, else the
            directory's name).

    Raises:
        ReportError: the directory does not exist or holds neither ``table.md`` nor ``study.csv``.
    """
    run = Path(path)
    if not run.is_dir():
        raise ReportError(f"run directory {run} does not exist")
    if (run / "table.md").is_file():
        table, kind = (run / "table.md").read_text(encoding="utf-8"), "sim"
    elif (run / "study.csv").is_file():
        table, kind = _csv_table(run / "study.csv"), "study"
    else:
        raise ReportError(
            f"{run} holds no table.md (pivot sim / pivot demo) or study.csv (pivot study): "
            "give the run directory such a command wrote"
        )
    prov: dict[str, Any] = {}
    if (run / "provenance.json").is_file():
        prov = json.loads((run / "provenance.json").read_text(encoding="utf-8"))
    notes = (run / "notes.md").read_text(encoding="utf-8").strip() if (run / "notes.md").is_file() else None
    return RunSection(
        path=run,
        title=title or _first_line(run / "title.txt") or run.name,
        command=_first_line(run / "command.txt") or prov.get("command"),
        provenance=prov,
        table=table if table.endswith("\n") else table + "\n",
        figures=tuple(sorted(run.glob("*.png"))),
        notes=notes or None,
        kind=kind,
    )


def _provenance_line(sec: RunSection) -> str:
    prov = sec.provenance
    parts = []
    if sec.command:
        parts.append(f"`{sec.command}`")
    commit = prov.get("commit")
    if commit:
        parts.append(f"commit `{str(commit)[:10]}`" + (" with local changes" if prov.get("dirty") else ""))
    elif prov:
        parts.append("commit unknown (not run from a git checkout)")
    if prov.get("pivot_nav_version"):
        parts.append(f"pivot-nav {prov['pivot_nav_version']}")
    if prov.get("cpu"):
        parts.append(f"CPU `{prov['cpu']}`")
    if prov.get("created_utc"):
        parts.append(str(prov["created_utc"]))
    return "; ".join(parts) if parts else "provenance unknown (the run directory has no command.txt)"


def write_report(
    runs: Sequence[str | Path],
    out_dir: str | Path,
    *,
    page: str = "results.md",
    title: str = "Results",
    intro: str | None = None,
    command: str | None = None,
) -> Path:
    """Write the page ``out_dir/page`` from ``runs`` (in order) and copy their figures beside it.

    Figures go to ``out_dir/<page stem>/<run name>/``. Returns the page's path.

    Raises:
        ReportError: a run directory cannot be read (see :func:`read_run`), or none is given.
    """
    if not runs:
        raise ReportError("give at least one run directory")
    sections = [read_run(r) for r in runs]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    assets = out / Path(page).stem
    lines = [f"# {title}", ""]
    if command:
        lines += [f"Generated by `{command}` from the run directories below; do not edit by hand.", ""]
    if intro:
        lines += [intro.strip(), ""]
    for sec in sections:
        lines += [f"## {sec.title}", "", _provenance_line(sec), "", sec.table.rstrip("\n"), ""]
        if sec.figures:
            dest = assets / sec.path.name
            dest.mkdir(parents=True, exist_ok=True)
            for fig in sec.figures:
                shutil.copyfile(fig, dest / fig.name)
                rel = (dest / fig.name).relative_to(out).as_posix()
                lines += [f"![{fig.stem.replace('_', ' ')}]({rel})", ""]
        if sec.notes:
            lines += [sec.notes, ""]
    path = out / page
    path.write_text("\n".join(lines).rstrip("\n") + "\n", encoding="utf-8")
    return path
