"""Geometric terrain assessment: a LiDAR scan to a traversability costmap (paper III-A)."""

from __future__ import annotations

from pivot_nav.config.geometry import GeometryConfig
from pivot_nav.terrain.errors import TerrainError
from pivot_nav.terrain.geometry import assess_geometry, estimate_ground, pose_matrix

__all__ = ["GeometryConfig", "TerrainError", "assess_geometry", "estimate_ground", "pose_matrix"]
