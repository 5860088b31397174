"""Benchmark: ``assess_geometry`` and the local map on organised Ouster-like scans, single thread.

Cases: the monoforce forest scan (128 x 1024, when the sample data is present) and a
synthetic scan of the same size on the default 40 m x 40 m grid at 0.2 m; and the closed-loop
simulator's tick, a simulated woods scan of 64 x 1024 and 64 x 512 on its 30 m x 30 m grid
(``pivot sim`` defaults). After JIT warm-up, >= 20 runs each, timed both as wall time
(``perf_counter``) and as CPU time (``thread_time`` of the calling thread, where the serial
kernels run: the machine may be shared, and ``process_time`` would also count the simulator's
idle ray-marching worker threads). Printed beside a floor measured in the same runs (one
``np.bincount`` over the same points' cell keys) and the ratio, the median time of each
stage (``Costmap.meta["stages_ms"]``) and the peak extra memory of one call (tracemalloc, numba allocations
included). Target: median <= 10 ms, memory < 100 MB. Nothing is asserted.

The local map (``terrain.LocalMap``): the same scans through ``single_scan_map`` (one scan
with its rays traced), and the fused update on a drive of simulated woods scans, 64 x 1024 and
128 x 1024 on the default 40 m x 40 m grid, 0.5 m apart (a keyframe every other scan): each
update timed after the window has filled, beside the single-scan ``assess_geometry`` of the
same scans and the floor. Targets: 10 ms (64 x 1024), 20 ms (128 x 1024). ``--reference`` also
times the straightforward update (``LocalMap._reference``: the union re-binned by ``bin_scan``,
numpy masks; the same maps) on the same drive.

Beside each fused update: the cells the ray walks entered (``meta["ray_cells"]``), the ray
stage's time per cell, and the walk floor: the same number of cells at the cost of a bare
cell-exact step measured in the same process (:func:`_bare_walk`: each return's 2-D
Amanatides-Woo walk with a float32 table read per cell, no band test, no counter), the least
that any tracer entering those cells one by one spends.

The fused update is then timed with its ray walks on ``--ray-threads`` threads
(``geometry.ray_threads``; default: every CPU, 1 skips it) against one thread, paired on the
same drive (:func:`_bench_threads`), wall time only (the calling thread's CPU time leaves the
other threads out); the maps are the same on any number.

``--bundle-sweep`` times the fused update against ``geometry.ray_bundle_m`` instead (see
:func:`_bundle_sweep`).

Run: ``python benchmarks/bench_costmap.py [--runs N] [--no-fused] [--reference] [--ray-threads N]
[--bundle-sweep]``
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

from figures import figure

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


def _sim_scans() -> list[tuple[str, Any, Any, dict[str, float]]]:
    """Woods-segment scans of the closed-loop simulator (64 x 1024 and 64 x 512), if it imports."""
    try:
        from pivot_nav.config import PivotConfig
        from pivot_nav.sim.env import SimEnvironment
        from pivot_nav.sim.scenario import make_route
    except ImportError as exc:  # the simulator is optional for this benchmark
        print(f"simulator not importable ({exc}); simulated scans skipped")
        return []
    out: list[tuple[str, Any, Any, dict[str, float]]] = []
    grid = {"size_x": 30.0, "size_y": 30.0}
    for columns in (1024, 512):
        sim = {"lidar_rings": 64, "lidar_columns": columns}
        cfg = PivotConfig.model_validate({"sim": sim, "geometry": grid})
        env = SimEnvironment(make_route(0, "woods", cfg), cfg, seed=0)
        env.reset()
        out.append((f"sim 64x{columns}", env.scan(record=False), env.sensor_pose(), grid))
    return out


def _floor_keys(cloud: Any, pose: Any, cfg: Any) -> tuple[np.ndarray, int]:
    from pivot_nav.terrain.geometry import Grid, pose_matrix

    m = pose_matrix(pose)
    pts = cloud.xyz[cloud.valid_mask()].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    grid = Grid.centred(m[:2, 3], cfg)
    j = np.floor((pts[:, 0] - grid.origin_x) / grid.resolution).astype(np.int64)
    i = np.floor((pts[:, 1] - grid.origin_y) / grid.resolution).astype(np.int64)
    ok = (i >= 0) & (i < grid.height) & (j >= 0) & (j < grid.width)
    return (i * grid.width + j)[ok], grid.height * grid.width


def _bare_walk_kernel() -> Any:
    """The bare walk (compiled on first use): every return's cell-exact 2-D walk from the sensor
    to it or to the grid's edge, with the tracer's own set-up and step
    (``raykernels._dda_start`` / ``_dda_step``), reading one float32 per cell; returns (cells,
    checksum)."""
    import math

    from numba import njit

    from pivot_nav.terrain.raykernels import _dda_start, _dda_step

    @njit(cache=False)
    def walk(
        pts: np.ndarray, sx: float, sy: float, ox: float, oy: float, res: float, h: int, w: int,
        table: np.ndarray,
    ) -> tuple[int, float]:  # fmt: skip
        ci0 = math.floor((sy - oy) / res)
        cj0 = math.floor((sx - ox) / res)
        cells = 0
        acc = 0.0
        for k in range(pts.shape[0]):
            ci, cj, c = ci0, cj0, ci0 * w + cj0
            step_j, step_i, step_c, t_dx, t_dy, t_mx, t_my = _dda_start(
                pts[k, 0] - sx, pts[k, 1] - sy, ci, cj, sx, sy, ox, oy, res, w
            )
            while True:
                acc += table[c]
                cells += 1
                if min(t_mx, t_my) >= 1.0:
                    break
                inside, c, ci, cj, t_mx, t_my = _dda_step(
                    c, ci, cj, t_mx, t_my, t_dx, t_dy, step_j, step_i, step_c, h, w
                )
                if not inside:
                    break
        return cells, acc

    return walk


def _bare_walk(scans: list[tuple[Any, Any]], walk: Any) -> float:
    """Nanoseconds per cell of :func:`_bare_walk_kernel` over the drive's returns (median of the
    scans, CPU time; the 40 m x 40 m grid at 0.2 m round each scan's sensor)."""
    from pivot_nav.config import GeometryConfig
    from pivot_nav.terrain.geometry import Grid, pose_matrix

    cfg = GeometryConfig()
    per_cell = []
    for cloud, pose in scans:
        m = pose_matrix(pose)
        pts = cloud.xyz[cloud.valid_mask()].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
        grid = Grid.centred(m[:2, 3], cfg)
        table = np.zeros(grid.height * grid.width, np.float32)
        lattice = (grid.origin_x, grid.origin_y, grid.resolution, grid.height, grid.width)
        args = (m[0, 3], m[1, 3], *lattice, table)
        walk(pts[:10], *args)
        c0 = time.thread_time()
        cells, _ = walk(pts, *args)
        per_cell.append(1e9 * (time.thread_time() - c0) / max(cells, 1))
    return statistics.median(per_cell)


