"""Geometric terrain assessment: a LiDAR scan, or a rolling local map of recent scans, to a
traversability costmap (paper III-A)."""

from __future__ import annotations

from pivot_nav.config.geometry import GeometryConfig
from pivot_nav.terrain.errors import TerrainError
from pivot_nav.terrain.geometry import assess_geometry, estimate_ground, pose_matrix
from pivot_nav.terrain.localmap import LocalMap, single_scan_map

__all__ = [
    "GeometryConfig",
    "LocalMap",
    "TerrainError",
    "assess_geometry",
    "estimate_ground",
    "pose_matrix",
    "single_scan_map",
]
