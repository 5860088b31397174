"""Grounding benchmark: one hour of synthetic logs in a ROS 2 mcap bag.

IMU 200 Hz, battery 10 Hz, odometry 50 Hz, commands 20 Hz (about 1.04 M messages). Prints the
raw iteration time of the bag's messages, the bulk read (decode to signals) and, for
reference, rosbags' per-message deserialisation, then the windows + metrics time.

Targets (issue 4): windows and metrics for the hour <= 2 s; reading within 3x of raw iteration.

Usage::

    python benchmarks/bench_grounding.py [--keep DIR] [--no-per-message]

The bag is generated once into DIR (default: a temporary folder, removed at the end).
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from figures import figure
from pivot_nav.config import GroundingConfig
from pivot_nav.grounding import ground, iterate_raw, read_signals
from pivot_nav.grounding.synthetic import Patch, synthetic_drive, write_signals_bag


def make_hour(seed: int = 0) -> list[Patch]:
    """Patches of 20 m with seeded random power, vibration and slip: about 3600 s at 1 m/s."""
    rng = np.random.default_rng(seed)
    patches: list[Patch] = []
    total_t = 0.0
    while total_t < 3600.0 - 25.0:
        slip = float(rng.uniform(0.0, 0.3))
        p = Patch(
            20.0, float(rng.uniform(150, 900)), float(rng.uniform(0.1, 2.0)), slip, float(rng.uniform(3, 25))
        )
        patches.append(p)
        total_t += 20.0 / (1.0 - slip)
    return patches


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--keep", type=Path, default=None, help="Folder to keep (and reuse) the bag in.")
    ap.add_argument("--no-per-message", action="store_true", help="Skip the per-message reference read.")
    args = ap.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="bench-grounding-"))
    bag = root / "hour_mcap"
    try:
        if not bag.exists():
            t = time.perf_counter()
            sig = synthetic_drive(make_hour(), noise=0.05, seed=1)
            write_signals_bag(sig, bag, storage="mcap")
            print(f"generated {bag} in {time.perf_counter() - t:.1f} s")
        # Warm numba and imports on a tiny drive so they do not count.
        ground(synthetic_drive([Patch(6, 300, 0.5, 0.1)]))

        t = time.perf_counter()
        n_raw = iterate_raw(bag)
        raw_s = time.perf_counter() - t
        print(f"raw iteration      : {n_raw} msgs in {raw_s:.2f} s = {n_raw / raw_s / 1e3:.0f} k msg/s")

        cfg = GroundingConfig()
        t = time.perf_counter()
        signals = read_signals(bag, cfg)
        read_s = time.perf_counter() - t
        n = sum(int(v["count"]) for k, v in signals.sources.items() if not k.startswith("_"))
        paths = {k: v["decode"] for k, v in signals.sources.items() if not k.startswith("_")}
        print(
            f"bulk read          : {n} msgs in {read_s:.2f} s = {n / read_s / 1e3:.0f} k msg/s, "
            f"{read_s / raw_s:.2f}x raw iteration (target <= 3x) {paths}"
        )
        figure("bulk read of the hour (1.0 M messages), vs raw iteration", round(read_s / raw_s, 2), "x",
               target="<= 3x", met=read_s / raw_s <= 3.0, note=f"{read_s:.2f} s")  # fmt: skip
        if not args.no_per_message:
            t = time.perf_counter()
            read_signals(bag, GroundingConfig(bulk_decode=False))
            slow_s = time.perf_counter() - t
            print(
                f"per-message read   : {n} msgs in {slow_s:.2f} s = {n / slow_s / 1e3:.0f} k msg/s, "
                f"{slow_s / raw_s:.2f}x raw iteration"
            )
        t = time.perf_counter()
        res = ground(signals, cfg)
        metrics_s = time.perf_counter() - t
        print(
            f"windows + metrics  : {len(res.windows)} windows over {res.windows.total_distance_m:.0f} m "
            f"in {metrics_s:.2f} s (target <= 2 s)"
        )
        figure(f"windows + metrics of the hour ({len(res.windows)} windows)", round(metrics_s, 2), "s",
               target="<= 2 s", met=metrics_s <= 2.0)  # fmt: skip
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