def _bench(name: str, cloud: Any, pose: Any, grid: dict[str, float], runs: int) -> dict[str, float]:
    from pivot_nav.config import GeometryConfig
    from pivot_nav.terrain import assess_geometry

    cfg = GeometryConfig(**grid)
    for _ in range(3):  # JIT warm-up (compile or cache load)
        assess_geometry(cloud, pose, cfg)
    keys, ncell = _floor_keys(cloud, pose, cfg)
    wall, cpu, floor_wall, floor_cpu = [], [], [], []
    stages: dict[str, list[float]] = {}
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.thread_time()
        m = assess_geometry(cloud, pose, cfg)
        t1, c1 = time.perf_counter(), time.thread_time()
        np.bincount(keys, minlength=ncell)
        t2, c2 = time.perf_counter(), time.thread_time()
        wall.append(1e3 * (t1 - t0))
        cpu.append(1e3 * (c1 - c0))
        floor_wall.append(1e3 * (t2 - t1))
        floor_cpu.append(1e3 * (c2 - c1))
        for stage, ms in m.meta.get("stages_ms", {}).items():
            stages.setdefault(stage, []).append(ms)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    m = assess_geometry(cloud, pose, cfg)
    peak_mb = (tracemalloc.get_traced_memory()[1] - base) / 2**20
    tracemalloc.stop()
    med = statistics.median
    w, c = med(wall), med(cpu)
    fw, fc = med(floor_wall), med(floor_cpu)
    q1, _, q3 = statistics.quantiles(wall, n=4)
    cq1, _, cq3 = statistics.quantiles(cpu, n=4)
    shape = "x".join(str(v) for v in cloud.shape) if cloud.shape else str(len(cloud))
    size = f"{cfg.size_x:g}x{cfg.size_y:g} m"
    met = "met" if w <= TARGET_MS and peak_mb < TARGET_MB else "NOT met"
    cpu_met = "met" if c <= TARGET_MS else "NOT met"
    print(
        f"{name:16s} {shape:>8s} {size:>9s}  used {m.meta['points_used']:6d} "
        f"cells {m.meta.get('cells_observed', 0):5d}  (n={runs})\n"
        f"    wall median {w:6.2f} ms  IQR {q1:5.2f}-{q3:5.2f}  min {min(wall):5.2f}  max {max(wall):6.2f}  "
        f"floor {fw:5.3f} ms  ratio {w / fw:5.1f}x  [target <= {TARGET_MS:.0f} ms: {met}]\n"
        f"    cpu  median {c:6.2f} ms  IQR {cq1:5.2f}-{cq3:5.2f}  min {min(cpu):5.2f}  max {max(cpu):6.2f}  "
        f"floor {fc:5.3f} ms  ratio {c / max(fc, 1e-9):5.1f}x  [target: {cpu_met}]\n"
        f"    peak extra {peak_mb:5.1f} MB [< {TARGET_MB:.0f} MB]"
    )
    if stages:
        print("    stages (wall median ms): " + "  ".join(f"{k} {med(v):.2f}" for k, v in stages.items()))
    return {"median_ms": w, "cpu_ms": c, "floor_ms": fw, "floor_cpu_ms": fc, "peak_mb": peak_mb}


