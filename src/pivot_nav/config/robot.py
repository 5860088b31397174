"""Robot platform parameters (defaults: a Clearpath Warthog)."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class RobotConfig(Section):
    """Platform geometry and limits; defaults follow the Clearpath Warthog datasheet."""

    name: str = Field("Clearpath Warthog", description="Platform name used in prompts and reports.")
    length: float = Field(1.52, gt=0, description="Footprint length along +x (m).")
    width: float = Field(1.38, gt=0, description="Footprint width along +y (m).")
    height: float = Field(0.83, gt=0, description="Platform height above the ground (m).")
    mass: float = Field(280.0, gt=0, description="Mass with payload (kg).")
    ground_clearance: float = Field(0.25, gt=0, description="Belly clearance above the ground (m).")
    max_speed: float = Field(1.5, gt=0, description="Speed limit used by the tracker (m/s).")
    max_yaw_rate: float = Field(1.0, gt=0, description="Yaw-rate limit (rad/s).")
    lidar_height: float = Field(
        0.95, gt=0, description="LiDAR origin height above the ground under the robot (m)."
    )

    @property
    def inscribed_radius(self) -> float:
        """Radius of the largest circle inside the footprint (m)."""
        return 0.5 * min(self.length, self.width)

    @property
    def circumscribed_radius(self) -> float:
        """Radius of the smallest circle around the footprint (m)."""
        return 0.5 * float((self.length**2 + self.width**2) ** 0.5)
