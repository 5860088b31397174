"""The teach drive: a scripted operator follows the taught path through everything traversable.

Stoppers are absent (door open, no branch, no manikin), the robot drives at the teach speed
with a pure-pursuit controller, scans are taken every ``scan_spacing_m`` and everything is
recorded into a ROS 2 bag: the calibration data set of ``pivot ground``. Alongside, the
simulated VLM scores the terrain of each distance window, written as a predictions CSV
(columns ``d, power, vibration, slip, simulated``; ``simulated`` is 1 on every row).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config import PivotConfig
from pivot_nav.sim.env import SimEnvironment
from pivot_nav.sim.recorder import BagRecorder, MemoryRecorder, Recorder
from pivot_nav.sim.scenario import Scenario
from pivot_nav.sim.vlm import error_field, region_scores

__all__ = [
    "TeachResult",
    "follow_path",
    "run_teach",
    "teach_predictions",
    "window_answers",
    "window_polygons",
    "write_predictions",
]


@dataclass
class TeachResult:
    """What the teach drive produced."""

    bag: Path | None
    distance_m: float
    duration_s: float
    counts: dict[str, int]
    trajectory: NDArray[np.float64]
    odom_distance: NDArray[np.float64]
    scans: int
    collisions: int
    predictions: list[tuple[float, float, float, float]] = field(default_factory=list)
    predictions_path: Path | None = None

    def summary(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        return {
            "bag": None if self.bag is None else str(self.bag),
            "distance_m": round(self.distance_m, 3),
            "duration_s": round(self.duration_s, 3),
            "messages": dict(self.counts),
            "scans": self.scans,
            "collisions": self.collisions,
            "windows": len(self.predictions),
            "predictions": None if self.predictions_path is None else str(self.predictions_path),
            "predictions_source": "sim-vlm (simulated)",
        }


def _pursuit(
    env: SimEnvironment, s_hint: float, lookahead: float, speed: float
) -> tuple[float, float, float]:
    sc = env.scenario
    x, y, yaw = env.pose
    s, _ = sc.project((x, y))
    s = max(s, s_hint - 1.0)
    tx, ty, _ = sc.pose_at(s + lookahead)
    alpha = math.atan2(ty - y, tx - x) - yaw
    alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
    omega = 2.0 * speed * math.sin(alpha) / lookahead
    v = speed * max(0.3, math.cos(alpha))
    return v, omega, s


def follow_path(
    env: SimEnvironment,
    *,
    speed: float,
    dt: float,
    scan_spacing_m: float | None,
    end_s: float | None = None,
    lookahead: float = 1.5,
    max_time_s: float | None = None,
    min_step_m: float = 0.02,
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Drive ``env`` along its taught path to ``end_s``; returns true xy (N, 2), odom distance (N,), scans.

    The odometry distance is measured as the grounding measures it from the bag's ``/odom``
    (3-D positions, moves shorter than ``min_step_m`` not counted), so the teach predictions'
    windows are the grounding's windows.
    """
    from pivot_nav.grounding.windows import travelled_distance

    sc = env.scenario
    end = sc.length - 0.3 if end_s is None else end_s
    limit = max_time_s if max_time_s is not None else 3.0 * sc.length / speed + 60.0
    traj = [env.true_pose[:2]]
    odom_xyz = [(*env.pose[:2], env.robot.state.z)]
    next_scan = 0.0
    scans = 0
    s = 0.0
    while s < end and env.time_s < limit:
        if scan_spacing_m is not None and env.distance_m >= next_scan:
            env.scan()
            scans += 1
            next_scan += scan_spacing_m
        v, omega, s = _pursuit(env, s, lookahead, speed)
        env.step(v, omega, dt)
        traj.append(env.true_pose[:2])
        odom_xyz.append((*env.pose[:2], env.robot.state.z))
    env.step(0.0, 0.0, 1.0)
    odom_d = travelled_distance(np.asarray(odom_xyz, dtype=np.float64), min_step_m=min_step_m)
    return np.asarray(traj), odom_d, scans


def window_polygons(
    trajectory: NDArray[np.float64],
    odom_distance: NDArray[np.float64],
    cfg: PivotConfig,
) -> Iterator[tuple[float, NDArray[np.float64], float]]:
    """(centre distance, footprint polygon, heading) of each distance window of a drive.

    Windows of ``cfg.sim.predictions_window_m`` every ``cfg.grounding.stride_m`` along the
    odometry distance; the polygon is the strip the robot's width swept over the window's
    trajectory points. Windows with fewer than two points or under 0.2 m of travel are skipped.
    """
    w = cfg.sim.predictions_window_m
    stride = cfg.grounding.stride_m
    half_w = 0.5 * cfg.robot.width
    total = float(odom_distance[-1]) if odom_distance.size else 0.0
    d = w / 2
    while d + w / 2 <= total:
        sel = (odom_distance >= d - w / 2) & (odom_distance <= d + w / 2)
        pts = trajectory[sel]
        if pts.shape[0] >= 2 and np.hypot(*(pts[-1] - pts[0])) > 0.2:
            heading = pts[-1] - pts[0]
            n = np.array([-heading[1], heading[0]]) / np.hypot(*heading)
            poly = np.concatenate([pts + half_w * n, (pts - half_w * n)[::-1]], axis=0)
            yield round(d, 3), poly, math.atan2(float(heading[1]), float(heading[0]))
        d += stride


