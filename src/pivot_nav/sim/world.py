"""The 2.5-D world: ground height and material per cell plus objects with a footprint and a height band.

Objects (boxes, circles, polygons) are rasterised into per-cell layers that the ray marcher and
the robot read directly: object bottom / top heights (absolute z), object material and density
(a factor on the material's porosity). One object per cell; a later object replaces an earlier
one where they overlap. Cell (i, j) is row i along y and column j along x, as in the costmap.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap.polygon import points_in_polygon
from pivot_nav.sim.errors import SimError
from pivot_nav.sim.materials import MATERIALS, NO_MATERIAL, MaterialTable

__all__ = ["BLOCK", "World", "WorldBuilder", "WorldObject"]

BLOCK = 8
"""Cells per side of the coarse blocks the ray marcher skips over."""

F32 = NDArray[np.float32]


@dataclass(frozen=True)
class WorldObject:
    """An object: footprint polygon (odom xy), height band above the local ground, material.

    ``density`` scales the material's ray stop rate (porous materials only); ``kind`` is a
    free label (e.g. ``"stopper"``, ``"vegetation"``, ``"wall"``) scenarios use to select objects.
    """

    name: str
    material: str
    polygon: NDArray[np.float64]
    bottom: float = 0.0
    top: float = 1.0
    density: float = 1.0
    kind: str = ""

    @staticmethod
    def box(
        name: str,
        material: str,
        center: tuple[float, float],
        size: tuple[float, float],
        *,
        yaw: float = 0.0,
        bottom: float = 0.0,
        top: float = 1.0,
        density: float = 1.0,
        kind: str = "",
    ) -> WorldObject:
        """A rectangle of ``size`` (along its x, along its y) centred at ``center``, rotated by ``yaw``."""
        hx, hy = 0.5 * size[0], 0.5 * size[1]
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = np.cos(yaw), np.sin(yaw)
        poly = corners @ np.array([[c, s], [-s, c]]) + np.asarray(center, dtype=np.float64)
        return WorldObject(name, material, poly, bottom, top, density, kind)

    @staticmethod
    def circle(
        name: str,
        material: str,
        center: tuple[float, float],
        radius: float,
        *,
        bottom: float = 0.0,
        top: float = 1.0,
        density: float = 1.0,
        kind: str = "",
        sides: int = 16,
    ) -> WorldObject:
        """A circle approximated by a regular polygon."""
        a = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
        poly = np.stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)], axis=1)
        return WorldObject(name, material, poly, bottom, top, density, kind)

    @staticmethod
    def segment(
        name: str,
        material: str,
        start: tuple[float, float],
        end: tuple[float, float],
        width: float,
        *,
        bottom: float = 0.0,
        top: float = 1.0,
        density: float = 1.0,
        kind: str = "",
    ) -> WorldObject:
        """A strip of ``width`` from ``start`` to ``end`` (walls, fences, branches, curbs)."""
        p0, p1 = np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64)
        d = p1 - p0
        length = float(np.hypot(*d))
        center = (float((p0[0] + p1[0]) / 2), float((p0[1] + p1[1]) / 2))
        yaw = float(np.arctan2(d[1], d[0]))
        return WorldObject.box(
            name,
            material,
            center,
            (length, width),
            yaw=yaw,
            bottom=bottom,
            top=top,
            density=density,
            kind=kind,
        )


@dataclass
class World:
    """Rasterised 2.5-D world (odom frame).

    Attributes:
        origin: world (x, y) of the lower-left corner of cell (0, 0).
        resolution: cell size (m).
        ground_z: (H, W) ground height (m).
        ground_mat: (H, W) uint8 ground material id.
        obj_bottom, obj_top: (H, W) absolute z band of the object in the cell (NaN: none).
        obj_mat: (H, W) uint8 object material id (:data:`NO_MATERIAL`: none).
        obj_density: (H, W) factor on the object material's ray stop rate.
        block_zmax: (ceil(H/BLOCK), ceil(W/BLOCK)) highest surface in each block.
        materials: the material table the ids refer to.
        objects: the objects that were rasterised.
        default_material: ground material outside the raster.
    """

    origin: tuple[float, float]
    resolution: float
    ground_z: F32
    ground_mat: NDArray[np.uint8]
    obj_bottom: F32
    obj_top: F32
    obj_mat: NDArray[np.uint8]
    obj_density: F32
    block_zmax: F32
    materials: MaterialTable = field(default_factory=lambda: MATERIALS)
    objects: list[WorldObject] = field(default_factory=list)
    default_material: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the rasters."""
        return (int(self.ground_z.shape[0]), int(self.ground_z.shape[1]))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the raster."""
        h, w = self.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + w * self.resolution, y0 + h * self.resolution)

    @property
    def z_max(self) -> float:
        """Highest surface anywhere in the world (m)."""
        return float(np.max(self.block_zmax)) if self.block_zmax.size else 0.0

    def cells(self, xy: Any) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """Row, column indices (clipped) and an in-bounds mask of (N, 2) points."""
        from pivot_nav.sim._cells import raster_cells

        p = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        h, w = self.shape
        return raster_cells(p, float(self.origin[0]), float(self.origin[1]), float(self.resolution), h, w)  # type: ignore[no-any-return]

    def posed_cells(
        self, body: NDArray[np.float64], x: float, y: float, yaw: float
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """:meth:`cells` of body-frame points (N, 2) at the pose (x, y, yaw) in the world."""
        from pivot_nav.sim._cells import posed_cells

        h, w = self.shape
        return posed_cells(  # type: ignore[no-any-return]
            body, float(x), float(y), float(yaw), float(self.origin[0]), float(self.origin[1]),
            float(self.resolution), h, w,
        )  # fmt: skip

    def posed_ground_heights(
        self, body: NDArray[np.float64], x: float, y: float, yaw: float
    ) -> NDArray[np.float64]:
        """Ground height (N,) under body-frame points (N, 2) at the pose (x, y, yaw); 0 outside the raster."""
        from pivot_nav.sim._cells import posed_ground_heights

        return posed_ground_heights(  # type: ignore[no-any-return]
            body, float(x), float(y), float(yaw), float(self.origin[0]), float(self.origin[1]),
            float(self.resolution), self.ground_z,
        )  # fmt: skip

    def ground_height_at(self, xy: Any) -> NDArray[np.float64]:
        """Ground height (N,) at points; 0 outside the raster."""
        return self.ground_height_in(*self.cells(xy))

    def ground_material_at(self, xy: Any) -> NDArray[np.intp]:
        """Ground material id (N,) at points."""
        return self.ground_material_in(*self.cells(xy))

    def object_material_at(self, xy: Any) -> NDArray[np.intp]:
        """Object material id (N,) at points (:data:`NO_MATERIAL` where there is none)."""
        return self.object_material_in(*self.cells(xy))

    def ground_height_in(
        self, i: NDArray[np.intp], j: NDArray[np.intp], inside: NDArray[np.bool_]
    ) -> NDArray[np.float64]:
        """:meth:`ground_height_at` of cells given by :meth:`cells` (or :meth:`posed_cells`)."""
        return np.where(inside, self.ground_z[i, j], 0.0).astype(np.float64)

    def ground_material_in(
        self, i: NDArray[np.intp], j: NDArray[np.intp], inside: NDArray[np.bool_]
    ) -> NDArray[np.intp]:
        """:meth:`ground_material_at` of cells given by :meth:`cells` (or :meth:`posed_cells`)."""
        return np.where(inside, self.ground_mat[i, j], self.default_material).astype(np.intp)

    def object_material_in(
        self, i: NDArray[np.intp], j: NDArray[np.intp], inside: NDArray[np.bool_]
    ) -> NDArray[np.intp]:
        """:meth:`object_material_at` of cells given by :meth:`cells` (or :meth:`posed_cells`)."""
        return np.where(inside, self.obj_mat[i, j], NO_MATERIAL).astype(np.intp)

    def material_at(self, xy: Any) -> NDArray[np.intp]:
        """Material id (N,) the robot would touch: the object's if there is one, else the ground's."""
        obj = self.object_material_at(xy)
        return np.where(obj != NO_MATERIAL, obj, self.ground_material_at(xy))

    def blocking_at(self, xy: Any, *, clearance: float = 0.2, height: float = 0.83) -> NDArray[np.bool_]:
        """True (N,) where a non-traversable object occupies the band [clearance, height] above ground."""
        return self.blocking_in(*self.cells(xy), clearance=clearance, height=height)

    def blocking_in(
        self,
        i: NDArray[np.intp],
        j: NDArray[np.intp],
        inside: NDArray[np.bool_],
        *,
        clearance: float = 0.2,
        height: float = 0.83,
    ) -> NDArray[np.bool_]:
        """:meth:`blocking_at` of cells given by :meth:`cells` (or :meth:`posed_cells`)."""
        mat = self.obj_mat[i, j]
        has = inside & (mat != NO_MATERIAL)
        trav = self.materials.traversable[np.where(has, mat, 0)]
        g = self.ground_z[i, j]
        band = (self.obj_top[i, j] - g > clearance) & (self.obj_bottom[i, j] - g < height)
        return np.asarray(has & ~trav & band)

    def footprint_blocked(
        self, body: NDArray[np.float64], x: float, y: float, yaw: float, *, clearance: float, height: float
    ) -> bool:
        """:meth:`blocking_in` of body-frame points (N, 2) at the pose (x, y, yaw), any of them."""
        from pivot_nav.sim._cells import footprint_blocked

        return bool(
            footprint_blocked(
                body, float(x), float(y), float(yaw), float(self.origin[0]), float(self.origin[1]),
                float(self.resolution), self.obj_mat, self.obj_top, self.obj_bottom, self.ground_z,
                NO_MATERIAL, self.materials.traversable, float(clearance), float(height),
            )
        )  # fmt: skip

    def footprint_surface(
        self, body: NDArray[np.float64], x: float, y: float, yaw: float
    ) -> tuple[int, NDArray[np.float64], float]:
        """What the wheels touch under body-frame points at a pose: the most common material, the
        means of ``materials.surface_props`` and the mean vegetation drag (see
        :func:`~pivot_nav.sim._cells.footprint_surface`)."""
        from pivot_nav.sim._cells import footprint_surface

        mats = self.materials
        material, means, drag = footprint_surface(
            body, float(x), float(y), float(yaw), float(self.origin[0]), float(self.origin[1]),
            float(self.resolution), self.obj_mat, self.ground_mat, int(self.default_material),
            NO_MATERIAL, mats.traversable, mats.surface_props, mats.drag,
        )  # fmt: skip
        return int(material), means, float(drag)

    def traversable_at(self, xy: Any, *, clearance: float = 0.2, height: float = 0.83) -> NDArray[np.bool_]:
        """Ground truth (N,): can a robot of ``height`` with ``clearance`` drive over each point."""
        ground_ok = self.materials.traversable[self.ground_material_at(xy)]
        return np.asarray(ground_ok & ~self.blocking_at(xy, clearance=clearance, height=height))

    def cell_centers_in(self, polygon: Any) -> NDArray[np.float64]:
        """Centres (K, 2) of the cells whose centre lies inside ``polygon`` (at least the nearest cell)."""
        poly = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
        r = self.resolution
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        xs = np.arange(np.floor(lo[0] / r) * r + r / 2, hi[0], r)
        ys = np.arange(np.floor(lo[1] / r) * r + r / 2, hi[1], r)
        if xs.size == 0 or ys.size == 0:
            return np.asarray(poly.mean(axis=0, keepdims=True), dtype=np.float64)
        gx, gy = np.meshgrid(xs, ys)
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        inside = points_in_polygon(pts, poly)
        return pts[inside] if inside.any() else poly.mean(axis=0, keepdims=True)

    def without(self, names: Iterable[str]) -> World:
        """A copy of the world with the named objects removed (e.g. stoppers for the teach drive)."""
        drop = set(names)
        keep = [o for o in self.objects if o.name not in drop]
        removed = [o for o in self.objects if o.name in drop]
        out = replace(
            self,
            obj_bottom=self.obj_bottom.copy(),
            obj_top=self.obj_top.copy(),
            obj_mat=self.obj_mat.copy(),
            obj_density=self.obj_density.copy(),
            block_zmax=self.block_zmax.copy(),
            objects=keep,
        )
        if not removed:
            return out
        h, w = self.shape
        boxes = []
        for o in removed:
            i0, i1, j0, j1 = _bbox_cells(o.polygon, self.origin, self.resolution, (h, w), pad=1)
            out.obj_mat[i0:i1, j0:j1] = NO_MATERIAL
            out.obj_bottom[i0:i1, j0:j1] = np.nan
            out.obj_top[i0:i1, j0:j1] = np.nan
            out.obj_density[i0:i1, j0:j1] = 0.0
            boxes.append((i0, i1, j0, j1))
        for o in keep:
            oi0, oi1, oj0, oj1 = _bbox_cells(o.polygon, self.origin, self.resolution, (h, w), pad=1)
            for i0, i1, j0, j1 in boxes:
                if oi0 < i1 and i0 < oi1 and oj0 < j1 and j0 < oj1:
                    _rasterise(out, o, clip=(i0, i1, j0, j1))
        for i0, i1, j0, j1 in boxes:
            _update_blocks(out, i0, i1, j0, j1)
        return out


def _bbox_cells(
    poly: NDArray[np.float64], origin: tuple[float, float], res: float, shape: tuple[int, int], pad: int = 0
) -> tuple[int, int, int, int]:
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    j0 = max(int(np.floor((lo[0] - origin[0]) / res)) - pad, 0)
    j1 = min(int(np.floor((hi[0] - origin[0]) / res)) + 1 + pad, shape[1])
    i0 = max(int(np.floor((lo[1] - origin[1]) / res)) - pad, 0)
    i1 = min(int(np.floor((hi[1] - origin[1]) / res)) + 1 + pad, shape[0])
    return i0, i1, j0, j1


def _box_centres(
    origin: tuple[float, float], res: float, box: tuple[int, int, int, int]
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Rows, columns and centres (K, 2) of the cells of ``box`` (i0, i1, j0, j1), row by row."""
    i0, i1, j0, j1 = box
    jj, ii = (g.ravel() for g in np.meshgrid(np.arange(j0, j1), np.arange(i0, i1)))
    return ii, jj, np.stack([origin[0] + (jj + 0.5) * res, origin[1] + (ii + 0.5) * res], axis=1)


