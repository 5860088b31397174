"""Geometric terrain assessment parameters (paper section III-A)."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class GeometryConfig(Section):
    """Grid, plane-fit and cost thresholds of the geometric costmap.

    Defaults are sized for a Clearpath Warthog (0.25 m belly clearance, 0.83 m tall).
    """

    size_x: float = Field(40.0, gt=0, description="Grid extent along x (m), robot-centred.")
    size_y: float = Field(40.0, gt=0, description="Grid extent along y (m), robot-centred.")
    resolution: float = Field(0.2, gt=0, description="Cell size (m).")
    voxel_size: float = Field(0.0, ge=0, description="Voxel downsampling edge (m); 0 disables downsampling.")
    min_range: float = Field(0.5, ge=0, description="Points closer to the sensor are ignored (m).")
    max_range: float = Field(60.0, gt=0, description="Points farther from the sensor are ignored (m).")
    min_plane_points: int = Field(4, ge=3, description="Points needed for a plane fit in a cell.")
    max_slope_deg: float = Field(30.0, gt=0, lt=90, description="Slope at which a cell is lethal.")
    max_step: float = Field(0.25, gt=0, description="Step to a neighbour at which a cell is lethal (m).")
    max_roughness: float = Field(
        0.10, gt=0, description="Roughness (m) that alone gives cost 1 (not lethal)."
    )
    min_obstacle_height: float = Field(
        0.25, gt=0, description="Band bottom above local ground: points higher are obstacles (m)."
    )
    overhang_margin: float = Field(
        0.2, ge=0, description="Points higher than robot height + margin are overhangs (m)."
    )
    min_band_points: int = Field(
        2, ge=1, description="Points in the clearance band that make a cell occupied."
    )
    ground_window: int = Field(
        5, ge=1, description="Odd window (cells) of the local ground estimate (minimum filter)."
    )
    slope_weight: float = Field(0.5, ge=0, description="Weight of slope/max_slope in the cost.")
    roughness_weight: float = Field(0.3, ge=0, description="Weight of roughness/max_roughness.")
    step_weight: float = Field(0.2, ge=0, description="Weight of step/max_step in the cost.")
    sparse_density: float = Field(
        5.0, ge=0, description="Cells with fewer points per m^2 get an uncertainty penalty."
    )
    sparse_penalty: float = Field(0.1, ge=0, le=1, description="Cost added to sparse cells.")
