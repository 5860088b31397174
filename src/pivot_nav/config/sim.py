"""Simulator parameters: world raster, material table, LiDAR, robot response, sensor rates, simulated VLM."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from pivot_nav.config.base import Section
from pivot_nav.config.trial import TrialConfig

__all__ = [
    "DEFAULT_MATERIALS",
    "LidarConfig",
    "MaterialSpec",
    "OperatorConfig",
    "RatesConfig",
    "ResponseConfig",
    "ScenarioConfig",
    "SimConfig",
    "SimVlmConfig",
]


class MaterialSpec(Section):
    """What the robot and the LiDAR feel on one material.

    ``porosity`` is the probability per metre that a LiDAR ray travelling inside the material
    is stopped; 1.0 means solid (every ray stops at the surface).
    """

    traversable: bool = Field(True, description="Can the robot drive over / through it.")
    rolling_resistance: float = Field(0.02, ge=0, description="Rolling resistance coefficient Crr.")
    roughness: float = Field(0.01, ge=0, description="Surface roughness PSD amplitude (m).")
    slip: float = Field(0.02, ge=0, le=1, description="Longitudinal slip tendency (fraction at level).")
    friction: float = Field(0.8, gt=0, description="Tyre friction coefficient mu.")
    reflectivity: float = Field(0.2, ge=0, le=1, description="Reflectivity at 865 nm (0-1).")
    porosity: float = Field(1.0, gt=0, le=1, description="Ray stop probability per metre (1 = solid).")
    drag: float = Field(0.0, ge=0, description="Vegetation drag per unit speed (N s/m).")


def _m(**kw: float | bool) -> MaterialSpec:
    return MaterialSpec.model_validate(kw)


# Physical defaults (Crr of tyres on each surface, typical 865 nm reflectances: vegetation is
# bright in the near infrared, asphalt and mud are dark).
DEFAULT_MATERIALS: dict[str, dict[str, float | bool]] = {
    "asphalt": dict(rolling_resistance=0.015, roughness=0.003, slip=0.01, friction=0.9, reflectivity=0.09),
    "concrete": dict(rolling_resistance=0.015, roughness=0.004, slip=0.01, friction=0.9, reflectivity=0.30),
    "gravel": dict(rolling_resistance=0.05, roughness=0.030, slip=0.06, friction=0.6, reflectivity=0.22),
    "short-grass": dict(rolling_resistance=0.06, roughness=0.012, slip=0.05, friction=0.6, reflectivity=0.50),
    "tall-grass": dict(
        rolling_resistance=0.09,
        roughness=0.016,
        slip=0.08,
        friction=0.5,
        reflectivity=0.55,
        porosity=0.55,
        drag=120.0,
    ),
    "brush": dict(
        rolling_resistance=0.10,
        roughness=0.024,
        slip=0.09,
        friction=0.5,
        reflectivity=0.48,
        porosity=0.65,
        drag=160.0,
    ),
    "leaf-litter": dict(rolling_resistance=0.07, roughness=0.020, slip=0.10, friction=0.5, reflectivity=0.35),
    "snow": dict(rolling_resistance=0.10, roughness=0.010, slip=0.20, friction=0.3, reflectivity=0.80),
    "mud": dict(rolling_resistance=0.18, roughness=0.014, slip=0.30, friction=0.35, reflectivity=0.12),
    # Roots across a woodland trail: below the clearance band, rough and slippery.
    "roots": dict(rolling_resistance=0.08, roughness=0.032, slip=0.12, friction=0.45, reflectivity=0.30),
    "tree-trunk": dict(traversable=False, roughness=0.0, reflectivity=0.30),
    "building-wall": dict(traversable=False, roughness=0.0, reflectivity=0.35),
    "fence": dict(traversable=False, roughness=0.0, reflectivity=0.28),
    "closed-door": dict(traversable=False, roughness=0.0, reflectivity=0.25),
    "fallen-branch": dict(traversable=False, roughness=0.0, reflectivity=0.30),
    "manikin": dict(traversable=False, roughness=0.0, reflectivity=0.30),
    "car": dict(traversable=False, roughness=0.0, reflectivity=0.40),
    # A rock or stump in the meadow (sim.scenario.grass.rocks_per_100m): solid, too high to drive over.
    "rock": dict(traversable=False, roughness=0.0, reflectivity=0.25),
}


def _default_materials() -> dict[str, MaterialSpec]:
    return {name: _m(**kw) for name, kw in DEFAULT_MATERIALS.items()}


class LidarConfig(Section):
    """Ouster-like spinning LiDAR; ``model`` sets the vertical field of view unless given."""

    model: str = Field("OS1", pattern="^(OS0|OS1|OS2)$", description="OS0 +-45, OS1 +-22.5, OS2 +-11.25 deg.")
    vfov_deg: tuple[float, float] | None = Field(None, description="(min, max) elevation; None: model's.")
    max_range: float = Field(100.0, gt=0, description="Maximum range (m).")
    min_range: float = Field(0.5, ge=0, description="Minimum range (m); closer returns are dropped.")
    range_noise: float = Field(0.015, ge=0, description="Range noise standard deviation (m).")
    intensity_noise: float = Field(3.0, ge=0, description="Intensity noise standard deviation.")
    intensity_scale: float = Field(255.0, gt=0, description="Intensity of a reflectivity-1 surface at 0 m.")
    intensity_range: float = Field(40.0, gt=0, description="Range (m) at which intensity halves.")
    mount_xyz: tuple[float, float, float] = Field(
        (0.25, 0.0, 0.0), description="LiDAR offset in base_link; z is added to robot.lidar_height."
    )
    mount_rpy: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="LiDAR mount angles (rad).")


class ResponseConfig(Section):
    """Drive-train, battery and IMU response of the simulated platform."""

    battery_voltage: float = Field(48.0, gt=0, description="Open-circuit battery voltage (V).")
    internal_resistance: float = Field(0.05, ge=0, description="Battery internal resistance (ohm).")
    idle_power: float = Field(180.0, ge=0, description="Electrical draw at standstill (W).")
    drivetrain_efficiency: float = Field(0.7, gt=0, le=1, description="Wheel power / electrical power.")
    current_noise: float = Field(0.4, ge=0, description="Current measurement noise (A).")
    voltage_noise: float = Field(0.05, ge=0, description="Voltage measurement noise (V).")
    accel_time_constant: float = Field(0.3, gt=0, description="Speed response time constant (s).")
    max_accel: float = Field(1.5, gt=0, description="Longitudinal acceleration limit (m/s^2).")
    slope_slip_gain: float = Field(0.5, ge=0, description="Extra slip per unit uphill grade.")
    slip_noise: float = Field(0.01, ge=0, description="Slip fluctuation standard deviation.")
    vibration_gain: float = Field(100.0, ge=0, description="Vibration RMS accel per (m roughness * m/s).")
    imu_accel_noise: float = Field(0.03, ge=0, description="IMU accelerometer white noise (m/s^2).")
    imu_gyro_noise: float = Field(0.003, ge=0, description="IMU gyro white noise (rad/s).")
    odom_velocity_noise: float = Field(0.01, ge=0, description="Odometry twist noise (m/s).")
    odom_drift: float = Field(0.05, ge=0, description="Amplitude of the smooth localisation drift (m).")
    odom_yaw_drift: float = Field(0.005, ge=0, description="Amplitude of the smooth yaw drift (rad).")
    collision_height: float = Field(
        0.2, ge=0, description="Objects lower than this above the ground are driven over (m)."
    )


class RatesConfig(Section):
    """Measurement rates (Hz) of the recorded topics."""

    battery_hz: float = Field(10.0, gt=0, description="/battery rate.")
    imu_hz: float = Field(200.0, gt=0, description="/imu/data rate.")
    cmd_hz: float = Field(20.0, gt=0, description="/cmd_vel rate.")
    odom_hz: float = Field(50.0, gt=0, description="/odom and /tf rate.")
    scan_hz: float = Field(10.0, gt=0, description="Scan rate when scans are timed, not spaced.")


#: Score noise (power, vibration, slip) whose window predictions over the taught paths of the
#: route's worlds 0-9 have the paper's R^2 (0.74, 0.67, 0.57) against the noise-free scores,
#: confusions and clipping included, each window answered from the returns of the scan taken
#: ``calibration.lookahead_m`` before it: ``pivot vlm-noise --seeds 0-9 --check 10-19``
#: (0.7400 / 0.6701 / 0.5699 there; 0.736 / 0.637 / 0.594 over worlds 10-19).
DEFAULT_SCORE_NOISE = (0.107, 0.1336, 0.0735)

#: The paper's R^2 of GPT-5's (power, vibration, slip) predictions against its measurements.
PAPER_SCORE_R2 = (0.74, 0.67, 0.57)


class SimVlmConfig(Section):
    """The simulated VLM's error model: it sees the query's LiDAR returns in the ROI, then errs.

    Defaults and where they come from are in the README ("The simulated VLM"). The default
    score noise gives the paper's R^2 (``score_r2``) over the windows of drives of the
    simulated route (:mod:`pivot_nav.sim.vlm_noise`, ``pivot vlm-noise``); stopper misses and
    false stops are rates per query; the latency is log-normal.
    """

    score_r2: tuple[float, float, float] = Field(
        PAPER_SCORE_R2,
        description=(
            "R^2 of (power, vibration, slip) window predictions against measurements (the "
            "paper's): what the default noise gives over the simulated route. With noise null the "
            "noise is sd(true scores over the materials) * sqrt(1/R^2 - 1) instead; otherwise "
            "`pivot vlm-noise --r2` gives the noise for other R^2."
        ),
    )
    noise: float | tuple[float, float, float] | None = Field(
        DEFAULT_SCORE_NOISE,
        description=(
            "Score noise standard deviation: one for all, or (power, vibration, slip). Default: "
            "the noise whose window predictions over the route of seeds 0-9 have R^2 score_r2 "
            "(`pivot vlm-noise --seeds 0-9`); null: from score_r2 and the spread over the materials."
        ),
    )
    noise_relative: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="Extra noise standard deviation per unit score of (power, vibration, slip).",
    )
    noise_length_m: float = Field(
        1.0,
        ge=0,
        description=(
            "Correlation length of the score noise and confusions over the ground (m): the same "
            "terrain is answered with the same error; 0: independent draws per query."
        ),
    )
    confusion_rate: float = Field(
        0.05,
        ge=0,
        le=1,
        description="Probability of answering another traversable material (traversable ROIs only).",
    )
    stopper_evidence_points: float = Field(
        10.0,
        gt=0,
        description=(
            "A non-traversable material with n LiDAR returns in the ROI (below the views' height "
            "cut) is recognised with probability 1 - exp(-n / this); never at n = 0. Default 10: "
            "the returns a 0.3 m object at 8-10 m gives an OS1-64 (two rings of five columns) "
            "make a shape two times in three; a stray return or two, about one time in ten."
        ),
    )
    min_roi_returns: int = Field(
        3,
        ge=1,
        description=(
            "A ROI with fewer LiDAR returns than this is answered no-go ('no-evidence'): the VLM "
            "was shown no shape to clear it on (three points are the fewest that span an area)."
        ),
    )
    stopper_noise: float = Field(0.03, ge=0, description="Noise of the scores of a no-go answer.")
    stopper_miss_rate: float = Field(
        0.0,
        ge=0,
        le=1,
        description=(
            "Probability of overlooking a stopper: the ROI is answered as its traversable surroundings."
        ),
    )
    false_stop_rate: float = Field(
        0.0,
        ge=0,
        le=1,
        description=(
            "Probability of answering a ROI without a stopper as no-go (a stopper that is not there)."
        ),
    )
    latency_s: float = Field(10.0, ge=0, description="Median simulated latency of one query (s).")
    latency_sigma: float = Field(
        0.5, ge=0, description="Log-normal shape of the latency (standard deviation of its log)."
    )
    latency_min_s: float = Field(1.0, ge=0, description="Shortest latency (s): upload and decoding.")
    sleep: bool = Field(False, description="Actually wait for the latency (off: report it only).")
    model: str = Field("sim-vlm (simulated)", description="Model label in every output.")

    @field_validator("noise")
    @classmethod
    def _non_negative_noise(
        cls, v: float | tuple[float, float, float] | None
    ) -> float | tuple[float, float, float] | None:
        if v is None:
            return v
        vals = (v,) if isinstance(v, (int, float)) else v
        if any(x < 0 for x in vals):
            raise ValueError("noise standard deviations must be >= 0")
        return v

    @model_validator(mode="after")
    def _r2_alone_changes_nothing(self) -> SimVlmConfig:
        # The default noise belongs to the paper's R^2; another R^2 with it would be a label
        # that says something the answers do not do.
        if tuple(self.score_r2) != PAPER_SCORE_R2 and self.noise == DEFAULT_SCORE_NOISE:
            raise ValueError(
                f"sim.vlm.score_r2 {tuple(self.score_r2)} with the default sim.vlm.noise "
                f"{DEFAULT_SCORE_NOISE} (derived for the paper's R^2 {PAPER_SCORE_R2}): the noise "
                "would not follow; set sim.vlm.noise too, to what `pivot vlm-noise --r2 P,V,S` "
                "prints, or to null for sd(material scores) * sqrt(1/R^2 - 1)"
            )
        return self

    @field_validator("score_r2")
    @classmethod
    def _r2_in_range(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(not 0.0 < x <= 1.0 for x in v):
            raise ValueError("score_r2 values must lie in (0, 1]")
        return v

    @property
    def noise_per_score(self) -> tuple[float, float, float] | None:
        """Noise standard deviation of (power, vibration, slip); None: derive it from ``score_r2``."""
        if self.noise is None:
            return None
        if isinstance(self.noise, (int, float)):
            return (float(self.noise),) * 3
        return (float(self.noise[0]), float(self.noise[1]), float(self.noise[2]))


class OperatorConfig(Section):
    """The human operator of closed-loop trials: how fast they react, drive and hand back."""

    reaction_s: float = Field(
        15.0, ge=0, description="Time from the intervention request until the operator drives (s)."
    )
    speed: float = Field(0.8, gt=0, description="Manual driving speed along the taught path (m/s).")
    check_every_m: float = Field(
        1.0,
        gt=0,
        description="While driving, the operator asks the robot whether it can plan every this far (m).",
    )
    handback_successes: int = Field(
        2,
        ge=1,
        description="Consecutive successful plans on the robot's geometric costmap before handing back.",
    )
    min_advance_m: float = Field(2.0, ge=0, description="The operator drives at least this far (m).")
    hand_back: Literal["planner", "navigator"] = Field(
        "navigator",
        description=(
            "What the operator asks before handing back: 'planner', whether the robot's nominal "
            "planner plans on its geometric costmap; 'navigator' (the default), that or else "
            "whether one tick of the robot's whole navigator goes on without asking for a human "
            "(a PIVOT robot may plan on its revised map or hold while it asks the VLM). The two "
            "are the same for geometry-only; for PIVOT, 'navigator' gives takeovers as long as "
            "the paper's (README, 'The operator')."
        ),
    )
    past_block_m: float = Field(
        1.0,
        ge=0,
        description=(
            "The operator hands back only with the robot's centre this far past the far edge of the "
            "blockage the robot reported (m): half the Warthog's 1.52 m plus a margin, so a stopper "
            "in the LiDAR's blind zone in front of the robot is behind it."
        ),
    )
    swept_half_width_m: float = Field(
        0.8,
        gt=0,
        description=(
            "Half-width of the strip along the taught path the robot sweeps (half the Warthog's 1.38 m "
            "plus a margin); a takeover is a true positive when this strip holds non-traversable terrain."
        ),
    )


class BuildingScenarioConfig(Section):
    """Stoppers of the building segment."""

    manikin_p: float = Field(
        0.7, ge=0, le=1, description="Probability that a person (manikin) stands on the path."
    )


class WoodsScenarioConfig(Section):
    """Stoppers of the woods segment."""

    door_p: float = Field(
        0.7, ge=0, le=1, description="Probability that a fence with a closed door crosses the trail."
    )
    branch_mean: float = Field(
        1.0, ge=0, description="Mean number of fallen branches across the trail (Poisson)."
    )


class GrassScenarioConfig(Section):
    """Stoppers of the grass segment."""

    rocks_per_100m: float = Field(
        0.0,
        ge=0,
        description=(
            "Mean number of rocks or stumps (0.3-0.5 m high, solid) per 100 m of the meadow's path, "
            "placed at random on it, inside tall grass or not (Poisson); 0, as the paper's meadow had none."
        ),
    )


class ScenarioConfig(Section):
    """The stopper draws of the route's segments (the worlds' other content is designed in code).

    The defaults give the worlds of every earlier study (the same draws): changing one changes
    only the stoppers it names (rocks come from a generator of their own).
    """

    building: BuildingScenarioConfig = Field(default_factory=BuildingScenarioConfig)
    woods: WoodsScenarioConfig = Field(default_factory=WoodsScenarioConfig)
    grass: GrassScenarioConfig = Field(default_factory=GrassScenarioConfig)


class SimConfig(Section):
    """World, LiDAR and robot-response settings of the field simulator."""

    cell_size: float = Field(0.1, gt=0, description="World raster cell size (m).")
    lidar_rings: int = Field(64, description="LiDAR rings (32, 64 or 128).")
    lidar_columns: int = Field(1024, description="LiDAR columns per revolution (512, 1024 or 2048).")
    scan_spacing_m: float = Field(0.5, gt=0, description="Distance between LiDAR scans (m).")
    seed: int = Field(0, description="Default scenario seed.")
    margin_m: float = Field(25.0, gt=0, description="World margin around the route (m).")
    teach_speed: float = Field(1.0, gt=0, description="Speed of the scripted teach operator (m/s).")
    control_dt: float = Field(0.05, gt=0, description="Control step of the teach operator (s).")
    predictions_window_m: float = Field(2.0, gt=0, description="Window of the teach predictions (m).")
    lidar: LidarConfig = Field(default_factory=LidarConfig)
    response: ResponseConfig = Field(default_factory=ResponseConfig)
    rates: RatesConfig = Field(default_factory=RatesConfig)
    vlm: SimVlmConfig = Field(default_factory=SimVlmConfig)
    trial: TrialConfig = Field(default_factory=TrialConfig, description="Closed-loop trial settings.")
    operator: OperatorConfig = Field(default_factory=OperatorConfig)
    scenario: ScenarioConfig = Field(
        default_factory=ScenarioConfig, description="Stopper draws of the route's segments."
    )
    materials: dict[str, MaterialSpec] = Field(default_factory=_default_materials)