def _drive_scans(rings: int, n: int) -> list[tuple[Any, Any]] | None:
    """``n`` woods scans 0.5 m apart along the route (64 or 128 rings x 1024), or None."""
    try:
        from pivot_nav.config import PivotConfig
        from pivot_nav.sim.env import SimEnvironment
        from pivot_nav.sim.scenario import make_route
    except ImportError:
        return None
    cfg = PivotConfig.model_validate({"sim": {"lidar_rings": rings, "lidar_columns": 1024}})
    env = SimEnvironment(make_route(0, "woods", cfg), cfg, seed=0)
    env.reset()
    out = []
    for k in range(n):
        env.teleport_along_path(5.0 + 0.5 * k)
        out.append((env.scan(record=False), env.sensor_pose()))
    return out


def _bench_fused(
    name: str,
    scans: list[tuple[Any, Any]],
    runs: int,
    target_ms: float,
    reference: bool = False,
) -> dict[str, float]:
    from pivot_nav.config import GeometryConfig
    from pivot_nav.terrain import LocalMap, assess_geometry, single_scan_map

    cfg = GeometryConfig()
    warm = 2 * cfg.accumulate_scans  # keyframes every other scan: the window is full after this
    for cloud, pose in scans[:3]:
        assess_geometry(cloud, pose, cfg)
        single_scan_map(cloud, pose, cfg)
    local = LocalMap(cfg)
    local._reference = reference  # the straightforward update (the same maps), to compare
    fused, fused_cpu, single, single_cpu, rays1, floor, remembered = [], [], [], [], [], [], []
    walked: list[int] = []
    stages: dict[str, list[float]] = {}
    stages_cpu: dict[str, list[float]] = {}
    for k, (cloud, pose) in enumerate(scans):
        t0, c0 = time.perf_counter(), time.thread_time()
        m = local.update(cloud, pose, t_s=0.5 * k)
        t1, c1 = time.perf_counter(), time.thread_time()
        if k < warm:
            continue
        c1 = time.thread_time()
        assess_geometry(cloud, pose, cfg)
        t2, c2 = time.perf_counter(), time.thread_time()
        single_scan_map(cloud, pose, cfg)
        t3 = time.perf_counter()
        keys, ncell = _floor_keys(cloud, pose, cfg)
        t4 = time.perf_counter()
        np.bincount(keys, minlength=ncell)
        t5 = time.perf_counter()
        fused.append(1e3 * (t1 - t0))
        fused_cpu.append(1e3 * (c1 - c0))
        single.append(1e3 * (t2 - t1))
        single_cpu.append(1e3 * (c2 - c1))
        rays1.append(1e3 * (t3 - t2))
        floor.append(1e3 * (t5 - t4))
        remembered.append(m.meta["points_remembered"])
        walked.append(m.meta["ray_cells"])
        for stage, ms in m.meta["stages_ms"].items():
            stages.setdefault(stage, []).append(ms)
        for stage, ms in m.meta["stages_cpu_ms"].items():
            stages_cpu.setdefault(stage, []).append(ms)
        if len(fused) >= runs:
            break
    med = statistics.median
    w = med(fused)
    held = med(fused_cpu)  # the target is held to the CPU time: the machine may be shared
    met = "met" if held <= target_ms else "NOT met"
    figure(
        f"{name}: fused update, median (cpu, one thread)",
        round(held, 2),
        "ms",
        target=f"<= {target_ms:.0f} ms",
        met=held <= target_ms,
    )
    print(
        f"{name:16s} fused update (n={len(fused)}, {local.keyframes} keyframes, "
        f"{med(remembered):.0f} points remembered)\n"
        f"    wall median {w:6.2f} ms  min {min(fused):5.2f}  max {max(fused):6.2f}  cpu median "
        f"{med(fused_cpu):6.2f} ms  min {min(fused_cpu):5.2f}  "
        f"[target <= {target_ms:.0f} ms: {met}]\n"
        f"    single scan: assess_geometry {med(single):6.2f} ms (cpu {med(single_cpu):6.2f} ms), with rays "
        f"(single_scan_map) {med(rays1):6.2f} ms; floor {med(floor):5.3f} ms"
    )
    print("    stages (wall median ms): " + "  ".join(f"{k} {med(v):.2f}" for k, v in stages.items()))
    print("    stages (cpu median ms):  " + "  ".join(f"{k} {med(v):.2f}" for k, v in stages_cpu.items()))
    ns_bare = _bare_walk(scans[warm : warm + 5], _bare_walk_kernel())
    cells, rays_ms = med(walked), med(stages_cpu["rays"])
    print(
        f"    ray cells walked {cells:.0f} per update: ray stage {1e6 * rays_ms / cells:.1f} ns a cell; "
        f"bare walk {ns_bare:.1f} ns a cell, so the walk floor is {1e-6 * cells * ns_bare:.2f} ms"
    )
    return {
        "fused_ms": w,
        "fused_cpu_ms": med(fused_cpu),
        "single_ms": med(single),
        "single_cpu_ms": med(single_cpu),
        "rays_single_ms": med(rays1),
        "floor_ms": med(floor),
        "ray_cells": cells,
        "walk_floor_ms": 1e-6 * cells * ns_bare,
    }


