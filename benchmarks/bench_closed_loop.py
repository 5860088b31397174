"""Closed-loop wall time: one full-route trial per method, and 5 trials x 2 methods on all cores.

Reports wall time, CPU time (on a shared machine wall time also measures the neighbours) and
the per-tick breakdown (scan, costmap, plan, views, assessor, and the simulator's stepping
between ticks, "sim") of every trial, with how often the planner was called and how often a
still-valid plan was reused. Targets (issue): one trial of both methods <= 60 s; 5 x 2 <= 5 min.

    python benchmarks/bench_closed_loop.py            # one trial per method, 2 workers
    python benchmarks/bench_closed_loop.py --trials 5 --workers 2
    python benchmarks/bench_closed_loop.py --segment grass --json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.study import StudySpec, run_study


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--segment", default="all")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    args = ap.parse_args(argv)
    cfg = apply_overrides(PivotConfig(), [*profile_overrides("fast"), *args.overrides])
    cpu0 = time.process_time()
    spec = StudySpec(seeds=(args.seed,), trials=args.trials, segment=args.segment)
    res = run_study(cfg, spec, workers=args.workers)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_total = time.process_time() - cpu0 + children.ru_utime + children.ru_stime
    rows = []
    for t in (r.result for r in res.finished()):
        per_tick = {k: v["total_ms"] / max(t.ticks, 1) for k, v in t.timings.items()}
        rows.append(
            {
                "method": t.method,
                "seed": t.seed,
                "wall_s": round(t.wall_s, 2),
                "cpu_s": round(t.cpu_s, 2),
                "sim_min": round(t.sim_time_s / 60, 2),
                "ticks": t.ticks,
                "planner_calls": t.planner_calls,
                "plan_reuses": t.plan_reuses,
                "per_tick_ms": {k: round(v, 2) for k, v in per_tick.items()},
                "vlm_queries": t.metrics.vlm_queries,
            }
        )
    out = {
        "segment": args.segment,
        "trials_per_method": args.trials,
        "workers": args.workers,
        "total_wall_s": round(res.wall_s, 2),
        "total_cpu_s": round(cpu_total, 2),
        "target_s": 60.0 if args.trials == 1 else 300.0,
        "trials": rows,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"segment {args.segment}, {args.trials} trial(s) x 2 methods, {args.workers} workers: "
            f"{res.wall_s:.1f} s wall (target {out['target_s']:.0f} s), {cpu_total:.1f} s CPU"
        )
        for r in rows:
            tick = ", ".join(f"{k} {v:.1f}" for k, v in r["per_tick_ms"].items())
            print(
                f"  {r['method']:8s} seed {r['seed']}: {r['wall_s']:.1f} s wall, {r['cpu_s']:.1f} s CPU, "
                f"{r['ticks']} ticks ({r['planner_calls']} planner calls, {r['plan_reuses']} reused), "
                f"per tick (ms wall): {tick}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
