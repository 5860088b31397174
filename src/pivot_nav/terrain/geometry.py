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
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud
from pivot_nav.config.geometry import GeometryConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.terrain.errors import TerrainError

__all__ = ["CellFeatures", "Grid", "assess_geometry", "estimate_ground", "pose_matrix"]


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


@dataclass(frozen=True)
class CellFeatures:
    """Per-cell quantities (H, W) from the point pass and the plane fits; NaN where undefined."""

    n_ground: NDArray[np.float64]
    band_points: NDArray[np.int32]
    top: NDArray[np.float64]
    ground: NDArray[np.float64]
    surface: NDArray[np.float64]
    slope: NDArray[np.float64]
    roughness: NDArray[np.float64]
    step: NDArray[np.float64]
    plane_valid: NDArray[np.bool_]
    counts: dict[str, int]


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
        ``points_in``, ``points_used``, ``dropped_nonfinite`` and ``elapsed_ms``.

    Raises:
        TerrainError: the pose is malformed or not finite.
    """
    from pivot_nav.terrain import kernels

    t0 = time.perf_counter()
    robot = robot if robot is not None else RobotConfig()
    matrix = pose_matrix(pose)
    grid = Grid.centred(matrix[:2, 3], cfg)
    pts, n_nonfinite = kernels.transform_finite(np.ascontiguousarray(cloud.xyz, np.float32), matrix)
    pts = voxel_downsample(pts, cfg.voxel_size)
    cell, zmin, used = kernels.bin_points(
        pts, matrix[:3, 3].copy(), cfg.min_range, cfg.max_range,
        grid.origin_x, grid.origin_y, grid.resolution, grid.height, grid.width,
    )  # fmt: skip
    zmin = zmin.reshape(grid.shape)
    ground = estimate_ground(zmin, cfg.ground_window)
    features = cell_features(
        pts, cell, ground, grid, cfg, ref=matrix[:3, 3].copy(), band_top=robot.height + cfg.overhang_margin
    )
    costmap = fuse_costmap(features, grid, cfg)
    dropped = (
        max(cloud.dropped_nonfinite, n_nonfinite)
        if cloud.is_organised
        else cloud.dropped_nonfinite + n_nonfinite
    )
    costmap.meta.update(
        points_in=len(cloud),
        points_used=int(used),
        dropped_nonfinite=int(dropped),
        **features.counts,
        elapsed_ms=1e3 * (time.perf_counter() - t0),
    )
    return costmap


def pose_matrix(pose: Any) -> NDArray[np.float64]:
    """4x4 sensor-to-odom matrix from a 6-vector, a planar (x, y, yaw), a 4x4 matrix or None."""
    from pivot_nav.transforms import pose_to_matrix

    if pose is None:
        return np.eye(4)
    arr = np.asarray(pose, dtype=np.float64)
    if arr.shape == (4, 4):
        m = arr.copy()
        if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0)) or not np.allclose(
            m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-3
        ):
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
    from scipy import ndimage

    if window <= 1:
        return np.where(np.isfinite(zmin), zmin, np.nan)
    eroded = ndimage.minimum_filter(zmin, size=window, mode="constant", cval=np.inf)
    # Only observed cells' window minima spread: behind an object (its shadow) nothing was
    # seen, and letting the shadow's minimum through would lift the ground to the object's top.
    eroded[~np.isfinite(zmin)] = -np.inf
    ground = ndimage.maximum_filter(eroded, size=window, mode="constant", cval=-np.inf)
    ground[np.isinf(ground)] = np.nan
    return np.asarray(ground, dtype=np.float64)


def cell_features(
    pts: NDArray[np.float32],
    cell: NDArray[np.int32],
    ground: NDArray[np.float64],
    grid: Grid,
    cfg: GeometryConfig,
    *,
    ref: NDArray[np.float64],
    band_top: float,
) -> CellFeatures:
    """Split points by height above ground, fit ground planes and derive the feature layers."""
    from pivot_nav.terrain import kernels

    flat_ground = np.nan_to_num(ground.reshape(-1), nan=np.inf)
    mom, band, over, top = kernels.accumulate_moments(
        pts, cell, flat_ground, ref, cfg.min_obstacle_height, band_top
    )
    slope, rough, surf, valid = kernels.fit_planes(
        mom, grid.height, grid.width, cfg.plane_window // 2, grid.centres(ref),
        cfg.min_plane_points, cfg.min_plane_spread,
    )  # fmt: skip
    shape = grid.shape
    surface = surf.reshape(shape) + ref[2]
    counts = {
        "points_ground": int(mom[:, 0].sum()),
        "points_band": int(band.sum()),
        "points_overhang": int(over.sum()),
    }
    return CellFeatures(
        n_ground=mom[:, 0].reshape(shape),
        band_points=band.reshape(shape),
        top=top.reshape(shape),
        ground=ground,
        surface=surface,
        slope=slope.reshape(shape),
        roughness=rough.reshape(shape),
        step=kernels.max_step(surface),
        plane_valid=valid.reshape(shape),
        counts=counts,
    )


def fuse_costmap(features: CellFeatures, grid: Grid, cfg: GeometryConfig) -> Costmap:
    """Occupied band, lethal limits (slope, step, band) and the weighted, normalised cost.

    cost = (w_s min(1, slope / max_slope) + w_r min(1, roughness / max_roughness)
    + w_t min(1, step / max_step)) / (w_s + w_r + w_t), plus ``sparse_penalty`` without a valid
    plane; 1 where lethal; ``unknown_cost`` where nothing was seen. Band points count only where
    the cell's highest point also rises ``min_obstacle_height`` above the fitted ground surface
    (own, else the highest neighbouring one): at the edge of what was seen on a slope the
    opening's window holds only downhill cells and puts the ground too low.
    """
    from pivot_nav.terrain import kernels

    params = np.array(
        [
            cfg.min_obstacle_height, cfg.min_band_points, np.deg2rad(cfg.max_slope_deg), cfg.max_step,
            cfg.max_roughness, cfg.slope_weight, cfg.roughness_weight, cfg.step_weight,
            cfg.sparse_penalty, cfg.unknown_cost, grid.resolution**2,
        ]
    )  # fmt: skip
    f = features
    cost, lethal, unknown, density, height = kernels.fuse_cells(
        f.n_ground, f.band_points, f.top, f.ground, f.surface, f.slope, f.roughness, f.step,
        f.plane_valid, params,
    )  # fmt: skip
    return Costmap(
        cost=cost,
        lethal=lethal,
        unknown=unknown,
        origin=(grid.origin_x, grid.origin_y),
        resolution=grid.resolution,
        slope=f.slope.astype(np.float32),
        roughness=f.roughness.astype(np.float32),
        density=density,
        height=height,
        step=f.step.astype(np.float32),
        frame_id="odom",
    )
