"""Geometric terrain assessment: a LiDAR scan to a traversability costmap (paper III-A).

The pipeline (:func:`assess_geometry`) reads like the method: transform the scan to odom,
optionally voxel-downsample, keep points within the range limits and the grid, estimate the
local ground, split each cell's points into ground band / clearance band / overhang while
accumulating plane moments, fit a plane per cell (PCA), derive slope, roughness, density,
relative height and step, and fuse them into a cost with lethal and unknown layers.

Ground estimate: the lowest point of each cell, then a grey opening (minimum filter followed
by a maximum filter, window ``ground_window`` cells). The opening keeps planar slopes exactly,
ignores a single low outlier except in its own cell, and removes everything narrower than the
window (boxes, trunks, people, vegetation), so their points rise above the ground band.
Planes are fitted on ground-band points only, so an obstacle in a cell does not tilt its
ground slope, and on the cell together with its neighbours (``plane_window``), so that a
handful of noisy points cannot fake a lethal slope; roughness and the surface height used for
the step come from the cell's own points about that plane.

Occupied (lethal) cell: at least ``min_band_points`` clearance-band points, and the cell's top
rises more than ``min_obstacle_height`` above a reference surface: the lower of the cell's own
fitted surface and its lowest neighbour's (never below the opening). The neighbour matters for
a low solid obstacle such as a fallen log: the lower part of its face falls in the ground band,
so its own plane fit rises with it, and measured from that the top (30-40 cm) stays under the
threshold; the ground in front of it does not. A cell without a surface of its own is measured
from its highest neighbour's, so a slope seen only by its upper points is not an obstacle.

Cost: two numba passes over the points (transform + range filter + binning + lowest point;
then band split + plane moments) and passes over the observed cells only (plane fits, step
and fusion); ``Costmap.meta["stages_ms"]`` times each stage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud
from pivot_nav.config.geometry import GeometryConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.terrain.errors import TerrainError

__all__ = ["Grid", "assess_geometry", "estimate_ground", "pose_matrix", "voxel_downsample"]


@dataclass(frozen=True)
class Grid:
    """A robot-centred grid: lower-left corner ``origin``, ``height`` rows along y, ``width`` columns."""

    origin_x: float
    origin_y: float
    resolution: float
    height: int
    width: int

    @classmethod
    def centred(cls, center_xy: NDArray[np.float64], cfg: GeometryConfig) -> Grid:
        """The ``cfg.size_x`` x ``cfg.size_y`` grid centred on ``center_xy``."""
        w = max(1, round(cfg.size_x / cfg.resolution))
        h = max(1, round(cfg.size_y / cfg.resolution))
        return cls(
            origin_x=float(center_xy[0]) - 0.5 * w * cfg.resolution,
            origin_y=float(center_xy[1]) - 0.5 * h * cfg.resolution,
            resolution=float(cfg.resolution),
            height=int(h),
            width=int(w),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return (self.height, self.width)

    def centres(self, ref: NDArray[np.float64]) -> NDArray[np.float64]:
        """(H*W, 2) cell-centre (x, y) relative to ``ref``, row-major."""
        xs = self.origin_x - ref[0] + (np.arange(self.width) + 0.5) * self.resolution
        ys = self.origin_y - ref[1] + (np.arange(self.height) + 0.5) * self.resolution
        out = np.empty((self.height, self.width, 2))
        out[:, :, 0] = xs[None, :]
        out[:, :, 1] = ys[:, None]
        return out.reshape(-1, 2)


def assess_geometry(
    cloud: PointCloud,
    pose: Any,
    cfg: GeometryConfig,
    *,
    robot: RobotConfig | None = None,
) -> Costmap:
    """Build the geometric traversability costmap of one scan.

    Args:
        cloud: the scan in its sensor frame (organised clouds may hold NaN no-returns).
        pose: pose of the sensor frame in odom: (x, y, z, roll, pitch, yaw), (x, y, yaw), a 4x4
            matrix, or None for identity.
        cfg: grid, ground and cost parameters.
        robot: platform whose height tops the clearance band (default: a Warthog).

    Returns:
        A :class:`Costmap` in odom, ``cfg.size_x`` x ``cfg.size_y`` centred on the sensor's
        (x, y), with cost, lethal (not inflated), unknown and the feature layers; ``meta`` holds
        ``points_in``, ``points_used``, ``dropped_nonfinite``, ``dropped_self`` (inside
        ``cfg.self_crop``), the ground / band / overhang
        point counts, ``cells_observed``, ``elapsed_ms`` and ``stages_ms`` (wall time of each
        stage: setup, bin, ground, classify, planes, fuse, costmap).

    Raises:
        TerrainError: the pose is malformed or not finite.
    """
    from pivot_nav.terrain import kernels

    clock = time.perf_counter
    t0 = clock()
    robot_height = robot.height if robot is not None else _default_robot_height()
    matrix = pose_matrix(pose)
    grid = Grid.centred(matrix[:2, 3], cfg)
    sensor = np.ascontiguousarray(matrix[:3, 3])
    xyz = np.ascontiguousarray(cloud.xyz, dtype=np.float32)
    n_self = 0
    if cfg.self_crop is not None:
        x0, x1, y0, y1, z0, z1 = cfg.self_crop
        inside = (
            (xyz[:, 0] > x0) & (xyz[:, 0] < x1) & (xyz[:, 1] > y0) & (xyz[:, 1] < y1)
            & (xyz[:, 2] > z0) & (xyz[:, 2] < z1)
        )  # fmt: skip
        n_self = int(inside.sum())
        if n_self:
            xyz = np.ascontiguousarray(xyz[~inside])
    t1 = clock()
    if cfg.voxel_size > 0.0:
        odom_pts, n_nonfinite = kernels.transform_finite(xyz, matrix)
        xyz, matrix_bin = voxel_downsample(odom_pts, cfg.voxel_size), _IDENTITY
    else:
        n_nonfinite, matrix_bin = -1, matrix
    pts, slot, slot_of, cells, zmin, nonfinite = kernels.bin_scan(
        xyz, matrix_bin, sensor, cfg.min_range, cfg.max_range,
        grid.origin_x, grid.origin_y, grid.resolution, grid.height, grid.width,
    )  # fmt: skip
    n_nonfinite = nonfinite if n_nonfinite < 0 else n_nonfinite
    t2 = clock()
    ground = kernels.grey_opening(zmin.reshape(grid.shape), max(1, cfg.ground_window)).reshape(-1)
    t3 = clock()
    band_top = robot_height + cfg.overhang_margin
    mom, band, over, top = kernels.classify_points(
        pts, slot, cells, ground, sensor, cfg.min_obstacle_height, band_top
    )
    t4 = clock()
    planes = fit_cell_planes(mom, cells, slot_of, grid, sensor, cfg)
    t5 = clock()
    n_ground = np.ascontiguousarray(mom[:, 0])
    cost, lethal, unknown, density, height, slope_l, rough_l, step_l = fuse_cell_layers(
        n_ground, band, top, cells, ground, planes, grid, sensor, cfg
    )
    t6 = clock()
    costmap = Costmap(
        cost=cost,
        lethal=lethal,
        unknown=unknown,
        origin=(grid.origin_x, grid.origin_y),
        resolution=grid.resolution,
        slope=slope_l,
        roughness=rough_l,
        density=density,
        height=height,
        step=step_l,
        frame_id="odom",
    )
    dropped = (
        max(cloud.dropped_nonfinite, n_nonfinite)
        if cloud.is_organised
        else cloud.dropped_nonfinite + n_nonfinite
    )
    t7 = clock()
    costmap.meta.update(
        points_in=len(cloud),
        points_used=int(pts.shape[0]),
        dropped_nonfinite=int(dropped),
        dropped_self=n_self,
        points_ground=int(n_ground.sum()),
        points_band=int(band.sum()),
        points_overhang=int(over.sum()),
        cells_observed=int(cells.shape[0]),
        stages_ms={
            "setup": 1e3 * (t1 - t0),
            "bin": 1e3 * (t2 - t1),
            "ground": 1e3 * (t3 - t2),
            "classify": 1e3 * (t4 - t3),
            "planes": 1e3 * (t5 - t4),
            "fuse": 1e3 * (t6 - t5),
            "costmap": 1e3 * (t7 - t6),
        },
        elapsed_ms=1e3 * (clock() - t0),
    )
    return costmap


_IDENTITY = np.eye(4)


def fit_cell_planes(
    mom: NDArray[Any],
    cells: NDArray[Any],
    slot_of: NDArray[Any],
    grid: Grid,
    sensor: NDArray[np.float64],
    cfg: GeometryConfig,
) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]]:
    """Plane fits of the observed cells from their ground-band moments: (slope, roughness,
    surface height, valid), as ``kernels.fit_planes`` returns them (the single scan's map and
    the local map share this step)."""
    from pivot_nav.terrain import kernels

    return kernels.fit_planes(  # type: ignore[no-any-return]
        mom, cells, slot_of, grid.height, grid.width, cfg.plane_window // 2,
        grid.origin_x - sensor[0], grid.origin_y - sensor[1], grid.resolution,
        cfg.min_plane_points, cfg.min_plane_spread,
    )  # fmt: skip


def fuse_cell_layers(
    n_ground: NDArray[Any],
    band: NDArray[Any],
    top: NDArray[Any],
    cells: NDArray[Any],
    ground: NDArray[Any],
    planes: tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any]],
    grid: Grid,
    sensor: NDArray[np.float64],
    cfg: GeometryConfig,
) -> tuple[NDArray[Any], ...]:
    """The cost rules: (cost, lethal, unknown, density, height, slope, roughness, step) layers of
    the grid from the cells' point counts, obstacle tops, ground and plane fits."""
    from pivot_nav.terrain import kernels

    slope, rough, surf, valid = planes
    params = np.array(
        [
            cfg.min_obstacle_height, cfg.min_band_points, np.deg2rad(cfg.max_slope_deg), cfg.max_step,
            cfg.max_roughness, cfg.slope_weight, cfg.roughness_weight, cfg.step_weight,
            cfg.sparse_penalty, cfg.unknown_cost, grid.resolution**2, sensor[2],
            cfg.slope_support,
        ]
    )  # fmt: skip
    return kernels.fuse_cells(  # type: ignore[no-any-return]
        n_ground, band, top, cells, ground, surf, slope, rough, valid, grid.height, grid.width, params
    )