def _segment_distance(pts: NDArray[np.float64], poly: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance (N,) of points to the boundary of a polygon."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    ap = pts[:, None, :] - a[None, :, :]
    denom = np.maximum((ab**2).sum(axis=1), 1e-12)
    t = np.clip((ap * ab[None]).sum(axis=2) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.asarray(np.sqrt(((pts[:, None, :] - closest) ** 2).sum(axis=2)).min(axis=1))


def _min_width(poly: NDArray[np.float64]) -> float:
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    perimeter = float(np.hypot(*(np.roll(poly, -1, axis=0) - poly).T).sum())
    return 4.0 * area / max(perimeter, 1e-12)


def _rasterise(world: World, obj: WorldObject, clip: tuple[int, int, int, int] | None = None) -> None:
    h, w = world.shape
    res = world.resolution
    i0, i1, j0, j1 = _bbox_cells(obj.polygon, world.origin, res, (h, w), pad=1)
    if clip is not None:
        i0, i1, j0, j1 = max(i0, clip[0]), min(i1, clip[1]), max(j0, clip[2]), min(j1, clip[3])
    if i0 >= i1 or j0 >= j1:
        return
    ii, jj, pts = _box_centres(world.origin, res, (i0, i1, j0, j1))
    sel = points_in_polygon(pts, obj.polygon)
    if _min_width(obj.polygon) < 4.0 * res:
        # Thin objects (fences, branches) still cover every cell they cross.
        sel |= _segment_distance(pts, obj.polygon) <= 0.5 * res
    if not sel.any():
        return
    ri, rj = ii[sel], jj[sel]
    g = world.ground_z[ri, rj]
    world.obj_mat[ri, rj] = world.materials.id(obj.material)
    world.obj_bottom[ri, rj] = g + obj.bottom
    world.obj_top[ri, rj] = g + obj.top
    world.obj_density[ri, rj] = obj.density


def _update_blocks(world: World, i0: int, i1: int, j0: int, j1: int) -> None:
    b0i, b1i = i0 // BLOCK, (i1 + BLOCK - 1) // BLOCK
    b0j, b1j = j0 // BLOCK, (j1 + BLOCK - 1) // BLOCK
    sub = _block_max(
        world.ground_z[b0i * BLOCK : b1i * BLOCK, b0j * BLOCK : b1j * BLOCK],
        world.obj_top[b0i * BLOCK : b1i * BLOCK, b0j * BLOCK : b1j * BLOCK],
    )
    world.block_zmax[b0i : b0i + sub.shape[0], b0j : b0j + sub.shape[1]] = sub


def _block_max(ground: F32, top: F32) -> F32:
    h, w = ground.shape
    bh, bw = (h + BLOCK - 1) // BLOCK, (w + BLOCK - 1) // BLOCK
    surf = np.full((bh * BLOCK, bw * BLOCK), -np.inf, dtype=np.float32)
    surf[:h, :w] = np.fmax(ground, top)
    return np.asarray(surf.reshape(bh, BLOCK, bw, BLOCK).max(axis=(1, 3)), dtype=np.float32)


class WorldBuilder:
    """Builds a :class:`World`: ground height and materials first, then objects, then ``build()``."""

    def __init__(
        self,
        bounds: tuple[float, float, float, float],
        *,
        resolution: float = 0.1,
        ground_material: str = "asphalt",
        materials: MaterialTable | None = None,
    ) -> None:
        x_min, y_min, x_max, y_max = bounds
        if not (x_max > x_min and y_max > y_min) or resolution <= 0:
            raise SimError(f"world bounds {bounds} must have x_max > x_min, y_max > y_min and resolution > 0")
        self.materials = materials or MATERIALS
        self.resolution = float(resolution)
        self.origin = (
            float(np.floor(x_min / resolution) * resolution),
            float(np.floor(y_min / resolution) * resolution),
        )
        w = int(np.ceil((x_max - self.origin[0]) / resolution))
        h = int(np.ceil((y_max - self.origin[1]) / resolution))
        self.shape = (h, w)
        self.ground_z = np.zeros((h, w), dtype=np.float32)
        self.default_material = self.materials.id(ground_material)
        self.ground_mat = np.full((h, w), self.default_material, dtype=np.uint8)
        self.objects: list[WorldObject] = []

    def cell_centers(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """x (W,) and y (H,) coordinates of the cell centres."""
        h, w = self.shape
        xs = self.origin[0] + (np.arange(w) + 0.5) * self.resolution
        ys = self.origin[1] + (np.arange(h) + 0.5) * self.resolution
        return np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)

    def set_ground_height(
        self, fn: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[Any]]
    ) -> None:
        """Set the ground height from ``fn(X, Y)`` evaluated on the cell-centre grid (row by row blocks)."""
        xs, ys = self.cell_centers()
        step = max(1, 2_000_000 // max(1, xs.size))
        for r0 in range(0, ys.size, step):
            gx, gy = np.meshgrid(xs, ys[r0 : r0 + step])
            self.ground_z[r0 : r0 + step] = np.asarray(fn(gx, gy), dtype=np.float32)

    def paint_polygon(self, polygon: Any, material: str) -> None:
        """Set the ground material of the cells whose centre lies inside ``polygon``."""
        poly = np.asarray(polygon, dtype=np.float64)
        i0, i1, j0, j1 = _bbox_cells(poly, self.origin, self.resolution, self.shape)
        if i0 >= i1 or j0 >= j1:
            return
        ii, jj, pts = _box_centres(self.origin, self.resolution, (i0, i1, j0, j1))
        inside = points_in_polygon(pts, poly)
        self.ground_mat[ii[inside], jj[inside]] = self.materials.id(material)

    def add(self, obj: WorldObject) -> WorldObject:
        """Add an object (rasterised in :meth:`build`, in the order added)."""
        self.materials.id(obj.material)
        if not obj.top > obj.bottom:
            raise SimError(f"object {obj.name!r}: top {obj.top} must exceed bottom {obj.bottom}")
        self.objects.append(obj)
        return obj

    def build(self) -> World:
        """Rasterise the objects and return the :class:`World`."""
        h, w = self.shape
        world = World(
            origin=self.origin,
            resolution=self.resolution,
            ground_z=self.ground_z,
            ground_mat=self.ground_mat,
            obj_bottom=np.full((h, w), np.nan, dtype=np.float32),
            obj_top=np.full((h, w), np.nan, dtype=np.float32),
            obj_mat=np.full((h, w), NO_MATERIAL, dtype=np.uint8),
            obj_density=np.zeros((h, w), dtype=np.float32),
            block_zmax=np.zeros((1, 1), dtype=np.float32),
            materials=self.materials,
            objects=list(self.objects),
            default_material=self.default_material,
        )
        for obj in self.objects:
            _rasterise(world, obj)
        world.block_zmax = _block_max(world.ground_z, world.obj_top)
        return world
