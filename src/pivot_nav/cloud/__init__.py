"""Point clouds and their readers."""

from __future__ import annotations

from pivot_nav.cloud.pointcloud import PointCloud

__all__ = ["PointCloud"]