def _bench_threads(
    name: str, scans: list[tuple[Any, Any]], runs: int, target_ms: float, threads: int
) -> None:
    """The fused update with its ray walks on one thread and on ``threads``, paired: two maps
    fed the same drive, the two updates of each scan run back to back (in turn first), so that a
    shared machine's changing speed falls on both alike. Wall times (the calling thread's CPU
    time leaves the other threads out)."""
    from pivot_nav.config import GeometryConfig
    from pivot_nav.terrain import LocalMap

    maps = {n: LocalMap(GeometryConfig(ray_threads=n)) for n in (1, threads)}
    warm = 2 * GeometryConfig().accumulate_scans
    wall: dict[int, list[float]] = {1: [], threads: []}
    rays: dict[int, list[float]] = {1: [], threads: []}
    for k, (cloud, pose) in enumerate(scans[: warm + runs]):
        for n in (1, threads) if k % 2 else (threads, 1):
            t0 = time.perf_counter()
            m = maps[n].update(cloud, pose, t_s=0.5 * k)
            t1 = time.perf_counter()
            if k >= warm:
                wall[n].append(1e3 * (t1 - t0))
                rays[n].append(m.meta["stages_ms"]["rays"])
    med = statistics.median
    w1, wn = med(wall[1]), med(wall[threads])
    ratio = med([b / a for a, b in zip(rays[1], rays[threads], strict=True)])
    met = wn <= target_ms
    figure(
        f"{name}: fused update, median (wall, ray walks on {threads} threads)",
        round(wn, 2),
        "ms",
        target=f"<= {target_ms:.0f} ms",
        met=met,
        note=f"1 thread in the same runs {w1:.2f} ms",
    )
    print(
        f"{name:16s} fused update, ray walks on 1 and {threads} threads, paired (n={len(wall[1])})\n"
        f"    wall median {w1:6.2f} ms (1 thread)  {wn:6.2f} ms ({threads} threads)  "
        f"[target <= {target_ms:.0f} ms: {'met' if met else 'NOT met'}]\n"
        f"    ray stage median {med(rays[1]):6.2f} ms (1)  {med(rays[threads]):6.2f} ms ({threads}); "
        f"paired ratio median {ratio:.3f}"
    )


