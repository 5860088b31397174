"""The robot-local traversability grid shared by the terrain, planning and semantic parts.

Conventions (DESIGN.md): the grid lives in the odometry frame; ``origin`` is the world
(x, y) of the lower-left corner of cell (0, 0); cell (i, j) is row i along y and column j
along x. Cost polarity is higher = harder, in [0, 1]; ``lethal`` and ``unknown`` are
separate boolean layers.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.costmap.polygon import as_polygon, points_in_polygon
from pivot_nav.errors import CostmapError

__all__ = ["FEATURE_LAYERS", "RAY_LAYERS", "Costmap"]

FEATURE_LAYERS = ("slope", "roughness", "density", "height", "step")
# Layers of the local map's ray tracing (NaN on a map that has none; observations 0 there).
RAY_LAYERS = ("solid_factor", "observations", "age_s")
_NPZ_KEYS = ("cost", "lethal", "unknown", *FEATURE_LAYERS, *RAY_LAYERS, "origin", "resolution")


def _nan_layer(shape: tuple[int, int]) -> NDArray[np.float32]:
    return np.full(shape, np.nan, dtype=np.float32)


@dataclass(eq=False)
class Costmap:
    """A 2-D traversability grid with feature layers.

    Attributes:
        cost: (H, W) float32 cost in [0, 1], higher = harder (1 where lethal).
        lethal: (H, W) bool, cells the robot must not enter.
        unknown: (H, W) bool, cells without observations.
        origin: world (x, y) of the lower-left corner of cell (0, 0) (m).
        resolution: cell edge (m).
        slope, roughness, density, height, step: (H, W) float32 feature layers (NaN unknown).
        solid_factor: (H, W) float32 hits / (hits + pass-throughs) of LiDAR rays in the
            clearance band (NaN where no ray reached the cell's band).
        observations: (H, W) float32 rays that reached the cell's band (decayed count).
        age_s: (H, W) float32 seconds since the cell was last observed (NaN: never).
        inscribed: (H, W) bool, cells made lethal only by footprint inflation.
        frame_id: frame of ``origin`` (normally the odometry frame).
        meta: facts about how the map was made (points in/used, timings); not saved.
    """

    cost: NDArray[np.float32]
    lethal: NDArray[np.bool_]
    unknown: NDArray[np.bool_]
    origin: tuple[float, float]
    resolution: float
    slope: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    roughness: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    density: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    height: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    step: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    solid_factor: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    observations: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    age_s: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    inscribed: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, 0), bool))
    frame_id: str = "odom"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        cost = np.asarray(self.cost, dtype=np.float32)
        if cost.ndim != 2 or cost.size == 0:
            raise CostmapError(f"cost must be a non-empty 2-D array, got shape {cost.shape}")
        shape = cost.shape
        self.cost = cost
        self.lethal = self._bool_layer("lethal", self.lethal, shape)
        self.unknown = self._bool_layer("unknown", self.unknown, shape)
        self.inscribed = self._bool_layer("inscribed", self.inscribed, shape, allow_empty=True)
        for name in (*FEATURE_LAYERS, *RAY_LAYERS):
            layer = np.asarray(getattr(self, name), dtype=np.float32)
            if layer.size == 0:
                layer = np.zeros(shape, np.float32) if name == "observations" else _nan_layer(shape)
            if layer.shape != shape:
                raise CostmapError(f"layer {name!r} has shape {layer.shape}, expected {shape}")
            setattr(self, name, layer)
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise CostmapError(f"resolution must be a positive number, got {self.resolution}")
        ox, oy = (float(v) for v in self.origin)
        if not (np.isfinite(ox) and np.isfinite(oy)):
            raise CostmapError(f"origin must be finite, got {self.origin}")
        self.origin = (ox, oy)
        self.resolution = float(self.resolution)

    @staticmethod
    def _bool_layer(
        name: str, layer: Any, shape: tuple[int, ...], allow_empty: bool = False
    ) -> NDArray[np.bool_]:
        arr = np.asarray(layer, dtype=bool)
        if arr.size == 0 and allow_empty:
            return np.zeros(shape, dtype=bool)
        if arr.shape != shape:
            raise CostmapError(f"layer {name!r} has shape {arr.shape}, expected {shape}")
        return arr

    # ------------------------------------------------------------------ construction
    @classmethod
    def empty(
        cls,
        *,
        size_x: float,
        size_y: float,
        resolution: float,
        center: tuple[float, float] = (0.0, 0.0),
        cost: float = 0.0,
        unknown: bool = False,
        frame_id: str = "odom",
    ) -> Costmap:
        """A grid of ``size_x`` x ``size_y`` metres centred on ``center`` with uniform cost."""
        w = max(1, round(size_x / resolution))
        h = max(1, round(size_y / resolution))
        origin = (center[0] - 0.5 * w * resolution, center[1] - 0.5 * h * resolution)
        return cls(
            cost=np.full((h, w), cost, np.float32),
            lethal=np.zeros((h, w), bool),
            unknown=np.full((h, w), unknown, bool),
            origin=origin,
            resolution=resolution,
            frame_id=frame_id,
        )

    def copy(self) -> Costmap:
        """A deep copy (every layer copied)."""
        return replace(
            self,
            cost=self.cost.copy(),
            lethal=self.lethal.copy(),
            unknown=self.unknown.copy(),
            slope=self.slope.copy(),
            roughness=self.roughness.copy(),
            density=self.density.copy(),
            height=self.height.copy(),
            step=self.step.copy(),
            solid_factor=self.solid_factor.copy(),
            observations=self.observations.copy(),
            age_s=self.age_s.copy(),
            inscribed=self.inscribed.copy(),
            meta=dict(self.meta),
        )

    # ------------------------------------------------------------------ geometry
    @property
    def shape(self) -> tuple[int, int]:
        """(rows along y, columns along x)."""
        return (int(self.cost.shape[0]), int(self.cost.shape[1]))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid in its frame (m)."""
        h, w = self.shape
        x0, y0 = self.origin
        return (x0, x0 + w * self.resolution, y0, y0 + h * self.resolution)

    def world_to_cell(self, xy: NDArray[Any]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Cell indices (i along y, j along x) of world points (N, 2); may be out of bounds."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        j = np.floor((pts[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        i = np.floor((pts[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return i, j

    def cell_to_world(self, i: NDArray[Any], j: NDArray[Any]) -> NDArray[np.float64]:
        """World (x, y) of cell centres, shape (N, 2)."""
        i = np.asarray(i, dtype=np.float64).reshape(-1)
        j = np.asarray(j, dtype=np.float64).reshape(-1)
        x = self.origin[0] + (j + 0.5) * self.resolution
        y = self.origin[1] + (i + 0.5) * self.resolution
        return np.stack([x, y], axis=1)

    def in_bounds(self, i: NDArray[Any], j: NDArray[Any]) -> NDArray[np.bool_]:
        """Mask of indices inside the grid."""
        h, w = self.shape
        i = np.asarray(i)
        j = np.asarray(j)
        return np.asarray((i >= 0) & (i < h) & (j >= 0) & (j < w))

    def cell_centers(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(X, Y) arrays of shape (H, W) with the world coordinates of every cell centre."""
        h, w = self.shape
        xs = self.origin[0] + (np.arange(w) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(h) + 0.5) * self.resolution
        X, Y = np.meshgrid(xs, ys)
        return X, Y

    # ------------------------------------------------------------------ lookups
    def lookup(self, xy: NDArray[Any]) -> dict[str, NDArray[Any]]:
        """Cost, lethal and unknown at world points (N, 2); points outside the grid are unknown.

        Returns a dict with ``cost`` (float32, NaN outside), ``lethal`` (bool, False outside)
        and ``unknown`` (bool, True outside).
        """
        i, j = self.world_to_cell(xy)
        inside = self.in_bounds(i, j)
        ii = np.where(inside, i, 0)
        jj = np.where(inside, j, 0)
        cost = np.where(inside, self.cost[ii, jj], np.nan).astype(np.float32)
        lethal = np.where(inside, self.lethal[ii, jj], False)
        unknown = np.where(inside, self.unknown[ii, jj], True)
        return {"cost": cost, "lethal": lethal, "unknown": unknown}

    def polygon_mask(self, polygon: Any) -> NDArray[np.bool_]:
        """(H, W) mask of the cells whose centres lie inside a world-frame polygon.

        Only the cells of the polygon's bounding box are tested (a ROI is a few metres across,
        the map tens of metres).
        """
        poly = as_polygon(polygon)
        h, w = self.shape
        mask = np.zeros((h, w), dtype=bool)
        (i0, i1), (j0, j1) = self.world_to_cell(np.array([poly.min(axis=0), poly.max(axis=0)]))
        i0, j0 = max(int(i0), 0), max(int(j0), 0)
        i1, j1 = min(int(i1), h - 1), min(int(j1), w - 1)
        if i0 > i1 or j0 > j1:
            return mask
        ii, jj = np.mgrid[i0 : i1 + 1, j0 : j1 + 1]
        inside = points_in_polygon(self.cell_to_world(ii, jj), poly)
        mask[i0 : i1 + 1, j0 : j1 + 1] = inside.reshape(ii.shape)
        return mask

    def region_cost(self, polygon: Any) -> float:
        """Mean cost of the known cells inside a world-frame polygon (lethal cells count 1).

        Used as the geometry score of a region. Raises CostmapError when the polygon covers
        no known cell.
        """
        mask = self.polygon_mask(polygon) & ~self.unknown
        if not mask.any():
            raise CostmapError("the polygon covers no observed cell of the costmap")
        cost = np.where(self.lethal, 1.0, self.cost)
        return float(cost[mask].mean())

    # ------------------------------------------------------------------ inflation
    def inflate(self, radius: float) -> Costmap:
        """Return a copy whose lethal layer is dilated by a disk of ``radius`` metres.

        Cells that become lethal only through the dilation are marked in ``inscribed``;
        their cost is set to 1. Use the robot's inscribed radius to make the planner's
        point-robot check honour the footprint.
        """
        if radius < 0 or not np.isfinite(radius):
            raise CostmapError(f"inflation radius must be >= 0, got {radius}")
        out = self.copy()
        r_cells = int(np.floor(radius / self.resolution + 1e-9))
        if r_cells == 0 or not self.lethal.any():
            return out
        yy, xx = np.mgrid[-r_cells : r_cells + 1, -r_cells : r_cells + 1]
        disk = (xx**2 + yy**2) <= (radius / self.resolution) ** 2 + 1e-9
        grown = ndimage.binary_dilation(self.lethal, structure=disk)
        added = grown & ~self.lethal
        out.lethal = grown
        out.inscribed = self.inscribed | added
        out.cost = np.where(grown, np.float32(1.0), self.cost).astype(np.float32)
        return out

    # ------------------------------------------------------------------ Nav2 exports
    def to_costmap_2d(self) -> NDArray[np.uint8]:
        """costmap_2d values: 0..252 from cost, 253 inscribed, 254 lethal, 255 no information."""
        out = np.rint(np.clip(np.nan_to_num(self.cost, nan=0.0), 0.0, 1.0) * 252.0).astype(np.uint8)
        out[self.unknown] = 255
        out[self.inscribed] = 253
        out[self.lethal & ~self.inscribed] = 254
        return np.asarray(out, dtype=np.uint8)

    def to_occupancy_grid(self) -> NDArray[np.int8]:
        """``nav_msgs/OccupancyGrid`` data (int8, 0..100, -1 unknown), row-major from (0, 0).

        Uses Nav2's published translation of costmap_2d values: 0 -> 0, 253 -> 99,
        254 -> 100, 255 -> -1 and 1..252 -> 1 + 97 (c - 1) / 251 (integer division).
        """
        return nav2_translate(self.to_costmap_2d())

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write the costmap to ``.npz`` with the keys listed in DESIGN.md."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            p,
            cost=self.cost,
            lethal=self.lethal,
            unknown=self.unknown,
            slope=self.slope,
            roughness=self.roughness,
            density=self.density,
            height=self.height,
            step=self.step,
            solid_factor=self.solid_factor,
            observations=self.observations,
            age_s=self.age_s,
            inscribed=self.inscribed,
            origin=np.asarray(self.origin, dtype=np.float64),
            resolution=np.float64(self.resolution),
            frame_id=np.asarray(self.frame_id),
        )
        return p

    @classmethod
    def load(cls, path: str | Path) -> Costmap:
        """Read a costmap written by :meth:`save` (or any ``.npz`` with the same keys).

        Raises:
            CostmapError: the file is missing, not an npz, or lacks a required key.
        """
        p = Path(path)
        if not p.is_file():
            raise CostmapError(f"costmap file {p} does not exist")
        try:
            data = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise CostmapError(f"costmap file {p} is not a readable .npz: {exc}") from None
        with data:
            missing = [k for k in ("cost", "lethal", "unknown", "origin", "resolution") if k not in data]
            if missing:
                raise CostmapError(f"costmap file {p} lacks keys {missing}; expected keys {list(_NPZ_KEYS)}")
            layers = {k: data[k] for k in (*FEATURE_LAYERS, *RAY_LAYERS) if k in data}
            origin = np.asarray(data["origin"], dtype=np.float64).reshape(-1)
            if origin.shape[0] < 2:
                raise CostmapError(f"costmap file {p}: origin must hold (x, y)")
            return cls(
                cost=data["cost"],
                lethal=data["lethal"],
                unknown=data["unknown"],
                origin=(float(origin[0]), float(origin[1])),
                resolution=float(np.asarray(data["resolution"]).reshape(-1)[0]),
                inscribed=data["inscribed"] if "inscribed" in data else np.zeros((0, 0), bool),
                frame_id=str(data["frame_id"]) if "frame_id" in data else "odom",
                **layers,
            )

    # ------------------------------------------------------------------ summary
    def summary(self) -> dict[str, Any]:
        """Shape, resolution, fractions, mean cost and the rays' median solid factor as plain numbers
        (JSON-ready: the mean cost is None when no cell is known, the median solid factor when no
        ray reached a cell's band; ``observed_fraction``: cells a ray reached)."""
        known = ~self.unknown
        rayed = np.isfinite(self.solid_factor)
        return {
            "shape": list(self.shape),
            "resolution": self.resolution,
            "origin": list(self.origin),
            "lethal_fraction": float(self.lethal.mean()),
            "unknown_fraction": float(self.unknown.mean()),
            "mean_cost": float(self.cost[known].mean()) if known.any() else None,
            "observed_fraction": float(rayed.mean()),
            "median_solid_factor": float(np.median(self.solid_factor[rayed])) if rayed.any() else None,
        }


def nav2_translate(values: NDArray[np.uint8]) -> NDArray[np.int8]:
    """Translate costmap_2d uint8 values to OccupancyGrid int8 exactly as Nav2 publishes them."""
    table = np.zeros(256, dtype=np.int8)
    c = np.arange(1, 253)
    table[1:253] = (1 + (97 * (c - 1)) // 251).astype(np.int8)
    table[253] = 99
    table[254] = 100
    table[255] = -1
    return table[np.asarray(values, dtype=np.uint8)]
