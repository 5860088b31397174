"""Calibration benchmark: streaming memory and time on an hour-long bag, and many bags on Dask.

1. Writes a one-hour ROS 2 mcap bag: IMU 200 Hz, odometry 50 Hz, battery 10 Hz, commands 20 Hz
   (about 1.04 M messages) and 10 Hz 64 x 1024 PointCloud2 scans (x, y, z, intensity: 1 MiB each)
   for the first ``--scan-minutes`` minutes (60 = the full hour: ~38 GB uncompressed, see below).
2. ``ground`` (read + windows + metrics + fit) in a fresh process: wall time and peak RSS.
3. ``calibrate --dry-run`` (scan lookahead before each window, swept strip, five views rendered
   per window, nothing sent) in a fresh process: wall time and peak RSS.
4. Eight bags of ``--dask-minutes`` minutes of signals each, grounded in one process and on a
   local Dask cluster of 2 worker processes: wall time of each (cluster start-up included and not).

Targets (issue 13): ground peak RSS <= 1.5 GB for the hour with scans; calibrate holds a few
scans at most (its RSS must not grow with the number of scans); Dask faster than one process.

Usage::

    python benchmarks/bench_calibrate.py [--scan-minutes 5] [--dask-minutes 10] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pivot_nav.grounding.synthetic import synthetic_drive
from pivot_nav.io.bags import BagWriter

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_grounding import make_hour  # noqa: E402

RATES = {"imu": 200.0, "odom": 50.0, "battery": 10.0, "cmd": 20.0}
TOPICS = {
    "imu": ("/imu/data", "sensor_msgs/msg/Imu"),
    "odom": ("/odom", "nav_msgs/msg/Odometry"),
    "battery": ("/battery", "sensor_msgs/msg/BatteryState"),
    "cmd": ("/cmd_vel", "geometry_msgs/msg/TwistStamped"),
}


def _templates(ts):
    """One serialised message per type with sentinel values, and the byte offset of each field."""
    T = ts.types
    vec, quat = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="base")
    s = [1001.5 + k for k in range(8)]
    imu = T["sensor_msgs/msg/Imu"](
        header=hdr,
        orientation=quat(x=s[0], y=s[1], z=s[2], w=s[3]),
        orientation_covariance=np.zeros(9),
        angular_velocity=vec(x=0.0, y=0.0, z=0.0),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=s[4], y=s[5], z=s[6]),
        linear_acceleration_covariance=np.zeros(9),
    )
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=s[0], y=s[1], z=s[2]),
        orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
    )
    tw = T["geometry_msgs/msg/Twist"](linear=vec(x=s[3], y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0))
    odom = T["nav_msgs/msg/Odometry"](
        header=hdr,
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36)),
    )
    bat = T["sensor_msgs/msg/BatteryState"](
        header=hdr,
        voltage=np.float32(s[0]),
        temperature=25.0,
        current=np.float32(s[1]),
        charge=0.0,
        capacity=0.0,
        design_capacity=0.0,
        percentage=0.8,
        power_supply_status=2,
        power_supply_health=1,
        power_supply_technology=3,
        present=True,
        cell_voltage=np.zeros(0, np.float32),
        cell_temperature=np.zeros(0, np.float32),
        location="",
        serial_number="",
    )
    cmd = T["geometry_msgs/msg/TwistStamped"](header=hdr, twist=tw)
    out = {}
    for name, msg, fields in (
        (
            "imu",
            imu,
            {
                "qx": (s[0], "<f8"),
                "qy": (s[1], "<f8"),
                "qz": (s[2], "<f8"),
                "qw": (s[3], "<f8"),
                "ax": (s[4], "<f8"),
                "ay": (s[5], "<f8"),
                "az": (s[6], "<f8"),
            },
        ),
        ("odom", odom, {"x": (s[0], "<f8"), "y": (s[1], "<f8"), "z": (s[2], "<f8"), "u_odo": (s[3], "<f8")}),
        ("battery", bat, {"voltage": (s[0], "<f4"), "current": (s[1], "<f4")}),
        ("cmd", cmd, {"u_cmd": (s[3], "<f8")}),
    ):
        raw = bytes(ts.serialize_cdr(msg, TOPICS[name][1]))
        offs = {f: (raw.index(np.array(v, dtype=dt).tobytes()), dt) for f, (v, dt) in fields.items()}
        out[name] = (np.frombuffer(raw, np.uint8), offs)
    return out


def _matrix(template, offs, t, cols):
    """(N, size) serialised messages: the template with stamps and fields patched in (numpy)."""
    mat = np.repeat(template[None, :], len(t), axis=0)
    sec = np.floor(t).astype(np.uint32)
    nsec = np.round((t - np.floor(t)) * 1e9).clip(0, 999_999_999).astype(np.uint32)
    mat[:, 4:8] = sec.view(np.uint8).reshape(-1, 4)
    mat[:, 8:12] = nsec.view(np.uint8).reshape(-1, 4)
    for f, (off, dt) in offs.items():
        size = np.dtype(dt).itemsize
        mat[:, off : off + size] = np.ascontiguousarray(cols[f], dtype=dt).view(np.uint8).reshape(-1, size)
    return mat


def _scan_message(ts, rng):
    from pivot_nav.cloud import PointCloud
    from pivot_nav.cloud.ros import encode_pointcloud2

    rings, cols = 64, 1024
    el = np.deg2rad(np.linspace(-22.5, 22.5, rings))[:, None]
    az = np.linspace(np.pi, -np.pi, cols, endpoint=False)[None, :]
    r = np.clip(1.0 / np.maximum(np.sin(-el + 1e-3), 0.02), 1, 60) * (
        1 + 0.01 * rng.standard_normal((rings, cols))
    )
    xyz = np.stack([r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)], -1).reshape(
        -1, 3
    )
    cloud = PointCloud(
        xyz=xyz.astype(np.float32),
        intensity=rng.uniform(0, 1000, rings * cols).astype(np.float32),
        shape=(rings, cols),
    )
    return np.frombuffer(
        bytes(
            ts.serialize_cdr(
                encode_pointcloud2(cloud, ts, stamp_ns=1, frame_id="os_sensor"), "sensor_msgs/msg/PointCloud2"
            )
        ),
        np.uint8,
    ).copy()


def write_bag(path: Path, *, seconds: float, scan_seconds: float, seed: int = 1) -> dict[str, int]:
    """The drive of ``make_hour`` cut to ``seconds``, with scans for the first ``scan_seconds``."""
    patches = make_hour(seed)
    sig = synthetic_drive(patches, noise=0.05, seed=seed, rates_hz=RATES, t0=1_700_000_000.0)
    counts: dict[str, int] = {}
    with BagWriter(path, storage="mcap") as w:
        tmpl = _templates(w.typestore)
        streams = []
        for name in ("imu", "odom", "battery", "cmd"):
            s = sig.get(name)
            assert s is not None
            keep = s.t < s.t[0] + seconds
            cols = {c: s.col(c)[keep] for c in s.columns}
            if name == "odom":
                cols["z"] = np.zeros(int(keep.sum()))
            mat = _matrix(*tmpl[name], s.t[keep], cols)
            streams.append((s.t[keep], np.full(int(keep.sum()), len(streams)), mat))
            counts[TOPICS[name][0]] = int(keep.sum())
        t0 = float(sig.odom.t[0])
        scan_t = t0 + np.arange(0.05, scan_seconds, 0.1)
        scan = _scan_message(w.typestore, np.random.default_rng(seed))
        counts["/ouster/points"] = len(scan_t)
        t_all = np.concatenate([s[0] for s in streams] + [scan_t])
        kind = np.concatenate([s[1] for s in streams] + [np.full(len(scan_t), 4)])
        index = np.concatenate([np.arange(len(s[0])) for s in streams] + [np.arange(len(scan_t))])
        order = np.argsort(t_all, kind="stable")
        names = [
            *(TOPICS[n] for n in ("imu", "odom", "battery", "cmd")),
            ("/ouster/points", "sensor_msgs/msg/PointCloud2"),
        ]
        for j in order:
            k, i, t = int(kind[j]), int(index[j]), float(t_all[j])
            if k == 4:
                sec, nsec = int(t), round((t - int(t)) * 1e9)
                scan[4:8] = np.frombuffer(np.uint32(sec).tobytes(), np.uint8)
                scan[8:12] = np.frombuffer(np.uint32(min(nsec, 999_999_999)).tobytes(), np.uint8)
                raw = scan.tobytes()
            else:
                raw = streams[k][2][i].tobytes()
            w.write_raw(names[k][0], names[k][1], round(t * 1e9), raw)
    return counts


def _child(code: str) -> tuple[float, float, dict]:
    """Run ``code`` in a fresh Python; (wall s, peak RSS MB of that process, its JSON output)."""
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(proc.stderr[-3000:])
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    return wall, out.pop("peak_kb") / 1024.0, out


# The child's own high-water mark: VmHWM belongs to the process image, whereas Linux carries
# ru_maxrss over from the forked parent across exec (a large parent would be measured instead).
_PEAK = """
import resource
try:
    _peak = next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("VmHWM:"))
