"""Benchmark: the field simulator.

- LiDAR scan (64 x 1024, OS1) in the woods segment of the route: ray marching, noise,
  intensity, organised cloud; median over ``--runs`` after JIT warm-up. Target <= 15 ms.
- Robot step (``SimEnvironment.step`` of 50 ms, null recorder): physics, IMU/odom/battery
  sample generation. Median per step.
- 100 m teach drive end to end: world build, scans every 0.5 m, ROS 2 mcap bag written.
  Median over ``--drives``. Target <= 10 s.
- Grounding of a 180 m mixed-terrain teach drive with the simulated VLM's predictions:
  R and R^2 per modality (the paper: R^2 0.74 / 0.67 / 0.57), when pivot_nav.grounding exists.

numba uses its default thread count (``NUMBA_NUM_THREADS`` to change). Nothing is asserted.

Run: ``python benchmarks/bench_sim.py [--runs N] [--drives N]``
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

SCAN_TARGET_MS = 15.0
DRIVE_TARGET_S = 10.0


def bench_scan(runs: int) -> float:
    """Median scan time (ms) at a woods pose of the route."""
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.scenario import make_route

    sc = make_route(0, "woods")
    env = SimEnvironment(sc, PivotConfig(), seed=0)
    env.teleport_along_path(sc.segments[0].start_m + 60.0, count_distance=False)
    env.scan(record=False)
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        cloud = env.scan(record=False)
        times.append((time.perf_counter() - t) * 1e3)
    print(
        f"scan 64x1024 (woods): median {statistics.median(times):.2f} ms, min {min(times):.2f} ms, "
        f"returns {int(cloud.valid_mask().sum())}/{len(cloud)}  (target <= {SCAN_TARGET_MS} ms)"
    )
    return statistics.median(times)


def bench_step(steps: int) -> float:
    """Median step time (ms) of a 50 ms control step."""
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.scenario import make_test_scenario

    env = SimEnvironment(make_test_scenario("mixed", 0, length=100.0), PivotConfig(), seed=0)
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        env.step(1.0, 0.05, 0.05)
        times.append((time.perf_counter() - t) * 1e3)
    print(f"robot step (50 ms, null recorder): median {statistics.median(times):.3f} ms")
    return statistics.median(times)


def bench_drive(drives: int) -> float:
    """Median wall time (s) of a 100 m teach drive, world build and bag included."""
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.scenario import make_test_scenario
    from pivot_nav.sim.teach import run_teach

    times = []
    for k in range(drives):
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            sc = make_test_scenario("mixed", k, length=100.0)
            t_world = time.perf_counter() - t
            res = run_teach(sc, PivotConfig(), seed=k, bag=Path(tmp) / "bag", scan_spacing_m=0.5)
            times.append(time.perf_counter() - t)
            size = sum(f.stat().st_size for f in (Path(tmp) / "bag").iterdir()) / 1e6
        print(
            f"  drive {k}: {times[-1]:.2f} s (world {t_world:.2f} s), {res.distance_m:.1f} m, "
            f"{res.scans} scans, {sum(res.counts.values())} messages, bag {size:.0f} MB"
        )
    print(
        f"100 m teach drive end to end: median {statistics.median(times):.2f} s "
        f"(target <= {DRIVE_TARGET_S} s)"
    )
    return statistics.median(times)


def bench_grounding() -> None:
    """R per modality of the simulated VLM against the measured physics."""
    try:
        import pivot_nav.grounding as grounding
    except ImportError:
        print("grounding: pivot_nav.grounding not available")
        return
    from pivot_nav.config import PivotConfig
    from pivot_nav.sim.scenario import make_test_scenario
    from pivot_nav.sim.teach import run_teach

    cfg = PivotConfig()
    r2 = {m: [] for m in ("power", "vibration", "slip")}
    for seed in range(3):
        with tempfile.TemporaryDirectory() as tmp:
            sc = make_test_scenario("mixed", seed, length=180.0)
            run_teach(
                sc, cfg, seed=seed, bag=Path(tmp) / "b", predictions=Path(tmp) / "p.csv", scan_spacing_m=1e9
            )
            out = grounding.ground(
                grounding.read_signals(Path(tmp) / "b", cfg.grounding),
                cfg.grounding,
                predictions=grounding.FilePredictions.load(Path(tmp) / "p.csv"),
            )
            for m in r2:
                c = out.correlations[m]
                r2[m].append(float("nan") if c is None else c.r**2)
    print(
        "sim VLM vs measured physics (3 mixed 180 m drives), R^2 mean: "
        + ", ".join(f"{m} {np.nanmean(v):.2f}" for m, v in r2.items())
        + "  (paper 0.74 / 0.67 / 0.57)"
    )


def main() -> None:
    """Run the benchmarks and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--drives", type=int, default=3)
    args = ap.parse_args()
    bench_scan(args.runs)
    bench_step(args.steps)
    bench_drive(args.drives)
    bench_grounding()


if __name__ == "__main__":
    main()