def window_answers(
    scenario_world: Any,
    trajectory: NDArray[np.float64],
    odom_distance: NDArray[np.float64],
    cfg: PivotConfig,
    *,
    seed: int,
) -> Iterator[tuple[float, tuple[float, float, float], dict[str, NDArray[np.float64]]]]:
    """The simulated VLM's answer about each window of a drive: (d, scores, parts).

    ``parts`` is what :func:`~pivot_nav.sim.vlm.region_scores` fills in (empty for a stopper).
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7117]))
    field = error_field(cfg.sim.vlm, int(seed))  # the closed loop's and `pivot calibrate`'s VLM errs alike
    for d, poly, heading in window_polygons(trajectory, odom_distance, cfg):
        parts: dict[str, NDArray[np.float64]] = {}
        p, v, s, _ = region_scores(
            scenario_world,
            poly,
            rng,
            cfg.sim.vlm,
            mass=cfg.robot.mass,
            heading=heading,
            slope_slip_gain=cfg.sim.response.slope_slip_gain,
            field=field,
            parts=parts,
        )
        yield d, (p, v, s), parts


def teach_predictions(
    scenario_world: Any,
    trajectory: NDArray[np.float64],
    odom_distance: NDArray[np.float64],
    cfg: PivotConfig,
    *,
    seed: int,
) -> list[tuple[float, float, float, float]]:
    """Simulated-VLM (d, power, vibration, slip) for each distance window of a drive."""
    return [
        (d, *scores)
        for d, scores, _ in window_answers(scenario_world, trajectory, odom_distance, cfg, seed=seed)
    ]


def write_predictions(path: str | Path, rows: list[tuple[float, float, float, float]]) -> Path:
    """Write predictions as CSV with columns d, power, vibration, slip, simulated (=1)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="", encoding="utf-8") as fh:
        wr = csv.writer(fh)
        wr.writerow(["d", "power", "vibration", "slip", "simulated"])
        for d, pw, vb, sl in rows:
            wr.writerow([f"{d:.3f}", f"{pw:.4f}", f"{vb:.4f}", f"{sl:.4f}", 1])
    return p


def run_teach(
    scenario: Scenario,
    cfg: PivotConfig | None = None,
    *,
    seed: int = 0,
    bag: str | Path | None = None,
    predictions: str | Path | None = None,
    scan_spacing_m: float | None = None,
    recorder: Recorder | None = None,
) -> TeachResult:
    """Run the teach drive on ``scenario`` (stoppers removed) and record it.

    Args:
        scenario: route or test scenario.
        cfg: configuration (teach speed, control step, LiDAR, rates).
        seed: seed of the drive's noise streams and of the simulated VLM.
        bag: ROS 2 bag directory to write (mcap); None records to memory only.
        predictions: CSV path for the simulated VLM's window predictions (None: not written).
        scan_spacing_m: distance between scans (default ``cfg.sim.scan_spacing_m``).
        recorder: explicit recorder (overrides ``bag``).
    """
    cfg = cfg or PivotConfig()
    world = scenario.teach_world()
    rec: Recorder
    if recorder is not None:
        rec = recorder
    elif bag is not None:
        rec = BagRecorder(bag)
    else:
        rec = MemoryRecorder()
    env = SimEnvironment(scenario, cfg, seed=seed, recorder=rec, world=world)
    try:
        spacing = cfg.sim.scan_spacing_m if scan_spacing_m is None else scan_spacing_m
        traj, odom_d, scans = follow_path(
            env,
            speed=cfg.sim.teach_speed,
            dt=cfg.sim.control_dt,
            scan_spacing_m=spacing,
            min_step_m=cfg.grounding.min_step_m,
        )
    finally:
        rec.close()
    counts = dict(getattr(rec, "counts", {}))
    preds = teach_predictions(world, traj, odom_d, cfg, seed=seed)
    pred_path = write_predictions(predictions, preds) if predictions is not None else None
    return TeachResult(
        bag=None if bag is None or recorder is not None else Path(bag),
        distance_m=env.distance_m,
        duration_s=env.time_s,
        counts=counts,
        trajectory=traj,
        odom_distance=odom_d,
        scans=scans,
        collisions=env.collisions,
        predictions=preds,
        predictions_path=pred_path,
    )
