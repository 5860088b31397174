"""Synthetic Ouster-like scans of simple scenes with known answers (tests, benchmarks, demos).

A scene is a planar ground (optionally tilted) and axis-aligned boxes standing on it. A box
is solid, or porous like vegetation: a ray inside it returns with ``porosity`` probability
per metre (exponential free path), so some rays reach the ground behind or beneath it.
Rays are cast from a spinning-LiDAR pattern (rings x columns, organised, NaN no-returns)
with Gaussian range noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud

__all__ = ["SceneBox", "SyntheticScene", "lidar_directions", "synthetic_scan"]


@dataclass(frozen=True)
class SceneBox:
    """An axis-aligned box: centre (x, y) in odom, size (sx, sy, sz), bottom ``base`` m above ground.

    ``porosity`` (returns per metre of travel inside the box) makes it vegetation-like; 0 is solid.
    """

    center: tuple[float, float]
    size: tuple[float, float, float]
    base: float = 0.0
    porosity: float = 0.0


@dataclass(frozen=True)
class SyntheticScene:
    """Ground ``z = tan(slope) * (x cos(heading) + y sin(heading))`` plus boxes; sensor above (0, 0)."""

    slope_deg: float = 0.0
    heading: float = 0.0
    boxes: tuple[SceneBox, ...] = field(default_factory=tuple)
    sensor_height: float = 1.0

    def ground_z(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """Ground height under (x, y)."""
        g = np.tan(np.deg2rad(self.slope_deg))
        return np.asarray(g * (x * np.cos(self.heading) + y * np.sin(self.heading)))

    @property
    def sensor_pose(self) -> tuple[float, float, float, float, float, float]:
        """Pose of the (level) sensor in odom: (x, y, z, roll, pitch, yaw)."""
        return (0.0, 0.0, self.sensor_height, 0.0, 0.0, 0.0)


def lidar_directions(
    rings: int = 128, columns: int = 1024, vfov_deg: tuple[float, float] = (-22.5, 22.5)
) -> NDArray[np.float64]:
    """Unit ray directions (rings * columns, 3), row-major, top ring first (Ouster layout)."""
    elev = np.deg2rad(np.linspace(vfov_deg[1], vfov_deg[0], rings))
    azim = np.linspace(np.pi, -np.pi, columns, endpoint=False)
    ce, se = np.cos(elev)[:, None], np.sin(elev)[:, None]
    d = np.stack(
        [ce * np.cos(azim)[None, :], ce * np.sin(azim)[None, :], np.broadcast_to(se, (rings, columns))],
        axis=-1,
    )
    return d.reshape(-1, 3)


def _slab(
    origin: NDArray[np.float64], dirs: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Entry and exit distances of rays through an axis-aligned box (entry > exit: miss)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0 = (lo - origin) * inv
        t1 = (hi - origin) * inv
    tmin = np.nan_to_num(np.minimum(t0, t1), nan=-np.inf).max(axis=1)
    tmax = np.nan_to_num(np.maximum(t0, t1), nan=np.inf).min(axis=1)
    return np.maximum(tmin, 0.0), tmax


def synthetic_scan(
    scene: SyntheticScene,
    *,
    rng: np.random.Generator,
    rings: int = 128,
    columns: int = 1024,
    range_noise: float = 0.02,
    surface_noise: float = 0.0,
    max_range: float = 100.0,
) -> PointCloud:
    """Cast one organised scan of ``scene`` (sensor frame; no-returns NaN).

    Args:
        scene: ground and boxes; the sensor sits ``scene.sensor_height`` above the origin.
        rng: random generator (range noise, porous returns, surface noise).
        rings, columns: scan pattern (Ouster OS-128: 128 x 1024).
        range_noise: std of the Gaussian range error (m).
        surface_noise: std of a vertical perturbation of ground returns (m), i.e. roughness.
        max_range: rays longer than this return nothing.
    """
    dirs = lidar_directions(rings, columns)
    origin = np.array([0.0, 0.0, scene.sensor_height])
    g = np.tan(np.deg2rad(scene.slope_deg))
    gx, gy = g * np.cos(scene.heading), g * np.sin(scene.heading)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (gx * origin[0] + gy * origin[1] - origin[2]) / (dirs[:, 2] - gx * dirs[:, 0] - gy * dirs[:, 1])
    t = np.where(t > 0, t, np.inf)
    is_ground = np.isfinite(t)
    for box in scene.boxes:
        cx, cy = box.center
        z0 = float(scene.ground_z(np.array(cx), np.array(cy))) + box.base
        lo = np.array([cx - box.size[0] / 2, cy - box.size[1] / 2, z0])
        hi = np.array([cx + box.size[0] / 2, cy + box.size[1] / 2, z0 + box.size[2]])
        t_in, t_out = _slab(origin, dirs, lo, hi)
        hit = t_in <= t_out
        if box.porosity > 0:
            t_hit = t_in + rng.exponential(1.0 / box.porosity, size=t_in.shape)
            hit &= t_hit <= t_out
        else:
            t_hit = t_in
        closer = hit & (t_hit < t)
        t = np.where(closer, t_hit, t)
        is_ground &= ~closer
    returned = np.isfinite(t) & (t < max_range)
    t = np.where(returned, t + rng.normal(0.0, range_noise, size=t.shape), np.nan)
    xyz = dirs * t[:, None]
    if surface_noise > 0:
        xyz[:, 2] += np.where(is_ground, rng.normal(0.0, surface_noise, size=t.shape), 0.0)
    return PointCloud.from_columns(xyz.astype(np.float32), shape=(rings, columns), frame_id="os_sensor")
