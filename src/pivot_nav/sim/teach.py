"""The teach drive: a scripted operator follows the taught path through everything traversable.

Stoppers are absent (door open, no branch, no manikin), the robot drives at the teach speed
with a pure-pursuit controller, scans are taken every ``scan_spacing_m`` and everything is
recorded into a ROS 2 bag: the calibration data set of ``pivot ground``. Alongside, the
simulated VLM scores each distance window from the returns of a scan taken before it
(:class:`WindowScans`), written as a predictions CSV (columns ``d, power, vibration, slip,
simulated``; ``simulated`` is 1 on every row).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config import PivotConfig
from pivot_nav.errors import ConfigError
from pivot_nav.sim.env import SimEnvironment, lidar_rig, matrix_to_pose6
from pivot_nav.sim.recorder import BagRecorder, MemoryRecorder, Recorder
from pivot_nav.sim.scenario import Scenario
from pivot_nav.sim.vlm import error_field, evidence_scores
from pivot_nav.transforms import pose_to_matrix, to_frame2d

__all__ = [
    "TeachResult",
    "TeachSimAssessor",
    "WindowScans",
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


class WindowScans:
    """Scans along a drive for the queries about its windows: the simulated VLM sees only them.

    A window centred at odometry distance ``d`` is asked about from the scan of the drive
    taken ``cfg.calibration.lookahead_m`` before its start, as ``pivot calibrate`` shows the VLM
    a recorded drive (scans every ``cfg.sim.scan_spacing_m`` from the drive's start, level,
    the LiDAR mounted as in the closed loop; the first windows get the first scan), with the
    window's strip as the ROI: a :class:`~pivot_nav.semantic.Query` as the navigator sends.
    """

    def __init__(
        self,
        world: Any,
        trajectory: NDArray[np.float64],
        odom_distance: NDArray[np.float64],
        cfg: PivotConfig,
        *,
        seed: int,
    ) -> None:
        self.world, self.cfg = world, cfg
        self.traj = np.asarray(trajectory, dtype=np.float64).reshape(-1, 2)
        self.dist = np.asarray(odom_distance, dtype=np.float64).reshape(-1)
        self.lidar, self._mount = lidar_rig(cfg)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7118]))
        self.lookback = float(cfg.calibration.lookahead_m)
        self.spacing = float(cfg.sim.scan_spacing_m)

    def pose_at(self, d: float) -> tuple[float, float, float]:
        """(x, y, yaw) of the drive at odometry distance ``d`` (yaw along the motion there)."""

        def at(s: float) -> NDArray[np.float64]:
            return np.array([np.interp(s, self.dist, self.traj[:, k]) for k in (0, 1)])

        d = float(np.clip(d, self.dist[0], self.dist[-1]))
        x, y = (float(v) for v in at(d))
        ahead = min(d + 0.5, float(self.dist[-1]))
        dx, dy = (float(v) for v in at(ahead) - at(max(ahead - 1.0, float(self.dist[0]))))
        return x, y, math.atan2(dy, dx) if dx or dy else 0.0

    def query(self, d: float, polygon: NDArray[np.float64]) -> Any:
        """The query about the window centred at ``d`` (world ``polygon``): only the columns of
        the revolution the window lies in are rendered (the ROI's returns are the same)."""
        k = max(0, math.floor((d - 0.5 * self.cfg.sim.predictions_window_m - self.lookback) / self.spacing))
        return self.query_from(self.pose_at(k * self.spacing), polygon)

    def query_from(self, pose: tuple[float, float, float], polygon: NDArray[np.float64]) -> Any:
        """A query about the world ``polygon`` from a scan at ``pose`` (x, y, yaw), level on the
        ground there, of the revolution's columns the polygon lies in."""
        from pivot_nav.navigation.roi import robot_frame_cloud
        from pivot_nav.semantic import Query

        ground = float(self.world.ground_height_at(np.array([pose[:2]]))[0])
        sensor = pose_to_matrix(np.array([pose[0], pose[1], ground, 0.0, 0.0, pose[2]])) @ self._mount
        cols = self._columns(sensor, polygon)
        scan = self.lidar.scan(self.world, matrix_to_pose6(sensor), self.rng, columns=cols)
        cloud = robot_frame_cloud(scan, sensor, pose, lidar_height=self.cfg.robot.lidar_height)
        return Query(cloud=cloud, roi_polygon=to_frame2d(polygon, pose), pose=pose)

    def _columns(self, sensor: NDArray[np.float64], polygon: NDArray[np.float64]) -> NDArray[np.intp]:
        """Column indices whose azimuths span ``polygon`` seen from the sensor (2 columns margin)."""
        n = self.lidar.columns
        local = (np.asarray(polygon, dtype=np.float64).reshape(-1, 2) - sensor[:2, 3]) @ sensor[:2, :2]
        az = np.arctan2(local[:, 1], local[:, 0])
        ref = float(np.arctan2(np.sin(az).mean(), np.cos(az).mean()))
        rel = (az - ref + np.pi) % (2.0 * np.pi) - np.pi
        if np.ptp(rel) > np.pi or np.hypot(local[:, 0], local[:, 1]).min() < 1.0:
            return np.arange(n, dtype=np.intp)
        # Column c looks along azimuth pi - 2 pi (c + 0.5) / n.
        c_of = lambda a: (np.pi - a) * n / (2.0 * np.pi) - 0.5  # noqa: E731
        c0, c1 = c_of(ref + rel.max()), c_of(ref + rel.min())
        cols = np.arange(int(np.floor(c0)) - 2, int(np.ceil(c1)) + 3)
        return np.asarray(np.unique(cols % n), dtype=np.intp)


def window_answers(
    scenario_world: Any,
    trajectory: NDArray[np.float64],
    odom_distance: NDArray[np.float64],
    cfg: PivotConfig,
    *,
    seed: int,
) -> Iterator[tuple[float, tuple[float, float, float], dict[str, NDArray[np.float64]]]]:
    """The simulated VLM's answer about each window of a drive: (d, scores, parts).

    Each window is asked about with the returns of a scan taken before it (:class:`WindowScans`),
    as the closed loop's VLM is: the answer comes from those returns only
    (:func:`~pivot_nav.sim.vlm.evidence_scores`). ``parts`` is what that fills in (empty for a
    stopper or a no-evidence answer).
    """
    from pivot_nav.sim.vlm import RoiReturns

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7117]))
    field = error_field(cfg.sim.vlm, int(seed))  # the closed loop's and `pivot calibrate`'s VLM errs alike
    scans = WindowScans(scenario_world, trajectory, odom_distance, cfg, seed=seed)
    for d, poly, heading in window_polygons(trajectory, odom_distance, cfg):
        query = scans.query(d, poly)
        cells = scenario_world.cell_centers_in(poly)
        parts: dict[str, NDArray[np.float64]] = {}
        p, v, s, _ = evidence_scores(
            scenario_world,
            RoiReturns.of(query),
            rng,
            cfg.sim.vlm,
            mass=cfg.robot.mass,
            heading=heading - query.pose[2],
            slope_slip_gain=cfg.sim.response.slope_slip_gain,
            centre_xy=cells.mean(axis=0) if cells.shape[0] else None,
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
    rec: Recorder = (
        recorder if recorder is not None else BagRecorder(bag) if bag is not None else MemoryRecorder()
    )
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


class TeachSimAssessor:
    """The simulated VLM of a drive written by ``pivot teach`` (picklable factory).

    ``pivot teach`` writes ``summary.json`` (segment, seed) and ``config.yaml`` beside its bag;
    they rebuild the drive's world, which the simulated VLM reads under each ROI.
    """

    def __call__(self, bag: Path) -> Any:
        import pivot_nav.sim  # noqa: F401  (registers the "sim" assessor)
        from pivot_nav.config import load_config
        from pivot_nav.semantic import make_assessor
        from pivot_nav.sim.scenario import make_scene

        run_dir = Path(bag).resolve().parent
        summary = run_dir / "summary.json"
        if not summary.is_file() or not (run_dir / "config.yaml").is_file():
            raise ConfigError(
                f"--assessor sim needs the world of the drive: {summary} and config.yaml beside the bag, "
                "as `pivot teach` writes them; for a real robot's bag use --assessor openai or replay"
            )
        info = json.loads(summary.read_text(encoding="utf-8"))
        if "segment" not in info or "seed" not in info:
            raise ConfigError(f"{summary} lacks 'segment' and 'seed' (not written by `pivot teach`?)")
        cfg = load_config(run_dir / "config.yaml")
        seed = int(info["seed"])
        world = make_scene(str(info["segment"]), seed, cfg).teach_world()
        return make_assessor(
            "sim", cfg.semantic, world=world, sim_cfg=cfg.sim, seed=seed, mass=cfg.robot.mass
        )
