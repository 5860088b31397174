"""Region-of-interest geometry: blocking regions, their hulls, the corridor strip, cell masks.

The planner reports the cells that cut the corridor; the obstacle they belong to (a grass patch
seen deeper as the robot comes closer) is the corridor's lethal cells near them, grouped into
one region (one query), and the part shown to the VLM is cut to the strip the robot traverses
next along the taught path (paper III-B).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.navigation._kernels import box_clusters
from pivot_nav.navigation.records import Pose2
from pivot_nav.transforms import pose_to_matrix

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig

__all__ = [
    "Blocked",
    "Blocking",
    "RoiGeometry",
    "cells_of",
    "disk",
    "group_regions",
    "has_blocking",
    "hull",
    "mask_of",
    "robot_frame_cloud",
]

_SQUARE = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


class Blocked(Protocol):
    """What the navigator reads from a blocking result (the planner's ``NoPath`` or a :class:`Blocking`)."""

    @property
    def blocking_mask(self) -> NDArray[np.bool_]:
        """Grid mask of the cells that cut the corridor."""
        ...

    @property
    def regions(self) -> list[NDArray[np.float64]]:
        """Blocking polygons (odom), nearest first."""
        ...

    @property
    def reason(self) -> str:
        """Why there is no path."""
        ...


@dataclass
class Blocking:
    """A NoPath-shaped result the navigator builds from the corridor's lethal cells."""

    blocking_mask: NDArray[np.bool_]
    regions: list[NDArray[np.float64]]
    reason: str


class PathLike(Protocol):
    """The taught-path interface (``pivot_nav.planning.TaughtPath``)."""

    @property
    def length(self) -> float:
        """Path length (m)."""
        ...

    def project(self, x: float, y: float, *, last_p: float | None = None) -> tuple[float, float]:
        """(p, q) of a point."""
        ...

    def to_pq(self, xy: Any, *, p_hint: float | None = None, window: float | None = None) -> Any:
        """(N, 2) curvilinear coordinates of points."""
        ...


def has_blocking(result: Blocked) -> bool:
    """Whether a blocking result names any cell or region."""
    return bool(len(result.regions)) or bool(np.asarray(result.blocking_mask).any())


def robot_frame_cloud(scan: PointCloud, sensor_pose: Any, pose: Pose2, *, lidar_height: float) -> PointCloud:
    """Express a scan (sensor frame) in the gravity-aligned robot frame at ``pose``.

    Robot frame: x forward, y left, z up, origin on the ground under the robot, so that
    ``to_frame2d`` of odom points gives the robot-frame (x, y) exactly (as ``Query.roi_world``
    assumes). ``sensor_pose`` is the LiDAR pose in odom (6-vector or 4x4).
    """
    T = np.asarray(sensor_pose, dtype=np.float64)
    T = T if T.shape == (4, 4) else pose_to_matrix(T)
    x, y, yaw = (float(v) for v in pose)
    ground_z = float(T[2, 3]) - lidar_height
    c, s = np.cos(yaw), np.sin(yaw)
    Rz_inv = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    R = Rz_inv @ T[:3, :3]
    t = Rz_inv @ (T[:3, 3] - np.array([x, y, ground_z]))
    return scan.transformed(R, t, frame_id="base_link")


def cells_of(costmap: Costmap, xy: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Grid indices of the points of ``xy`` that fall inside ``costmap``."""
    i, j = costmap.world_to_cell(xy)
    inside = costmap.in_bounds(i, j)
    return i[inside], j[inside]


def mask_of(costmap: Costmap, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Grid mask of the cells holding the points ``xy``."""
    mask = np.zeros(costmap.shape, dtype=bool)
    i, j = cells_of(costmap, xy)
    mask[i, j] = True
    return mask


def disk(radius_cells: float) -> NDArray[np.bool_]:
    """A boolean disk structuring element of the given radius in cells."""
    r = int(np.floor(radius_cells + 1e-9))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return np.asarray((xx**2 + yy**2) <= radius_cells**2 + 1e-9)


def _cell_squares(xy: NDArray[np.float64], resolution: float) -> NDArray[np.float64]:
    """(N*4, 2) corners of the cells centred at ``xy``."""
    return (xy[:, None, :] + resolution * _SQUARE[None, :, :]).reshape(-1, 2)


@dataclass(frozen=True)
class RoiGeometry:
    """The corridor and ROI rules of one navigator.

    Attributes:
        path: the taught path.
        window_m: the planner's window length (m).
        q_max: the corridor half-width (m).
        inflation_m: the planner's footprint inflation (m): lethal cells this close to the
            corridor close it too.
        strip_m: ROI cut to the cells within this distance of the taught path (m).
        cluster_m: blocking fragments closer than this form one region (m).
        margin_m: margin added around a region when it is revised and matched (m).
    """

    path: PathLike
    window_m: float
    q_max: float
    inflation_m: float
    strip_m: float
    cluster_m: float
    margin_m: float

    @classmethod
    def from_config(cls, path: PathLike, cfg: PivotConfig) -> RoiGeometry:
        """The rules of the planner and navigation sections (inflation: the planner's, else the
        robot's inscribed radius)."""
        planner, nav = cfg.planner, cfg.navigation
        inflation = planner.inflation_radius
        inflation_m = float(inflation) if inflation is not None else float(cfg.robot.inscribed_radius)
        return cls(
            path, planner.window_length, planner.q_max, inflation_m,
            nav.roi_strip_m, nav.roi_cluster_m, nav.roi_margin_m,
        )  # fmt: skip

    def _pq(self, xy: NDArray[np.float64], p0: float) -> NDArray[np.float64]:
        pq = self.path.to_pq(xy, p_hint=p0, window=self.window_m + 5.0)
        return np.asarray(pq, dtype=np.float64).reshape(-1, 2)

    def corridor_blocking(
        self, p0: float, costmap: Costmap, *, ahead_m: float | None = None
    ) -> Blocking | None:
        """The corridor's lethal cells from ``p0`` to ``ahead_m`` (default: the window) as a result."""
        lethal = costmap.lethal & ~costmap.inscribed
        i, j = np.nonzero(lethal)
        if i.size == 0:
            return None
        xy = costmap.cell_to_world(i, j)
        pq = self._pq(xy, p0)
        keep = self._corridor_keep(pq, p0, ahead_m)
        if not keep.any():
            return None
        mask = np.zeros(costmap.shape, dtype=bool)
        mask[i[keep], j[keep]] = True
        order = np.argsort(pq[keep, 0])
        cells = xy[keep][order]
        regions = list(cells[:, None, :] + costmap.resolution * _SQUARE[None, :, :])
        return Blocking(blocking_mask=mask, regions=regions, reason="corridor lethal cells")

    def _corridor_keep(self, pq: NDArray[np.float64], p0: float, ahead_m: float | None) -> NDArray[np.bool_]:
        """Which (p, q) points lie in the corridor from ``p0`` to ``ahead_m`` (default: the window).

        Points within the footprint inflation of the corridor close it too: beside it and just
        beyond the window end (they can block the whole end segment).
        """
        reach = self.window_m if ahead_m is None else ahead_m
        margin = self.inflation_m
        along = (pq[:, 0] >= p0) & (pq[:, 0] <= p0 + reach + margin)
        return np.asarray(along & (np.abs(pq[:, 1]) <= self.q_max + margin))

    def in_corridor(self, p0: float, xy: NDArray[np.float64], *, ahead_m: float | None = None) -> bool:
        """Whether any point of ``xy`` (odom) lies in the corridor from ``p0`` to ``ahead_m``
        (default: the window), within the footprint inflation of its sides and end."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return bool(pts.shape[0]) and bool(self._corridor_keep(self._pq(pts, p0), p0, ahead_m).any())

    def behind(self, p0: float, xy: NDArray[np.float64], *, lead_m: float = 0.0) -> bool:
        """Whether no point of ``xy`` (odom) lies further along the taught path than ``p0 + lead_m``."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return not pts.shape[0] or bool((self._pq(pts, p0)[:, 0] <= p0 + lead_m).all())

    def rois(self, p0: float, geometric: Costmap, result: Blocked) -> list[NDArray[np.float64]]:
        """Regions of interest of a blocking result: its fragments with the corridor's lethal cells
        near them (the whole visible obstacle is one query)."""
        own = list(result.regions)
        extra = self.corridor_blocking(p0, geometric)
        more = list(extra.regions) if extra is not None else []
        groups = group_regions([*own, *more], gap_m=self.cluster_m, pad=0.0, members=True)
        polys = [poly for poly, idx in groups if any(k < len(own) for k in idx)]
        return [part for poly in polys for part in self.on_path(p0, geometric, poly, result)]

    def on_path(
        self, p0: float, costmap: Costmap, poly: NDArray[np.float64], result: Blocked
    ) -> list[NDArray[np.float64]]:
        """The parts of a region where the robot traverses next.

        Its lethal cells within ``strip_m`` of the taught path, when it has any. A region with
        none on the path closes the corridor from beside it (with its inflation): it is kept
        whole when it lies on one side of the path, and split into one region per side when it
        lies on both (the walls of a narrow passage): the hull of both would cover the way
        between them, which neither is on, and a no-go answer about the walls would close it.
        """
        mask = self.region_cells(costmap, poly, np.asarray(result.blocking_mask, dtype=bool))
        mask &= costmap.lethal & ~costmap.inscribed
        i, j = np.nonzero(mask)
        if i.size == 0:
            return [poly]
        xy = costmap.cell_to_world(i, j)
        q = self._pq(xy, p0)[:, 1]
        on = np.abs(q) <= self.strip_m
        if on.any():
            return [hull(_cell_squares(xy[on], costmap.resolution))]
        sides = [side for side in (q > 0.0, q < 0.0) if side.any()]
        if len(sides) < 2:
            return [poly]
        return [hull(_cell_squares(xy[side], costmap.resolution)) for side in sides]

    @staticmethod
    def region_cells(
        costmap: Costmap, polygon: NDArray[np.float64], blocking: NDArray[np.bool_]
    ) -> NDArray[np.bool_]:
        """Cells of a region: inside its polygon, plus blocking cells in its bounding box."""
        mask = costmap.polygon_mask(polygon)
        if blocking.shape == costmap.shape:
            # Blocking cells inside the polygon's bounding box belong to it even if the hull is thin.
            X, Y = costmap.cell_centers()
            lo, hi = polygon.min(axis=0) - costmap.resolution, polygon.max(axis=0) + costmap.resolution
            box = (lo[0] <= X) & (hi[0] >= X) & (lo[1] <= Y) & (hi[1] >= Y)
            mask |= blocking & box
        if not mask.any():
            i, j = costmap.world_to_cell(polygon)
            ok = costmap.in_bounds(i, j)
            mask[i[ok], j[ok]] = True
        return np.asarray(mask, dtype=bool)

    def grown(self, costmap: Costmap, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """``mask`` grown by the ROI margin."""
        r = self.margin_m / costmap.resolution
        return np.asarray(ndimage.binary_dilation(mask, structure=disk(r)) if r >= 1.0 else mask, dtype=bool)

    def shown(self, costmap: Costmap, polygon: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Cells of a queried ROI polygon grown by the ROI margin: what the VLM was shown."""
        return self.grown(costmap, np.asarray(costmap.polygon_mask(polygon), dtype=bool))

    def dilated_xy(self, costmap: Costmap, mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        """Odom centres of ``mask`` grown by the ROI margin."""
        i, j = np.nonzero(self.grown(costmap, mask))
        return costmap.cell_to_world(i, j)

    def block_end(self, p0: float, regions: Sequence[NDArray[np.float64]]) -> float:
        """Largest progress along the taught path covered by ``regions`` (``p0`` when empty)."""
        pts = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in regions]
        pts = [r for r in pts if r.shape[0]]
        if not pts:
            return p0
        return max(p0, float(self._pq(np.concatenate(pts), p0)[:, 0].max()))

    def blocked_extent(
        self, p0: float, result: Blocked, extra: Sequence[NDArray[np.float64]], costmap: Costmap | None
    ) -> tuple[list[NDArray[np.float64]], float]:
        """What stops the robot, for an intervention: the regions and the progress where they end.

        The regions are the result's polygons and ``extra`` (whole ROIs assessed no-go); when
        they end at ``p0`` or behind it, the end is that of the result's blocking cells on
        ``costmap``.
        """
        regions = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in result.regions]
        regions += extra
        end = self.block_end(p0, regions)
        blocking = np.asarray(result.blocking_mask, dtype=bool)
        if end <= p0 and costmap is not None and blocking.shape == costmap.shape:
            i, j = np.nonzero(blocking)
            end = self.block_end(p0, [costmap.cell_to_world(i, j)])
        return regions, end


def group_regions(regions: Sequence[Any], *, gap_m: float, pad: float, members: bool = False) -> list[Any]:
    """Merge the planner's blocking fragments into regions of interest.

    A cut through sparse returns (vegetation) comes back as many small fragments; fragments whose
    bounding boxes are closer than ``gap_m`` form one ROI, the convex hull of their vertices
    grown by ``pad / 2``. Order: the cluster of the first (nearest) fragment first. With
    ``members`` each item is ``(polygon, indices of the fragments in it)``.
    """
    index, polys = _roi_polygons(regions, max(pad, 0.05))
    if not polys:
        return []
    n = len(polys)
    counts = np.array([p.shape[0] for p in polys])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    allpts = np.concatenate(polys)
    lo = np.minimum.reduceat(allpts, starts, axis=0)
    hi = np.maximum.reduceat(allpts, starts, axis=0)
    # Clusters in the order of their first fragment; fragments of a cluster in index order.
    cluster = box_clusters(np.ascontiguousarray(lo), np.ascontiguousarray(hi), float(gap_m))
    order = np.argsort(cluster, kind="stable")
    bounds = np.flatnonzero(np.diff(cluster[order])) + 1
    pt_cluster = cluster[np.repeat(np.arange(n), counts)]  # of each vertex
    pt_order = np.argsort(pt_cluster, kind="stable")
    pt_bounds = np.flatnonzero(np.diff(pt_cluster[pt_order])) + 1
    out = []
    for group, pts_idx in zip(np.split(order, bounds), np.split(pt_order, pt_bounds), strict=True):
        pts = allpts[pts_idx]
        poly = hull(_cell_squares(pts, pad) if pad > 0 else pts)
        out.append((poly, [index[k] for k in group]) if members else poly)
    return out


def hull(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull of points (their bounding box when degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        h = ConvexHull(pts)
    except QhullError:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    return np.asarray(pts[h.vertices], dtype=np.float64)


def _roi_polygons(regions: Sequence[Any], resolution: float) -> tuple[list[int], list[NDArray[np.float64]]]:
    """Query-ready polygons of ``regions`` and their indices (regions without a finite vertex dropped).

    The planner's fragments are mostly cell squares: regions with the same vertex count are
    checked together (finite vertices, area by the shoelace formula); the rest one by one.
    """
    arrays = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in regions]
    out: dict[int, NDArray[np.float64]] = {}
    by_count: dict[int, list[int]] = {}
    for k, a in enumerate(arrays):
        by_count.setdefault(a.shape[0], []).append(k)
    for n, ks in by_count.items():
        if n < 3:
            for k in ks:
                q = _as_roi_polygon(arrays[k], resolution)
                if q is not None:
                    out[k] = q
            continue
        stack = np.stack([arrays[k] for k in ks])
        finite = np.isfinite(stack).all(axis=(1, 2))
        x, y = stack[..., 0], stack[..., 1]
        area = 0.5 * np.abs(
            np.einsum("ij,ij->i", x, np.roll(y, -1, axis=1))
            - np.einsum("ij,ij->i", y, np.roll(x, -1, axis=1))
        )
        for k, ok in zip(ks, finite & (area > 1e-9), strict=True):
            if ok:
                out[k] = arrays[k]
            else:
                q = _as_roi_polygon(arrays[k], resolution)
                if q is not None:
                    out[k] = q
    index = sorted(out)
    return index, [out[k] for k in index]


def _as_roi_polygon(poly: Any, resolution: float) -> NDArray[np.float64] | None:
    """A query-ready polygon (>= 3 vertices with area); a degenerate one becomes its padded box."""
    pts = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] == 0:
        return None
    if pts.shape[0] >= 3:
        x, y = pts[:, 0], pts[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
        if area > 1e-9:
            return pts
    lo = pts.min(axis=0) - 0.5 * resolution
    hi = pts.max(axis=0) + 0.5 * resolution
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
