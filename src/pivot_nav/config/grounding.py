"""Physical grounding parameters (paper section III-C)."""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from pivot_nav.config.base import Section


class GroundingConfig(Section):
    """Distance windows, signal handling, vibration band and normalisation of the physical metrics."""

    window_m: float = Field(2.0, gt=0, description="Window length dd along travelled distance (m).")
    stride_m: float = Field(2.0, gt=0, description="Distance between window centres (m).")
    band_hz: tuple[float, float] = Field((1.0, 30.0), description="Vibration band [f_min, f_max] (Hz).")
    max_gap_s: float = Field(
        0.5,
        gt=0,
        description="A sensor gap longer than this invalidates the windows it touches; a backward "
        "time step longer than this is a clock jump (error) (s).",
    )
    normalisation: str = Field(
        "minmax", pattern="^(minmax|percentile)$", description="Scaler kind: minmax or percentile."
    )
    percentiles: tuple[float, float] = Field(
        (5.0, 95.0), description="Lower/upper percentiles of the robust 'percentile' scaler."
    )
    gravity: str = Field(
        "auto",
        pattern="^(auto|orientation|lowpass|none)$",
        description="Gravity compensation: IMU orientation when valid (auto), always orientation, "
        "low-pass estimate, or none.",
    )
    gravity_lowpass_hz: float = Field(0.3, gt=0, description="Cut-off of the low-pass gravity estimate (Hz).")
    resample_hz: float | None = Field(
        None, description="Uniform IMU rate for the PSD (Hz); None: the median IMU rate."
    )
    nperseg: int = Field(
        0,
        ge=0,
        description="Welch segment length in samples; 0: the largest power of two that fits twice "
        "into the shortest (5th percentile) window, capped by nperseg_max.",
    )
    nperseg_max: int = Field(256, ge=8, description="Upper bound of the automatic Welch segment length.")
    detrend: str = Field(
        "linear",
        pattern="^(linear|constant)$",
        description="Detrend of each Welch segment; linear keeps slow body motion out of the band.",
    )
    min_step_m: float = Field(
        0.02,
        ge=0,
        description="Odometry moves shorter than this from the last counted position do not add to the "
        "travelled distance (suppresses jitter while stationary) (m).",
    )
    min_speed_mps: float = Field(
        0.05, ge=0, description="Windows slower than this on average are skipped as stationary (m/s)."
    )
    max_stop_s: float = Field(
        2.0, gt=0, description="Windows holding a standstill longer than this are skipped as stationary (s)."
    )
    current_sign: str = Field(
        "auto",
        pattern="^(auto|as-is|negate)$",
        description="Battery current sign: auto negates when V*I is negative on average (the ROS "
        "BatteryState convention is negative while discharging).",
    )
    time_source: str = Field(
        "header",
        pattern="^(header|bag)$",
        description="Message time: header stamps on topics that have them, one clock per bag (topics "
        "without headers moved onto the header clock when the two disagree), or bag (log) time everywhere.",
    )
    clock_tolerance_s: float = Field(
        1.0,
        gt=0,
        description="Header and log clocks further apart than this (median) are different clocks, as in "
        "simulated-time bags (s).",
    )
    bulk_decode: bool = Field(True, description="Decode fixed-layout messages in bulk with numpy.")
    spill_imu: bool = Field(
        True,
        description="Keep a bag's decoded IMU samples in an unlinked temporary file (TMPDIR) while it is "
        "grounded, so memory holds their times only and does not grow with the drive's length.",
    )
    block_s: float = Field(
        300.0,
        gt=0,
        description="The vibration spectrum is computed over blocks of this many seconds of IMU samples "
        "(read one block at a time); the result does not depend on it.",
    )
    topics: dict[str, str] = Field(
        default_factory=dict, description="Topic per signal: keys battery, imu, cmd, odom."
    )

    # Thresholds of tau from the drive (pivot_nav.grounding.thresholds; docs/calibration.md).
    thresholds_clear_quantile: float = Field(
        0.5,
        ge=0,
        le=1,
        description="clear = this quantile of the drive's tau + thresholds_margin_sd residual sd: the "
        "drive's typical terrain, within the VLM's scatter, is clear.",
    )
    thresholds_no_go_quantile: float = Field(
        0.99,
        ge=0,
        le=1,
        description="no_go = this quantile of the drive's tau + thresholds_margin_sd residual sd: only an "
        "answer harder than the terrain the robot drove (short of its top 1 %), by its scatter, is no-go.",
    )
    thresholds_margin_sd: float = Field(
        1.0,
        ge=0,
        description="Standard deviations of the residual of tau about its line on tau_ref added to both "
        "quantiles (the VLM's scatter against what the robot measured).",
    )
    thresholds_min_windows: int = Field(
        100,
        ge=3,
        description="Fewest windows with both tau and tau_ref the threshold rule accepts (fewer: no "
        "thresholds in calibration.yaml, with the reason); 100 puts one window in the top 1 %.",
    )

    @field_validator("band_hz")
    @classmethod
    def _band(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not (0 <= v[0] < v[1]):
            raise ValueError(f"band_hz must satisfy 0 <= f_min < f_max, got {v}")
        return v

    @field_validator("percentiles")
    @classmethod
    def _pct(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not (0 <= v[0] < v[1] <= 100):
            raise ValueError(f"percentiles must satisfy 0 <= lo < hi <= 100, got {v}")
        return v

    @field_validator("topics")
    @classmethod
    def _topics(cls, v: dict[str, str]) -> dict[str, str]:
        bad = set(v) - {"battery", "imu", "cmd", "odom"}
        if bad:
            raise ValueError(f"unknown signal(s) {sorted(bad)} in topics; accepted: battery, imu, cmd, odom")
        return v

    @model_validator(mode="after")
    def _quantiles(self) -> GroundingConfig:
        if self.thresholds_clear_quantile > self.thresholds_no_go_quantile:
            raise ValueError("thresholds_clear_quantile must not exceed thresholds_no_go_quantile")
        return self


class CalibrationConfig(Section):
    """Calibration from a recorded drive: which scan each window is assessed from, and its ROI."""

    lookahead_m: float = Field(
        6.0,
        ge=0,
        description="Each window is assessed from the scan taken when the robot was this far (travelled "
        "distance) before the window's start (m).",
    )
    scan_tolerance_m: float = Field(
        1.0,
        gt=0,
        description="The chosen scan must lie within this travelled distance of the target point; "
        "windows without such a scan get no prediction (m).",
    )
    scan_topic: str | None = Field(
        None, description="PointCloud2 topic of the scans (None: the only PointCloud2 topic of the bag)."
    )
    strip_width_m: float | None = Field(
        None, gt=0, description="Width of the swept strip used as ROI (None: robot.width) (m)."
    )
    lidar_xyz: tuple[float, float, float] | None = Field(
        None,
        description="Position of the LiDAR in the robot frame, added to each scan (m); None: "
        "(0, 0, robot.lidar_height).",
    )
    batch_size: int = Field(
        16,
        ge=1,
        description="Queries rendered and sent together; bounds the scans and views held at once.",
    )
