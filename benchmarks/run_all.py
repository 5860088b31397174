"""Run the benchmarks (``bench_*.py``), one process each, into a run directory; and write the
benchmarks page from such a run directory.

Usage::

    python benchmarks/run_all.py                         # all of them (make bench)
    python benchmarks/run_all.py semantic grounding      # bench_semantic.py and bench_grounding.py
    python benchmarks/run_all.py semantic --out runs/bench-semantic
    python benchmarks/run_all.py --report docs/benchmarks.md                 # from the newest runs/bench-*
    python benchmarks/run_all.py --report docs/benchmarks.md --run runs/bench-20270101-120000
    python benchmarks/run_all.py --report docs/benchmarks.md --run runs/bench-A --run runs/bench-B

Each benchmark prints its figures for a person; its headline figures it also hands over with
:func:`figures.figure` (name, value, unit, target, whether it was met). The run directory
(default ``runs/bench-<timestamp>``) gets ``bench.json`` (the host, and per benchmark its exit
code, wall time, figures and what it measures), each benchmark's output (``bench_<name>.txt``),
``table.md`` (the same as Markdown: a table of the runs, a table of the figures, each output),
``title.txt``, ``command.txt`` and ``provenance.json`` (commit, version, time). Both files are
rewritten after every benchmark, so a run cut short keeps what it measured.

``--report PAGE`` writes the page with the generator of ``pivot report``
(:func:`pivot_nav.io.report.write_report`): the command and commit the figures came from open
the section, the text of ``<page stem>.intro.md`` beside the page (when it exists) opens the page.
Nothing here asserts a target.
"""

from __future__ import annotations

import argparse
import ast
import datetime as dt
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from figures import ENV as FIGURES_ENV

HERE = Path(__file__).resolve().parent


def discover(names: list[str], folder: Path = HERE) -> list[Path]:
    """Benchmark scripts to run, in name order (all when ``names`` is empty)."""
    scripts = sorted(folder.glob("bench_*.py"))
    if names:
        wanted = {n.removeprefix("bench_").removesuffix(".py") for n in names}
        unknown = wanted - {s.stem.removeprefix("bench_") for s in scripts}
        if unknown:
            known = ", ".join(s.stem.removeprefix("bench_") for s in scripts)
            raise SystemExit(f"unknown benchmark(s) {sorted(unknown)}; available: {known}")
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in wanted]
    return scripts


def about(script: Path) -> str:
    """What a benchmark measures: the first line of its docstring."""
    doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def _read_figures(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    path.unlink()
    return rows


def _host() -> dict[str, Any]:
    return {
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "load_avg_start": round(os.getloadavg()[0], 2),
    }


def run(scripts: list[Path], out: Path, command: str) -> dict[str, Any]:
    """Run ``scripts`` one process each, writing the run directory ``out``; its bench.json data."""
    from pivot_nav.io.rundir import provenance, write_provenance

    out.mkdir(parents=True, exist_ok=True)
    (out / "command.txt").write_text(command + "\n", encoding="utf-8")
    write_provenance(out, command)
    data: dict[str, Any] = {"command": command, "provenance": provenance(command), "host": _host()}
    data["benchmarks"] = []
    pythonpath = os.pathsep.join([str(HERE), *filter(None, [os.environ.get("PYTHONPATH")])])
    for script in scripts:
        print(f"\n=== {script.stem} ===", flush=True)
        figfile = out / f"{script.stem}.figures.jsonl"
        figfile.unlink(missing_ok=True)
        env = {**os.environ, FIGURES_ENV: str(figfile.resolve()), "PYTHONPATH": pythonpath}
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, str(script)], capture_output=True, text=True, check=False, env=env
        )
        wall = time.perf_counter() - t0
        text = proc.stdout + (proc.stderr[-4000:] if proc.returncode != 0 else "")
        sys.stdout.write(text)
        (out / f"{script.stem}.txt").write_text(text, encoding="utf-8")
        data["benchmarks"].append(
            {
                "name": script.stem,
                "about": about(script),
                "returncode": proc.returncode,
                "wall_s": round(wall, 2),
                "figures": _read_figures(figfile),
                "output": f"{script.stem}.txt",
            }
        )
        data["host"]["load_avg_end"] = round(os.getloadavg()[0], 2)
        write_run(out, data)
    return data


