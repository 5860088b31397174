"""A semantic query: one scan and the region of interest the planner could not cross."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap.polygon import points_in_polygon
from pivot_nav.semantic.errors import QueryError
from pivot_nav.transforms import from_frame2d

__all__ = ["Query"]


@dataclass(frozen=True, eq=False)
class Query:
    """What the assessor is asked about.

    Attributes:
        cloud: the scan in the ROBOT frame (x forward, y left, z up, origin at the robot).
            Organised clouds keep their (H, W) layout, which the intensity views use.
        roi_polygon: (K, 2) polygon of the region of interest in the robot frame, or None.
        roi_mask: (N,) boolean mask of ROI points, or None. When both are given the mask
            decides which points are ROI points and the polygon is what ``roi_world`` maps.
        pose: robot pose (x, y, yaw) in odom, or None; lets an assessor place the ROI in the world.
        region_id: optional label of the blocked region (for logs).
    """

    cloud: PointCloud
    roi_polygon: NDArray[np.float64] | None = None
    roi_mask: NDArray[np.bool_] | None = None
    pose: tuple[float, float, float] | None = None
    region_id: str | None = None

    def __post_init__(self) -> None:
        if self.roi_polygon is None and self.roi_mask is None:
            raise QueryError("a query needs roi_polygon (K, 2) in the robot frame or roi_mask (N,) bool")
        if self.roi_polygon is not None:
            poly = np.asarray(self.roi_polygon, dtype=np.float64)
            if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3 or not np.isfinite(poly).all():
                raise QueryError(
                    f"roi_polygon must be (K>=3, 2) finite robot-frame vertices, got shape {poly.shape}"
                )
            object.__setattr__(self, "roi_polygon", poly)
        if self.roi_mask is not None:
            mask = np.asarray(self.roi_mask)
            if mask.dtype != np.bool_ or mask.shape != (len(self.cloud),):
                raise QueryError(
                    f"roi_mask must be a bool array of shape ({len(self.cloud)},), "
                    f"got {mask.dtype} {mask.shape}"
                )
            object.__setattr__(self, "roi_mask", mask)
        if self.pose is not None:
            p = tuple(float(v) for v in np.asarray(self.pose, dtype=np.float64).reshape(-1))
            if len(p) != 3 or not all(np.isfinite(p)):
                raise QueryError(f"pose must be (x, y, yaw) in odom, got {self.pose!r}")
            object.__setattr__(self, "pose", p)

    def valid_points(self) -> NDArray[np.bool_]:
        """(N,) mask of real returns: finite and not the all-zero no-return some drivers write."""
        xyz = self.cloud.xyz
        finite = np.isfinite(xyz).all(axis=1)
        zero = (xyz == 0).all(axis=1)
        return np.asarray(finite & ~zero)

    def roi_points_mask(self) -> NDArray[np.bool_]:
        """(N,) mask of the ROI points (never a no-return)."""
        valid = self.valid_points()
        if self.roi_mask is not None:
            return np.asarray(self.roi_mask & valid)
        inside = np.zeros(len(self.cloud), dtype=bool)
        poly = self.roi_polygon
        assert poly is not None
        xy = self.cloud.xyz[:, :2]
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        with np.errstate(invalid="ignore"):
            box = (xy[:, 0] >= lo[0]) & (xy[:, 0] <= hi[0]) & (xy[:, 1] >= lo[1]) & (xy[:, 1] <= hi[1])
        idx = np.flatnonzero(valid & box)
        if idx.size:
            inside[idx] = points_in_polygon(self.cloud.xyz[idx, :2], self.roi_polygon)
        return inside

    def roi_robot(self) -> NDArray[np.float64]:
        """ROI polygon in the robot frame; from a mask, the convex hull of the ROI points."""
        if self.roi_polygon is not None:
            return self.roi_polygon
        xy = self.cloud.xyz[self.roi_points_mask(), :2].astype(np.float64)
        return _convex_hull(xy)

    def roi_world(self) -> NDArray[np.float64]:
        """ROI polygon (K, 2) in the odom frame (needs ``pose``)."""
        if self.pose is None:
            raise QueryError("roi_world needs the query's pose (x, y, yaw) in odom")
        return np.asarray(from_frame2d(self.roi_robot(), self.pose), dtype=np.float64)


def _convex_hull(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Convex hull of the ROI points (counter-clockwise); QueryError when it has no area."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.unique(xy, axis=0)
    if pts.shape[0] < 3:
        raise QueryError(f"the ROI mask selects {pts.shape[0]} distinct points; a polygon needs three")
    try:
        hull = ConvexHull(pts)
    except QhullError:
        raise QueryError("the ROI points are collinear; a polygon needs area") from None
    return np.asarray(pts[hull.vertices], dtype=np.float64)
