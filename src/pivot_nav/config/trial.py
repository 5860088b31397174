"""How the simulator runs a closed-loop trial (rates, watchdog, recording); saved with every run."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class TrialConfig(Section):
    """Closed-loop trial settings (speed/fidelity trade-offs; none of this changes the navigator)."""

    control_dt_s: float = Field(0.25, gt=0, description="Simulator step and tracker period (s).")
    tick_distance_m: float = Field(
        1.0, gt=0, description="A new scan (navigator tick) after this much driving (m)."
    )
    tick_period_s: float = Field(
        2.5,
        gt=0,
        description="... or after this much time (s): standing, or slower than 0.4 m/s (while holding "
        "for an answer the tick comes as soon as it is in).",
    )
    max_time_s: float | None = Field(
        None,
        gt=0,
        description="Give up after this much simulated time (s); None: 6x the route at cruise + 20 min.",
    )
    stuck_s: float = Field(
        30.0,
        gt=0,
        description="No progress (< 0.3 m) for this long while following a plan: a human helps (s).",
    )
    collision_s: float = Field(
        3.0, gt=0, description="The footprint pressed against an object this long: a human helps (s)."
    )
    bag_scan_every: int = Field(40, ge=1, description="Trial bags keep every n-th scan.")
    bag_costmap_every: int = Field(5, ge=1, description="... every n-th costmap and newly computed plan.")
    odom_period_s: float = Field(1.0, gt=0, description="Odometry (and /tf) period in trial bags (s).")