@lru_cache(maxsize=1)
def _default_robot_height() -> float:
    """Height of the default platform (a Warthog); built once, the config is immutable."""
    return float(RobotConfig().height)


_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_EYE3 = np.eye(3)


def _close(a: NDArray[np.float64], b: NDArray[np.float64], atol: float) -> bool:
    """``np.allclose(a, b, atol=atol)`` (rtol 1e-5, NaN never close) without its overhead."""
    return bool(np.all(np.abs(a - b) <= atol + 1e-5 * np.abs(b)))


def pose_matrix(pose: Any) -> NDArray[np.float64]:
    """4x4 sensor-to-odom matrix from a 6-vector, a planar (x, y, yaw), a 4x4 matrix or None."""
    from pivot_nav.transforms import pose_to_matrix

    if pose is None:
        return np.eye(4)
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (4, 4):
        m = arr.copy()
        if not _close(m[3], _LAST_ROW, 1e-8) or not _close(m[:3, :3] @ m[:3, :3].T, _EYE3, 1e-3):
            raise TerrainError(
                "a 4x4 pose must be a rigid transform (orthonormal rotation, last row 0 0 0 1)"
            )
    else:
        try:
            m = pose_to_matrix(arr)
        except ValueError as exc:
            raise TerrainError(f"invalid sensor pose {arr.tolist()}: {exc}; or pass a 4x4 matrix") from None
    if not np.isfinite(m).all():
        raise TerrainError(f"sensor pose must be finite, got {arr.tolist()}")
    return np.ascontiguousarray(m)


def voxel_downsample(pts: NDArray[np.float32], voxel: float) -> NDArray[np.float32]:
    """Centroid of the points in each ``voxel``-edged cube (no-op when ``voxel`` is 0)."""
    if voxel <= 0.0 or pts.shape[0] == 0:
        return pts
    keys = np.floor(pts / np.float32(voxel)).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    out = np.empty((counts.shape[0], 3), dtype=np.float32)
    for axis in range(3):
        out[:, axis] = np.bincount(inverse, weights=pts[:, axis], minlength=counts.shape[0]) / counts
    return out


def estimate_ground(zmin: NDArray[np.float64], window: int) -> NDArray[np.float64]:
    """Local ground height per cell: grey opening of the per-cell lowest point (+inf = empty).

    The opening (minimum then maximum filter over ``window`` x ``window`` cells) removes
    everything narrower than the window and keeps planar slopes. Returns (H, W) heights;
    NaN where no observed cell lies within the window.
    """
    from pivot_nav.terrain import kernels

    z = np.ascontiguousarray(zmin, dtype=np.float64)
    if window <= 1:
        return np.where(np.isfinite(z), z, np.nan)
    return kernels.grey_opening(z, int(window))  # float64 here; float32 inside assess_geometry
