"""Physical grounding parameters (paper section III-C)."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class GroundingConfig(Section):
    """Distance windows, vibration band and normalisation of the physical metrics."""

    window_m: float = Field(2.0, gt=0, description="Window length along travelled distance (m).")
    stride_m: float = Field(2.0, gt=0, description="Distance between window centres (m).")
    band_hz: tuple[float, float] = Field((1.0, 30.0), description="Vibration band [f_min, f_max] (Hz).")
    max_gap_s: float = Field(0.5, gt=0, description="Sensor gap that invalidates a window (s).")
    normalisation: str = Field("minmax", pattern="^(minmax|percentile)$", description="Scaler kind.")
