"""Run every benchmark in this folder (``bench_*.py``), one process each, and summarise.

Usage::

    python benchmarks/run_all.py            # all of them
    python benchmarks/run_all.py costmap sim  # only bench_costmap.py and bench_sim.py

Each benchmark prints its own figures; nothing here asserts a target. The combined output is
also written to ``benchmarks/results/<name>.txt``.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def discover(names: list[str]) -> list[Path]:
    """Benchmark scripts to run, in name order (all when ``names`` is empty)."""
    scripts = sorted(HERE.glob("bench_*.py"))
    if names:
        wanted = {n.removeprefix("bench_").removesuffix(".py") for n in names}
        unknown = wanted - {s.stem.removeprefix("bench_") for s in scripts}
        if unknown:
            known = ", ".join(s.stem.removeprefix("bench_") for s in scripts)
            raise SystemExit(f"unknown benchmark(s) {sorted(unknown)}; available: {known}")
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in wanted]
    return scripts


def main(argv: list[str] | None = None) -> int:
    """Run the selected benchmarks; return non-zero when one of them failed to run."""
    names = list(sys.argv[1:] if argv is None else argv)
    results_dir = HERE / "results"
    results_dir.mkdir(exist_ok=True)
    failed: list[str] = []
    summary: list[tuple[str, float, int]] = []
    for script in discover(names):
        print(f"\n=== {script.stem} ===", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        sys.stdout.write(proc.stdout)
        if proc.returncode != 0:
            sys.stdout.write(proc.stderr[-4000:])
            failed.append(script.stem)
        (results_dir / f"{script.stem}.txt").write_text(proc.stdout, encoding="utf-8")
        summary.append((script.stem, wall, proc.returncode))
    print("\n=== summary ===")
    for name, wall, rc in summary:
        print(f"{name:<24} {'ok' if rc == 0 else 'FAILED':<7} {wall:7.1f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