def _bundle_sweep(radii: list[float], runs: int) -> None:
    """``geometry.ray_bundle_m`` against the fused update's CPU time and the maps it changes,
    on the drive of :func:`_bench_fused` (64 and 128 rings): for each radius, the median CPU
    time of the update and of its ray stage after the window has filled, and how far the
    maps move from those of radius 0 (every ray walked whole) over the same updates: the
    median and 99th percentile of |solid factor change| over cells with a value in both, the
    share of those cells moving more than 0.05, and the lethal cells that differ."""
    from pivot_nav.config import GeometryConfig
    from pivot_nav.terrain import LocalMap

    for rings in (64, 128):
        drive = _drive_scans(rings, 12 + runs)
        if drive is None:
            print("simulator not importable: bundle sweep skipped")
            return
        maps: dict[float, list[Any]] = {}
        print(f"ray_bundle_m sweep, sim {rings}x1024 drive (n={runs} updates after the window filled)")
        for r in [0.0, *radii]:
            cfg = GeometryConfig(ray_bundle_m=r)
            local = LocalMap(cfg)
            cpu, rays, out = [], [], []
            for k, (cloud, pose) in enumerate(drive):
                m = local.update(cloud, pose, t_s=0.5 * k)
                if k >= 2 * cfg.accumulate_scans:
                    cpu.append(m.meta["cpu_ms"])
                    rays.append(m.meta["stages_cpu_ms"]["rays"])
                    out.append((m.solid_factor.copy(), m.lethal.copy()))
                    if len(out) >= runs:
                        break
            maps[r] = out
            med_cpu, med_rays = statistics.median(cpu), statistics.median(rays)
            line = f"    {r:4.1f} m: update cpu {med_cpu:6.2f} ms  rays {med_rays:6.2f} ms"
            if r > 0.0:
                pairs = list(zip(maps[0.0], out, strict=True))
                both = [(a[0], b[0], np.isfinite(a[0]) & np.isfinite(b[0])) for a, b in pairs]
                d = np.concatenate([np.abs(x - y)[ok] for x, y, ok in both])
                lethal = sum(int((a[1] != b[1]).sum()) for a, b in pairs) / len(out)
                line += (
                    f"  |d solid| median {np.median(d):.4f} p99 {np.percentile(d, 99):.3f}"
                    f"  > 0.05: {100 * (d > 0.05).mean():4.1f} %  lethal cells differing {lethal:.1f} per map"
                )
            print(line)


def main(argv: list[str] | None = None) -> int:
    """Time the geometric costmap on the sample, synthetic and simulated scans; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30, help="timed runs per scan (>= 20)")
    parser.add_argument("--no-fused", action="store_true", help="skip the local map's fused update")
    parser.add_argument(
        "--reference",
        action="store_true",
        help="time the local map's straightforward update (re-binning the union; the same maps) too",
    )
    parser.add_argument(
        "--ray-threads",
        type=int,
        default=os.cpu_count() or 1,
        help="also time the fused update with its ray walks on N threads (default: every CPU; 1 skips)",
    )
    parser.add_argument(
        "--bundle-sweep",
        action="store_true",
        help="only sweep geometry.ray_bundle_m on the drive (time against the maps it changes)",
    )
    args = parser.parse_args(argv)
    threads = max(1, args.ray_threads)
    # The kernels are serial but for the threaded ray walks: numba gets the threads they use.
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    if args.bundle_sweep:
        _bundle_sweep([2.0, 3.0, 4.0, 5.0, 6.0, 8.0], max(20, args.runs))
        return 0  # the kernels are serial; keep numba to one core
    default = {"size_x": 40.0, "size_y": 40.0}
    scans: list[tuple[str, Any, Any, dict[str, float]]] = []
    mono = _monoforce_scan()
    if mono is None:
        print("monoforce sample scan not found (set PIVOT_SAMPLE_DATA); synthetic scan only")
    else:
        scans.append(("monoforce", *mono, default))
    scans.append(("synthetic", *_synthetic_scan(), default))
    scans.extend(_sim_scans())
    print(f"assess_geometry at 0.2 m, single thread, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}")
    for name, cloud, pose, grid in scans:
        _bench(name, cloud, pose, grid, max(20, args.runs))
    if args.no_fused:
        return 0
    print(
        "local map (terrain.LocalMap) on the default 40 m x 40 m grid at 0.2 m, single thread"
        + (f"; then its ray walks on {threads} threads" if threads > 1 else "")
    )
    runs = max(20, args.runs)
    for rings, target in ((64, 10.0), (128, 20.0)):
        drive = _drive_scans(rings, 12 + runs)
        if drive is None:
            print("simulator not importable: fused update skipped")
            break
        _bench_fused(f"sim {rings}x1024", drive, runs, target)
        if args.reference:
            _bench_fused(f"sim {rings}x1024 reference", drive, runs, target, reference=True)
        if threads > 1:
            _bench_threads(f"sim {rings}x1024", drive, runs, target, threads)
    return 0


if __name__ == "__main__":
    sys.exit(main())