def write_run(out: Path, data: dict[str, Any]) -> None:
    """Write ``bench.json``, ``table.md`` and ``title.txt`` of a bench run directory."""
    (out / "bench.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    (out / "table.md").write_text(render_table(data, out), encoding="utf-8")
    n, cpus = len(data["benchmarks"]), data["host"].get("cpus")
    (out / "title.txt").write_text(f"{n} benchmark{'s' * (n != 1)} on {cpus} CPUs\n", encoding="utf-8")


def _cell(v: Any) -> str:
    return " ".join(str(v).split()).replace("|", "\\|")


def _value(v: Any, unit: str) -> str:
    if isinstance(v, bool) or not isinstance(v, int | float):
        text = str(v)
    elif isinstance(v, int) or abs(v) >= 1e4:
        text = f"{v:.0f}"
    else:
        text = f"{v:.4g}"
    return f"{text}{unit}" if unit == "x" else f"{text} {unit}".strip()


def _anonymous(text: str) -> str:
    """Output without this machine's paths: the checkout and the temporary folder."""
    import tempfile

    text = text.replace(str(HERE.parent) + os.sep, "")
    return text.replace(tempfile.gettempdir(), "$TMPDIR")


def render_table(data: dict[str, Any], run_dir: Path | None = None) -> str:
    """The Markdown of a bench run: the runs, the figures, each benchmark's output."""
    host = data["host"]
    load = f"load average {host.get('load_avg_start')} at the start"
    if "load_avg_end" in host:
        load += f", {host['load_avg_end']} at the end"
    lines = [
        f"{host.get('cpus')} CPUs, {load}; {host.get('platform')}; Python {host.get('python')}.",
        "",
        "| benchmark | what it measures | exit | wall |",
        "|---|---|---|---|",
    ]
    for b in data["benchmarks"]:
        status = "ok" if b["returncode"] == 0 else f"**failed ({b['returncode']})**"
        lines.append(f"| `{b['name']}` | {_cell(b['about'])} | {status} | {b['wall_s']:.1f} s |")
    figures = [(b["name"], f) for b in data["benchmarks"] for f in b["figures"]]
    if figures:
        lines += ["", "| benchmark | figure | measured | target | met |", "|---|---|---|---|---|"]
        for name, f in figures:
            met = {True: "yes", False: "**no**", None: "-"}[f.get("met")]
            measured = _value(f["value"], f.get("unit") or "")
            if f.get("note"):
                measured += f" ({f['note']})"
            target = _cell(f.get("target") or "-")
            lines.append(f"| `{name}` | {_cell(f['name'])} | {_cell(measured)} | {target} | {met} |")
    silent = [b["name"] for b in data["benchmarks"] if not b["figures"]]
    if silent:
        lines += ["", "Figures as printed (no table row): " + ", ".join(f"`{n}`" for n in silent) + "."]
    for b in data["benchmarks"]:
        path = (run_dir / b["output"]) if run_dir is not None else None
        text = _anonymous(path.read_text(encoding="utf-8")) if path is not None and path.is_file() else ""
        lines += ["", f'??? note "`{b["name"]}` output"', "", "    ```text"]
        lines += [f"    {ln}".rstrip() for ln in text.rstrip("\n").splitlines()]
        lines += ["    ```"]
    return "\n".join(lines) + "\n"


def latest_run(root: Path = Path("runs")) -> Path:
    """The newest ``runs/bench-*`` directory holding a bench.json."""
    runs = sorted(p for p in root.glob("bench-*") if (p / "bench.json").is_file())
    if not runs:
        raise SystemExit(f"no bench run under {root}/ (bench-*/bench.json): run `make bench` first")
    return runs[-1]


def write_page(run_dirs: list[Path], page: Path, command: str) -> Path:
    """The benchmarks page from bench run directories (``pivot report``'s generator), one
    section each in the order given (a benchmark run again on its own is a run of its own).

    Each run's ``table.md`` is first written again from its ``bench.json``, so the page shows
    what the data says.
    """
    from pivot_nav.io.report import write_report

    for run_dir in run_dirs:
        if not (run_dir / "bench.json").is_file():
            raise SystemExit(f"{run_dir} is not a bench run directory (no bench.json)")
        write_run(run_dir, json.loads((run_dir / "bench.json").read_text(encoding="utf-8")))
    intro_path = page.with_name(f"{page.stem}.intro.md")
    intro = intro_path.read_text(encoding="utf-8") if intro_path.is_file() else None
    return write_report(
        list(run_dirs), page.parent, page=page.name, title="Benchmarks", intro=intro, command=command
    )


def main(argv: list[str] | None = None) -> int:
    """Run the selected benchmarks (non-zero when one failed to run), or write the page."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("names", nargs="*", help="benchmarks to run (e.g. costmap planner); default all")
    ap.add_argument("--out", type=Path, help="run directory (default runs/bench-<timestamp>)")
    ap.add_argument("--report", type=Path, metavar="PAGE", help="write the benchmarks page PAGE instead")
    ap.add_argument(
        "--run", type=Path, action="append",
        help="with --report: a bench run directory (repeatable; default the newest)",
    )  # fmt: skip
    ap.add_argument("--benchmarks", type=Path, default=HERE, help=argparse.SUPPRESS)  # another folder (tests)
    args = ap.parse_args(args_in)
    command = " ".join(shlex.quote(a) for a in ["python", "benchmarks/run_all.py", *args_in])
    if args.report is not None:
        if args.names:
            ap.error("--report writes the page from a run directory; it runs no benchmark")
        run_dirs = args.run if args.run else [latest_run()]
        page = write_page(run_dirs, args.report, command)
        print(f"benchmarks page: {page} (from {', '.join(map(str, run_dirs))})")
        return 0
    scripts = discover(args.names, args.benchmarks)
    out = args.out or Path("runs") / f"bench-{dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    data = run(scripts, out, command)
    print("\n=== summary ===")
    for b in data["benchmarks"]:
        print(f"{b['name']:<24} {'ok' if b['returncode'] == 0 else 'FAILED':<7} {b['wall_s']:7.1f} s")
    print(f"run directory: {out}")
    print(f"the page: python benchmarks/run_all.py --report docs/benchmarks.md --run {out}")
    return 1 if any(b["returncode"] != 0 for b in data["benchmarks"]) else 0


if __name__ == "__main__":
    raise SystemExit(main())
