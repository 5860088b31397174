"""The figures a benchmark hands to ``run_all.py``, beside what it prints for a person.

A benchmark calls ``figure("five views, median", 137.2, "ms", target="<= 150 ms", met=True)``
for each headline number. Run by ``run_all.py``, each becomes one JSON line in the file named
by ``$PIVOT_BENCH_FIGURES`` and then a row of the run's table (``bench.json``, ``table.md``);
run on its own, a benchmark only prints. Nothing is asserted: a missed target is a row that
says so.
"""

from __future__ import annotations

import json
import math
import os

__all__ = ["ENV", "figure"]

#: The environment variable naming the JSON-lines file the figures go to.
ENV = "PIVOT_BENCH_FIGURES"


def figure(
    name: str,
    value: float | int | str,
    unit: str = "",
    *,
    target: str | None = None,
    met: bool | None = None,
    note: str | None = None,
) -> None:
    """Record one figure of the running benchmark (a no-op unless ``run_all.py`` runs it).

    Args:
        name: what was measured, e.g. ``"five views (render + PNG), median"``.
        value: the measurement (a number, or text for a compound figure such as ``"47/47"``).
        unit: its unit (``"ms"``, ``"MB"``, ``"s"``; empty for counts and ratios).
        target: the target it is held to, as text (``"<= 150 ms"``); None when it has none.
        met: whether the target was met; None when it has none or it cannot be judged.
        note: a short qualifier (the machine's load, the data set used).
    """
    path = os.environ.get(ENV)
    if not path:
        return
    if isinstance(value, float) and not math.isfinite(value):
        value = str(value)
    row = {"name": name, "value": value, "unit": unit, "target": target, "met": met, "note": note}
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(row) + "\n")
