"""Two-level navigator parameters."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class NavigationConfig(Section):
    """Navigator and tracker settings."""

    semantic: bool = Field(True, description="Enable the semantic level (False: geometry-only).")
    lookahead_m: float = Field(1.5, gt=0, description="Pure-pursuit lookahead (m).")
    cruise_speed: float = Field(1.0, gt=0, description="Nominal speed (m/s).")
    caution_speed: float = Field(0.5, gt=0, description="Speed inside caution regions (m/s).")
