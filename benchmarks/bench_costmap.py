"""Benchmark: ``assess_geometry`` on one 128 x 1024 organised Ouster scan, single thread.

Scans: the monoforce forest scan (when the sample data is present) and a synthetic scan of
the same size. Default 40 m x 40 m grid at 0.2 m, after JIT warm-up, >= 20 runs each.
Printed beside a floor measured in the same run (one ``np.bincount`` over the same points'
cell keys) and the ratio. Peak extra memory of one call from tracemalloc. Target: median
<= 10 ms, memory < 100 MB. Nothing is asserted.

Run: ``python benchmarks/bench_costmap.py [--runs N]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

TARGET_MS = 10.0
TARGET_MB = 100.0


def _sample_root() -> Path | None:
    env = os.environ.get("PIVOT_SAMPLE_DATA")
    for c in ([Path(env)] if env else []) + [Path(__file__).resolve().parents[1].parent / "shared" / "data"]:
        if c.is_dir():
            return c
    return None


def _monoforce_scan() -> tuple[Any, Any] | None:
    import yaml

    from pivot_nav.cloud import PointCloud

    root = _sample_root()
    base = root / "monoforce" / "marv" if root else None
    if base is None or not base.is_dir():
        return None
    arr = np.load(next((base / "clouds").glob("*.npz")))["cloud"]
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=-1).reshape(-1, 3)
    cloud = PointCloud.from_columns(xyz, shape=(128, 1024))
    tf = yaml.safe_load((base / "transformations.yaml").read_text())
    mat = {k: np.array([float(v) for v in tf[k]["data"]]).reshape(4, 4) for k in tf}
    pose = np.linalg.inv(mat["T_base_link__base_footprint"]) @ mat["T_base_link__os_sensor"]
    return cloud, pose


def _synthetic_scan() -> tuple[Any, Any]:
    from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan

    rng = np.random.default_rng(0)
    boxes = tuple(
        SceneBox(center=(float(x), float(y)), size=(0.8, 0.8, float(h)), porosity=float(p))
        for x, y, h, p in zip(
            rng.uniform(-15, 15, 30),
            rng.uniform(-15, 15, 30),
            rng.uniform(0.3, 2.0, 30),
            rng.choice([0, 1.0], 30),
            strict=True,
        )
    )
    scene = SyntheticScene(slope_deg=5.0, heading=0.4, boxes=boxes)
    return synthetic_scan(scene, rng=rng), scene.sensor_pose


def _floor_keys(cloud: Any, pose: Any, cfg: Any) -> tuple[np.ndarray, int]:
    from pivot_nav.terrain.geometry import Grid, pose_matrix

    m = pose_matrix(pose)
    pts = cloud.xyz[cloud.valid_mask()].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    grid = Grid.centred(m[:2, 3], cfg)
    j = np.floor((pts[:, 0] - grid.origin_x) / grid.resolution).astype(np.int64)
    i = np.floor((pts[:, 1] - grid.origin_y) / grid.resolution).astype(np.int64)
    ok = (i >= 0) & (i < grid.height) & (j >= 0) & (j < grid.width)
    return (i * grid.width + j)[ok], grid.height * grid.width


def _bench(name: str, cloud: Any, pose: Any, runs: int) -> dict[str, float]:
    from pivot_nav.config import GeometryConfig
    from pivot_nav.terrain import assess_geometry

    cfg = GeometryConfig()
    for _ in range(3):  # JIT warm-up (compile or cache load)
        assess_geometry(cloud, pose, cfg)
    keys, ncell = _floor_keys(cloud, pose, cfg)
    times, floors = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        assess_geometry(cloud, pose, cfg)
        times.append(1e3 * (time.perf_counter() - t0))
        t0 = time.perf_counter()
        np.bincount(keys, minlength=ncell)
        floors.append(1e3 * (time.perf_counter() - t0))
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    m = assess_geometry(cloud, pose, cfg)
    peak_mb = (tracemalloc.get_traced_memory()[1] - base) / 2**20
    tracemalloc.stop()
    med, floor = statistics.median(times), statistics.median(floors)
    q1, _, q3 = statistics.quantiles(times, n=4)
    print(
        f"{name:10s} points {len(cloud):6d} used {m.meta['points_used']:6d}  "
        f"median {med:6.2f} ms  IQR {q1:5.2f}-{q3:5.2f}  min {min(times):5.2f}  max {max(times):6.2f}  "
        f"(n={runs})  floor bincount {floor:5.3f} ms  ratio {med / floor:5.1f}x  "
        f"peak extra {peak_mb:5.1f} MB  [target <= {TARGET_MS:.0f} ms, < {TARGET_MB:.0f} MB: "
        f"{'met' if med <= TARGET_MS and peak_mb < TARGET_MB else 'NOT met'}]"
    )
    return {"median_ms": med, "floor_ms": floor, "peak_mb": peak_mb}


def main(argv: list[str] | None = None) -> int:
    """Time the geometric costmap on the sample and synthetic scans; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30, help="timed runs per scan (>= 20)")
    args = parser.parse_args(argv)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # the kernels are serial; keep numba to one core
    scans: list[tuple[str, Any, Any]] = []
    mono = _monoforce_scan()
    if mono is None:
        print("monoforce sample scan not found (set PIVOT_SAMPLE_DATA); synthetic scan only")
    else:
        scans.append(("monoforce", *mono))
    scans.append(("synthetic", *_synthetic_scan()))
    print(f"assess_geometry, 128x1024 scans, 40 m x 40 m grid at 0.2 m, single thread, {os.cpu_count()} CPUs")
    for name, cloud, pose in scans:
        _bench(name, cloud, pose, max(20, args.runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
