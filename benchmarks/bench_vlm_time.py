"""What the VLM costs in time: geometry-only, PIVOT stop-and-ask, look-ahead, and the query economy.

Runs the closed loop over the route (or one segment) four ways on the same world and seeds:
geometry-only; PIVOT with ``navigation.query_ahead_m=0`` (the paper's stop-and-ask: the robot
holds for every answer) and PIVOT with look-ahead (regions ahead are asked about while
driving), both with answer propagation and the descriptor cache off; and PIVOT with the
defaults (look-ahead, propagation and the cache on: docs/navigation.md, "Asking about a field
once"). Prints traversal time, time held waiting for answers (``vlm_wait_s``), time at caution
speed, queries asked (and per 100 m), propagated and reused answers, autonomy, interventions
(TP/FP), collisions and the navigator's tick time p50/p95. Targets: look-ahead ``vlm_wait_s``
<= 20 % of stop-and-ask; with propagation and the cache <= 10 % of stop-and-ask.

    python benchmarks/bench_vlm_time.py                    # full route, seed 0, 2 workers
    python benchmarks/bench_vlm_time.py --segment grass --trials 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

import numpy as np

from figures import figure  # benchmarks/ is on the path of a script run from it
from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.study import StudySpec, run_study


def _row(label: str, results: list[Any], method: str) -> dict[str, Any]:
    trials = [t for t in results if t.method == method]
    comp = [t.metrics.segments["complete"] for t in trials]
    route = comp[0].distance_m
    queries = float(np.mean([c.vlm_queries for c in comp]))
    return {
        "propagated": float(np.mean([c.vlm_propagated for c in comp])),
        "reused": float(np.mean([c.vlm_reused for c in comp])),
        "run": label,
        "trials": len(trials),
        "time_min": float(np.mean([c.time_min for c in comp])),
        "vlm_wait_s": float(np.mean([c.vlm_wait_s for c in comp])),
        "caution_s": float(np.mean([c.caution_s for c in comp])),
        "queries": queries,
        "queries_per_100m": 100.0 * queries / route if route > 0 else 0.0,
        "autonomy": float(np.mean([c.autonomy for c in comp])),
        "interventions": float(np.mean([c.interventions for c in comp])),
        "tp": float(np.mean([c.tp for c in comp])),
        "fp": float(np.mean([c.fp for c in comp])),
        "collisions": float(np.mean([c.collisions for c in comp])),
        "tick_ms_p50": float(np.median([t.tick_ms[0] for t in trials])),
        "tick_ms_p95": float(np.median([t.tick_ms[1] for t in trials])),
        "wall_s": float(sum(t.wall_s for t in trials)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--segment", default="all")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    args = ap.parse_args(argv)
    base = [*profile_overrides("fast"), *args.overrides]
    t0 = time.perf_counter()
    rows = []
    off = ["navigation.propagate.enabled=false", "semantic.reuse.enabled=false"]
    runs = [
        ("geometry", "geometry", []),
        ("pivot stop-and-ask", "pivot", ["navigation.query_ahead_m=0", *off]),
        ("pivot look-ahead", "pivot", ["navigation.query_ahead_m=15", *off]),
        ("pivot economy", "pivot", ["navigation.query_ahead_m=15"]),
    ]
    for label, method, extra in runs:
        cfg = apply_overrides(PivotConfig(), [*base, *extra])
        spec = StudySpec(seeds=(args.seed,), methods=(method,), trials=args.trials, segment=args.segment)
        res = run_study(cfg, spec, workers=args.workers)
        rows.append(_row(label, [r.result for r in res.finished()], method))
    stop, ahead, economy = rows[1], rows[2], rows[3]
    ratio = ahead["vlm_wait_s"] / stop["vlm_wait_s"] if stop["vlm_wait_s"] > 0 else float("nan")
    eco = economy["vlm_wait_s"] / stop["vlm_wait_s"] if stop["vlm_wait_s"] > 0 else float("nan")
    out = {
        "segment": args.segment,
        "seed": args.seed,
        "rows": rows,
        "wait_ratio": ratio,
        "economy_wait_ratio": eco,
        "autonomy_delta": ahead["autonomy"] - stop["autonomy"],
        "wall_s": time.perf_counter() - t0,
    }
    figure("look-ahead wait / stop-and-ask wait", round(ratio, 3), target="<= 0.20", met=ratio <= 0.20)
    figure("propagation + cache wait / stop-and-ask wait", round(eco, 3), target="<= 0.10", met=eco <= 0.10)
    for r in rows:
        figure(f"{r['run']}: queries asked / propagated / reused",
               f"{r['queries']:.0f} / {r['propagated']:.0f} / {r['reused']:.0f}")  # fmt: skip
        figure(f"{r['run']}: time", round(r["time_min"], 1), "min")
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"segment {args.segment}, seed {args.seed}, {args.trials} trial(s) per run, "
        f"{out['wall_s']:.0f} s wall"
    )
    head = "run                  time min   wait s caution s  queries  q/100 m  auton %"
    head += "    int     TP     FP   coll  tick p50 p95 ms  propagated reused"
    print(head)
    cols = ("time_min", "vlm_wait_s", "caution_s", "queries", "queries_per_100m", "autonomy")
    cols2 = ("interventions", "tp", "fp", "collisions", "tick_ms_p50", "tick_ms_p95")
    for r in rows:
        first = " ".join(f"{r[k]:8.1f}" for k in cols)
        second = " ".join(f"{r[k]:6.1f}" for k in cols2)
        print(f"{r['run']:20s} {first} {second} {r['propagated']:10.0f} {r['reused']:6.0f}")
    print(
        f"look-ahead wait / stop-and-ask wait = {ratio:.2f} (target <= 0.20); "
        f"autonomy delta {out['autonomy_delta']:+.1f} points (target within 2); "
        f"propagation + cache wait / stop-and-ask wait = {eco:.2f} (target <= 0.10)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