except (OSError, StopIteration):
    _peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
"""

GROUND = """
import json, warnings
warnings.simplefilter("ignore")
from pivot_nav.grounding import read_signals, ground
res = ground(read_signals({bag!r}))
{peak}
dist = res.windows.total_distance_m
print(json.dumps({{"windows": len(res.windows), "distance_m": dist, "peak_kb": _peak}}))
"""

CALIBRATE = """
import json, warnings
warnings.simplefilter("ignore")
from pivot_nav.calibration import calibrate
from pivot_nav.config import PivotConfig
cfg = PivotConfig()
cfg.semantic.cache = False
run = calibrate([{bag!r}], None, cfg, dry_run=True)
{peak}
print(json.dumps({{**run.counts(), "peak_kb": _peak}}))
"""


def _warm() -> None:
    """What this process already did before timing: imports and one small grounding."""
    from pivot_nav.grounding import ground
    from pivot_nav.grounding.synthetic import Patch

    ground(synthetic_drive([Patch(6, 300, 0.5, 0.1)]))


def bench_dask(root: Path, minutes: float) -> None:
    from pivot_nav.config import GroundingConfig
    from pivot_nav.grounding.fanout import map_bags
    from pivot_nav.grounding.pipeline import MeasureBag, fit

    first = root / "dask0"
    write_bag(first, seconds=60 * minutes, scan_seconds=0.0, seed=2)
    bags = [first]
    for k in range(1, 8):
        shutil.copytree(first, root / f"dask{k}")
        bags.append(root / f"dask{k}")
    cfg = GroundingConfig()
    task = MeasureBag(cfg)
    _warm()
    load = os.getloadavg()[0]
    t = time.perf_counter()
    one = fit([o.result for o in map_bags(task, bags)], cfg)
    one_s = time.perf_counter() - t
    from dask.distributed import Client, LocalCluster

    t = time.perf_counter()
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        started = time.perf_counter() - t
        client.run(_warm)  # imports and numba's cached kernels in each worker, as in this process
        warmed = time.perf_counter() - t
        t1 = time.perf_counter()
        outcomes = map_bags(task, bags, scheduler=cluster.scheduler_address)
        two = fit([o.result for o in outcomes], cfg)
        run_s = time.perf_counter() - t1
    total = time.perf_counter() - t
    same = one.summary()["weights"] == two.summary()["weights"] and len(one.windows) == len(two.windows)
    n_msgs = sum(
        int(o.result.sources[s]["count"]) for o in outcomes for s in ("imu", "odom", "battery", "cmd")
    )
    print(
        f"dask, 8 bags x {minutes:g} min ({n_msgs / 1e6:.2f} M messages): one process {one_s:.1f} s; "
        f"2 workers {run_s:.1f} s ({one_s / run_s:.2f}x), {total:.1f} s with the cluster start-up "
        f"({started:.1f} s) and worker warm-up ({warmed - started:.1f} s); same calibration: {same}; "
        f"load average before: {load:.1f} on {os.cpu_count()} cores"
    )


def main() -> None:
    """Run the benchmark and print the figures."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scan-minutes", type=float, default=5.0, help="Minutes of 10 Hz 64x1024 scans.")
    ap.add_argument("--hours", type=float, default=1.0, help="Hours of signals.")
    ap.add_argument("--dask-minutes", type=float, default=10.0, help="Minutes of signals per Dask bag.")
    ap.add_argument("--keep", type=Path, default=None, help="Folder to keep the bags in.")
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    root = args.keep or Path(tempfile.mkdtemp(prefix="bench-calibrate-"))
    root.mkdir(parents=True, exist_ok=True)
    bag = root / "hour_scans"
    try:
        t = time.perf_counter()
        if not bag.exists():
            counts = write_bag(bag, seconds=3600.0 * args.hours, scan_seconds=60.0 * args.scan_minutes)
            size = sum(f.stat().st_size for f in bag.iterdir()) / 1e9
            print(
                f"wrote {bag.name}: {sum(counts.values()) / 1e6:.2f} M messages ({counts['/ouster/points']} "
                f"scans), {size:.2f} GB on disk, in {time.perf_counter() - t:.0f} s"
            )
        wall, rss, out = _child(GROUND.format(bag=str(bag), peak=_PEAK))
        print(
            f"ground     : {out['windows']} windows over {out['distance_m']:.0f} m in {wall:.1f} s, "
            f"peak RSS {rss:.0f} MB (target <= 1500 MB)"
        )
        if args.scan_minutes > 0:
            wall, rss, out = _child(CALIBRATE.format(bag=str(bag), peak=_PEAK))
            print(
                f"calibrate  : --dry-run, {out['queries']} queries rendered (five views each) of "
                f"{out['windows']} windows in {wall:.1f} s, peak RSS {rss:.0f} MB"
            )
        if not args.no_dask:
            bench_dask(root, args.dask_minutes)
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
