"""Simulator parameters."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class SimConfig(Section):
    """World, LiDAR and robot-response settings of the field simulator."""

    cell_size: float = Field(0.1, gt=0, description="World raster cell size (m).")
    lidar_rings: int = Field(64, description="LiDAR rings (32, 64 or 128).")
    lidar_columns: int = Field(1024, description="LiDAR columns per revolution.")
    scan_spacing_m: float = Field(0.5, gt=0, description="Distance between LiDAR scans (m).")
    seed: int = Field(0, description="Default scenario seed.")
