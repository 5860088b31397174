"""Ouster-like spinning LiDAR: beam pattern, ray marching over the world, noise, intensity.

Beams: ``rings`` elevations spread evenly over the model's vertical field of view (row 0 is the
highest beam, as in Ouster images) and ``columns`` azimuths; the middle column looks along +x
of the sensor and azimuth decreases with the column index (clockwise seen from above), as in a
destaggered Ouster image. The output is an organised :class:`PointCloud` (rings, columns) in the
sensor frame with NaN for no return, ``intensity`` and ``fields["material"]`` (uint8 ids,
255 for no return).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.config.sim import LidarConfig
from pivot_nav.sim.errors import SimError
from pivot_nav.sim.world import BLOCK, World
from pivot_nav.transforms import pose_to_matrix

__all__ = ["VFOV_DEG", "Lidar"]

VFOV_DEG: dict[str, tuple[float, float]] = {
    "OS0": (-45.0, 45.0),
    "OS1": (-22.5, 22.5),
    "OS2": (-11.25, 11.25),
}
"""Vertical field of view (min, max elevation, degrees) per Ouster model."""

_RINGS = (16, 32, 64, 128)
_COLUMNS = (256, 512, 1024, 2048)
# cos(incidence) assigned to returns from inside porous vegetation (random leaf orientation).
_POROUS_COS = 0.7
_CHUNK = 256
"""Rays per chunk handed to a numba thread (dynamic scheduling)."""


@dataclass
class Lidar:
    """A spinning LiDAR model; :meth:`scan` renders one revolution of a :class:`World`."""

    rings: int = 64
    columns: int = 1024
    vfov_deg: tuple[float, float] = (-22.5, 22.5)
    max_range: float = 100.0
    min_range: float = 0.5
    range_noise: float = 0.015
    intensity_noise: float = 3.0
    intensity_scale: float = 255.0
    intensity_range: float = 40.0
    frame_id: str = "os_sensor"

    def __post_init__(self) -> None:
        if self.rings not in _RINGS:
            raise SimError(f"LiDAR rings must be one of {_RINGS}, got {self.rings}")
        if self.columns not in _COLUMNS:
            raise SimError(f"LiDAR columns must be one of {_COLUMNS}, got {self.columns}")
        lo, hi = self.vfov_deg
        if not -90.0 < lo < hi < 90.0:
            raise SimError(f"vertical field of view {self.vfov_deg} must satisfy -90 < min < max < 90")
        el = np.deg2rad(np.linspace(hi, lo, self.rings))
        az = np.pi - 2.0 * np.pi * (np.arange(self.columns) + 0.5) / self.columns
        self.elevation = el
        self.azimuth = az
        ce, se = np.cos(el)[:, None], np.sin(el)[:, None]
        d = np.stack(
            [
                ce * np.cos(az)[None, :],
                ce * np.sin(az)[None, :],
                np.broadcast_to(se, (self.rings, self.columns)),
            ],
            axis=-1,
        )
        self._dirs = np.ascontiguousarray(d.reshape(-1, 3))
        self._ring = np.repeat(np.arange(self.rings, dtype=np.int32), self.columns)

    @classmethod
    def from_config(cls, cfg: LidarConfig, *, rings: int = 64, columns: int = 1024) -> Lidar:
        """Build from ``cfg.sim.lidar`` with ``cfg.sim.lidar_rings`` / ``lidar_columns``."""
        vfov = cfg.vfov_deg if cfg.vfov_deg is not None else VFOV_DEG[cfg.model]
        return cls(
            rings=rings,
            columns=columns,
            vfov_deg=(float(vfov[0]), float(vfov[1])),
            max_range=cfg.max_range,
            min_range=cfg.min_range,
            range_noise=cfg.range_noise,
            intensity_noise=cfg.intensity_noise,
            intensity_scale=cfg.intensity_scale,
            intensity_range=cfg.intensity_range,
        )

    def sector_rays(self, columns: Any) -> NDArray[np.intp]:
        """Ray indices (row-major) of the given column indices, every ring."""
        cols = np.asarray(columns, dtype=np.intp).reshape(-1)
        return np.asarray((np.arange(self.rings)[:, None] * self.columns + cols[None, :]).reshape(-1))

    def march(
        self, world: World, sensor_pose: Any, rng: np.random.Generator, *, rays: Any = None
    ) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.float64]]:
        """Noise-free range (NaN: none), material id and incidence cosine of every beam (of the
        beams ``rays`` only, when given: row-major indices, ring by ring, as :meth:`sector_rays` gives)."""
        import numba

        from pivot_nav.sim._raymarch import march_rays

        m = pose_to_matrix(sensor_pose)
        dirs = (
            self._dirs if rays is None else np.ascontiguousarray(self._dirs[np.asarray(rays, dtype=np.intp)])
        )
        n = dirs.shape[0]
        tau = np.asarray(rng.standard_exponential(n), dtype=np.float64)
        rng_out = np.empty(n, dtype=np.float64)
        mat_out = np.empty(n, dtype=np.uint8)
        cos_out = np.empty(n, dtype=np.float64)
        # Rays differ a lot in cost (upward rays leave at once, grazing ones cross many cells):
        # the threads take them in small chunks so that the work stays balanced.
        previous_chunk = numba.set_parallel_chunksize(_CHUNK)
        try:
            march_rays(
                np.ascontiguousarray(m[:3, 3]),
                np.ascontiguousarray(m[:3, :3]),
                dirs,
                tau,
                world.ground_z,
                world.ground_mat,
                world.obj_bottom,
                world.obj_top,
                world.obj_mat,
                world.obj_density,
                world.block_zmax,
                BLOCK,
                float(world.origin[0]),
                float(world.origin[1]),
                float(world.resolution),
                world.materials.stop_rate,
                float(self.max_range),
                self._ceiling(world, m[:3, 3]),
                int(world.default_material),
                _POROUS_COS,
                rng_out,
                mat_out,
                cos_out,
            )
        finally:
            numba.set_parallel_chunksize(previous_chunk)
        return rng_out, mat_out, cos_out

    def _ceiling(self, world: World, origin: NDArray[np.float64]) -> float:
        """Height above which no ray within ``max_range`` of ``origin`` can hit anything: the
        highest surface of the world blocks in reach (a rising ray ends there, not at the range;
        the world's tallest object may stand far away)."""
        res = float(world.resolution) * BLOCK
        bh, bw = world.block_zmax.shape
        j0 = max(int((origin[0] - self.max_range - world.origin[0]) // res), 0)
        i0 = max(int((origin[1] - self.max_range - world.origin[1]) // res), 0)
        j1 = min(int((origin[0] + self.max_range - world.origin[0]) // res) + 1, bw)
        i1 = min(int((origin[1] + self.max_range - world.origin[1]) // res) + 1, bh)
        near = world.block_zmax[i0:i1, j0:j1] if i1 > i0 and j1 > j0 else world.block_zmax[:0, :0]
        return float(near.max() if near.size else world.z_max) + 0.01

    def scan(
        self,
        world: World,
        sensor_pose: Any,
        rng: np.random.Generator,
        *,
        stamp_ns: int | None = None,
        columns: Any = None,
    ) -> PointCloud:
        """One revolution from ``sensor_pose`` (x, y, z, roll, pitch, yaw in the world), organised.

        ``columns``: only these column indices (a sector, e.g. the part of the revolution a
        region lies in), organised as (rings, len(columns)).
        """
        from pivot_nav.sim._raymarch import finish_scan

        rays = None if columns is None else self.sector_rays(columns)
        dirs = self._dirs if rays is None else np.ascontiguousarray(self._dirs[rays])
        ring = self._ring if rays is None else self._ring[rays]
        width = self.columns if rays is None else int(np.asarray(columns).size)
        r, mat, cos = self.march(world, sensor_pose, rng, rays=rays)
        n = r.shape[0]
        noise = rng.standard_normal((2, n))
        noise[0] *= self.range_noise
        noise[1] *= self.intensity_noise
        xyz = np.empty((n, 3), dtype=np.float32)
        inten = np.empty(n, dtype=np.float32)
        missing = finish_scan(
            r,
            mat,
            cos,
            dirs,
            world.materials.reflectivity,
            noise[0],
            noise[1],
            float(self.min_range),
            float(self.max_range),
            float(self.intensity_scale),
            float(self.intensity_range),
            xyz,
            inten,
        )
        return PointCloud(
            xyz=xyz,
            intensity=inten,
            ring=ring,
            shape=(self.rings, width),
            fields={"material": mat},
            frame_id=self.frame_id,
            stamp_ns=stamp_ns,
            dropped_nonfinite=int(missing),
        )
