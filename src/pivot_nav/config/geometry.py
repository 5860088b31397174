"""Geometric terrain assessment parameters (paper section III-A)."""

from __future__ import annotations

from pydantic import Field, field_validator

from pivot_nav.config.base import Section


class GeometryConfig(Section):
    """Grid, ground, plane-fit and cost thresholds of the geometric costmap.

    Defaults are sized for a Clearpath Warthog (0.25 m belly clearance, 0.83 m tall, climbs
    well beyond 30 degrees but is kept below it). The clearance band's top is the robot's
    height (``RobotConfig.height``) plus ``overhang_margin``.
    """

    size_x: float = Field(40.0, gt=0, description="Grid extent along x (m), centred on the sensor.")
    size_y: float = Field(40.0, gt=0, description="Grid extent along y (m), centred on the sensor.")
    resolution: float = Field(0.2, gt=0, description="Cell size (m).")
    voxel_size: float = Field(
        0.0, ge=0, description="Voxel downsampling edge (m), centroid per voxel; 0 disables it."
    )
    min_range: float = Field(
        1.0, ge=0, description="Points closer to the sensor are ignored (m): Warthog body hits, zero returns."
    )
    max_range: float = Field(60.0, gt=0, description="Points farther from the sensor are ignored (m).")
    self_crop: tuple[float, float, float, float, float, float] | None = Field(
        None,
        description=(
            "Box (x_min, x_max, y_min, y_max, z_min, z_max) in the cloud's own (sensor) frame, m: "
            "points inside are the robot's own body (mast, roll cage, payload) and are dropped "
            "before anything else; None: no box. min_range removes only a sphere."
        ),
    )
    ground_window: int = Field(
        7,
        ge=1,
        description=(
            "Odd window (cells) of the ground estimate: a grey opening (minimum then maximum "
            "filter) of the per-cell lowest point. Objects narrower than it are not ground."
        ),
    )
    min_obstacle_height: float = Field(
        0.25,
        gt=0,
        description=(
            "Top of the ground band above the local ground (m); points higher are obstacle or "
            "overhang points. The Warthog's belly clearance."
        ),
    )
    overhang_margin: float = Field(
        0.2, ge=0, description="Points higher than robot height + this above the ground are overhangs (m)."
    )
    min_band_points: int = Field(
        2, ge=1, description="Clearance-band points that make a cell occupied (lethal)."
    )
    slope_support: int = Field(
        2,
        ge=0,
        description=(
            "Half-width (cells) over which a slope above max_slope_deg must also rise more than "
            "max_step to be lethal; a steep fit across a low climbable edge (a curb) is a step."
        ),
    )
    plane_window: int = Field(
        3, ge=1, description="Odd window (cells) whose ground points support each cell's plane fit."
    )
    min_plane_points: int = Field(6, ge=3, description="Ground-band points needed for a plane fit.")
    min_plane_spread: float = Field(
        0.05,
        ge=0,
        description=(
            "Horizontal std (m, along the narrower axis) of the ground points supporting a plane "
            "fit; less means they lie on a line (one scan ring) and the slope is undefined."
        ),
    )
    max_slope_deg: float = Field(30.0, gt=0, lt=90, description="Slope at which a cell is lethal (deg).")
    max_step: float = Field(
        0.25, gt=0, description="Ground-height difference to a neighbour at which a cell is lethal (m)."
    )
    max_roughness: float = Field(
        0.10, gt=0, description="Roughness (m, residual std about the plane) that alone gives cost 1."
    )
    slope_weight: float = Field(0.5, ge=0, description="Weight of slope / max_slope in the cost.")
    roughness_weight: float = Field(0.3, ge=0, description="Weight of roughness / max_roughness in the cost.")
    step_weight: float = Field(0.2, ge=0, description="Weight of step / max_step in the cost.")
    sparse_penalty: float = Field(
        0.05, ge=0, le=1, description="Cost added to observed cells without a valid plane fit."
    )
    unknown_cost: float = Field(
        0.5, ge=0, le=1, description="Cost written into unknown cells (the unknown layer flags them)."
    )

    accumulate_s: float = Field(
        10.0,
        ge=0,
        description=(
            "Local map window (s): scans kept as keyframes are fused with the newest one until "
            "they are this old; 0 switches accumulation off (every costmap from one scan, as "
            "assess_geometry, with the near-field memory of lethal cells)."
        ),
    )
    accumulate_scans: int = Field(
        6,
        ge=1,
        description=(
            "Most keyframes the local map keeps (the newest scan included): with keyframe_m, "
            "the stretch of travel the map remembers; also the ray counters' memory (each scan "
            "weighs 1 - 1/accumulate_scans of the one before)."
        ),
    )
    keyframe_m: float = Field(
        1.0,
        ge=0,
        description=(
            "A scan becomes a keyframe when the sensor has moved this far (m) or turned "
            "keyframe_deg since the last keyframe; a robot standing still keeps its keyframes."
        ),
    )
    keyframe_deg: float = Field(10.0, ge=0, description="... or turned this much (deg).")
    keyframe_voxel: float = Field(
        0.1,
        ge=0,
        description=(
            "Voxel edge (m) of a keyframe's stored points (centroid per voxel; the newest scan is "
            "used at full density): bounds the map's memory; 0 keeps every point."
        ),
    )
    ray_voxel: float = Field(
        0.1,
        ge=0,
        description=(
            "Returns within one voxel of this edge (m) are traced as one ray weighted by their "
            "count (they cross the same cells); 0 traces every return."
        ),
    )
    ray_bundle_m: float = Field(
        3.0,
        ge=0,
        description=(
            "Rays whose return lies farther than this (m, horizontally, plus a cell's diagonal) "
            "are split on the cylinder of this radius round the sensor: those crossing it "
            "within one ray_voxel are walked from the sensor to it as one ray weighted by "
            "their count, each beyond it on its own. The same approximation as ray_voxel's, "
            "made where every ray passes; 0 (or ray_voxel 0) walks each ray whole."
        ),
    )
    ray_threads: int = Field(
        1,
        ge=0,
        description=(
            "Threads the ray walks of a local-map update run on (0: numba's thread count). "
            "The maps are the same, bit for bit, on any number: each thread sums its rays' "
            "pass-throughs apart, exactly (whole-number weights), and the sums are added once."
        ),
    )

    @field_validator("self_crop")
    @classmethod
    def _box_ordered(
        cls, v: tuple[float, float, float, float, float, float] | None
    ) -> tuple[float, float, float, float, float, float] | None:
        if v is not None and not all(v[k] < v[k + 1] for k in (0, 2, 4)):
            raise ValueError(
                "self_crop must be (x_min, x_max, y_min, y_max, z_min, z_max) with each min below "
                f"its max, got {v}"
            )
        return v

    @field_validator("ground_window", "plane_window")
    @classmethod
    def _odd_window(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError(f"window must be an odd number of cells, got {v}")
        return v
