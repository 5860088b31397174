"""Two-level navigator parameters (paper sections III-A and III-D)."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class TrackerConfig(Section):
    """Tracker details beyond NavigationConfig (lookahead and speeds come from there)."""

    goal_tolerance_m: float = Field(
        0.3, gt=0, description="Distance to the plan end that counts as done (m)."
    )
    slowdown_m: float = Field(1.0, ge=0, description="Ramp the speed down over this last stretch (m).")
    min_speed: float = Field(0.1, ge=0, description="Least forward speed while not done (m/s).")
    turn_in_place_deg: float = Field(
        75.0, gt=0, le=180, description="Rotate in place when the target is farther off the heading."
    )


class PropagateConfig(Section):
    """Answer propagation: newly blocking cells that look like an answered region inherit its answer."""

    enabled: bool = Field(
        True,
        description="Cells newly found blocking next to (or inside) a region answered clear or caution "
        "inherit its answer when they touch it, look like it and show no solid evidence "
        "(docs/navigation.md, 'Asking about a field once'); False: they are asked about.",
    )
    max_distance: float = Field(
        1.0,
        gt=0,
        description="Descriptor distance (RMS of the features in units of the geometric thresholds) "
        "within which new cells look like the answered region: 1, a difference as large as the "
        "geometric level's own lethal thresholds, is a different terrain.",
    )
    max_m: float = Field(
        10.0,
        ge=0,
        description="An answer carries over no farther than this from the cells its query was shown (m).",
    )
    solid_margin: float = Field(
        0.29,
        ge=0,
        description="Solid evidence: new cells' 90th-percentile solid factor above the answered region's "
        "by more than this; the gap between the median solid factor of a person and of bush on the "
        "RELLIS-3D scan (0.567 against 0.276, the descriptor's SOLID_SCALE).",
    )
    height_margin_m: float = Field(
        0.25,
        ge=0,
        description="Solid evidence: new cells' 90th-percentile height above the answered region's by "
        "more than this (m); a step the robot cannot climb (geometry.max_step).",
    )
    relook_m: float | None = Field(
        None,
        ge=0,
        description="Lethal cells an answer covers without having been shown them (inherited or "
        "reused) are new evidence once the robot is this close (m): asked about with the scan "
        "of then, as the calibration's answers were (None: calibration.lookahead_m, 6 m).",
    )


class NavigationConfig(Section):
    """Navigator state machine, semantic costmap revision and tracker settings."""

    semantic: bool = Field(True, description="Enable the semantic level (False: geometry-only).")
    lookahead_m: float = Field(1.5, gt=0, description="Pure-pursuit lookahead (m).")
    cruise_speed: float = Field(
        0.46,
        gt=0,
        description="Nominal speed (m/s); the paper's Warthog covered its 381 m parking lot in 13.9 min.",
    )
    caution_speed: float = Field(
        0.25, gt=0, description="Speed inside caution regions (m/s), about half the cruise speed."
    )
    clear_cost_scale: float = Field(
        1.0, ge=0, le=1, description="Clear cells get cost clear_cost_scale * tau (lethal removed)."
    )
    caution_cost: float = Field(
        0.85, ge=0, le=1, description="Caution cells get cost max(tau, caution_cost) (lethal removed)."
    )
    roi_margin_m: float = Field(
        0.4, ge=0, description="Margin added around a blocking region when it is revised and matched (m)."
    )
    roi_strip_m: float = Field(
        1.2,
        ge=0,
        description=(
            "A region of interest is cut to the cells within this distance of the taught path, "
            "where the robot is expected to traverse next (half its width plus a margin); a "
            "blocker wholly beside the path keeps its full region (m)."
        ),
    )
    roi_cluster_m: float = Field(
        2.0,
        ge=0,
        description="Blocking fragments closer than this form one region of interest (one query) (m).",
    )
    reuse_overlap: float = Field(
        0.3,
        gt=0,
        le=1,
        description="Fraction of a new blocking region inside a remembered one that reuses its assessment.",
    )
    max_queries_per_event: int = Field(
        3,
        ge=1,
        description=(
            "Assessor queries about what the search reports, for one planning failure; before a human "
            "is asked, the corridor's regions no answer covers yet are asked about once more, past it."
        ),
    )
    replan_budget_ms: float | None = Field(
        None, gt=0, description="Planner budget of the semantic replan (ms); None: the planner's own."
    )
    retry_budget_ms: float = Field(
        600.0,
        gt=0,
        description="Budget (ms) of the from-scratch retry of a NoPath without blocking cells.",
    )
    caution_lookahead_m: float = Field(
        3.0, ge=0, description="Slow down when the plan enters a caution region within this distance (m)."
    )
    reuse_plan: bool = Field(
        True,
        description="Keep following the current plan without a planner call while it stays valid "
        "on the new costmap (no lethal cell within the footprint inflation of its remaining points, "
        "the robot on it, and it still reaching reuse_ahead_m ahead).",
    )
    reuse_ahead_m: float = Field(
        8.0, gt=0, description="A reused plan must still reach this far ahead of the robot (m)."
    )
    replan_every_m: float = Field(
        3.0, gt=0, description="Call the planner at least after this much progress along the path (m)."
    )
    extend_budget_ms: float = Field(
        20.0,
        gt=0,
        description="Planner budget (ms) when the current plan is still valid and only extended "
        "(replan_every_m or reuse_ahead_m reached); an invalid plan gets the planner's own budget.",
    )
    reuse_offset_m: float = Field(
        0.5, gt=0, description="A plan farther than this from the robot is not reused (m)."
    )
    goal_tolerance_m: float = Field(1.0, gt=0, description="Route end reached within this distance (m).")
    save_views: bool = Field(False, description="Render and save the five views of every query.")
    tracker: TrackerConfig = Field(default_factory=TrackerConfig, description="Pure-pursuit details.")
    query_ahead_m: float = Field(
        15.0,
        ge=0,
        description="Look-ahead (m): while driving, a region that would cut the taught-path corridor "
        "within this distance ahead (the planner's own blocking rule) is asked about before the "
        "robot gets there; while an answer is in flight the robot drives on as far as the answers "
        "already in cover, and holds short of the rest. 0: ask only when the planner fails and hold "
        "for the answer (the paper's stop-and-ask).",
    )
    hold_distance_m: float = Field(
        2.0,
        ge=0,
        description="With look-ahead on, a region whose answer is still in flight is planned through "
        "at caution cost and speed, and the robot holds this far (plus the footprint inflation) "
        "before it until the answer is in; it never enters an unanswered region. Keep it above the "
        "distance driven between two scans (m).",
    )
    near_memory_m: float = Field(
        2.5,
        ge=0,
        description="Lethal cells within this distance of the LiDAR keep their state from earlier "
        "scans (the LiDAR sees no ground there, so a low obstacle reads as raised ground); 0: off.",
    )
    hold_replan_s: float = Field(
        10.0,
        ge=0,
        description="While holding for an answer without moving, plan again from a new scan at most "
        "this often (s); an answer coming in or the robot moving plans at once; 0: every tick.",
    )
    max_inflight: int = Field(
        2, ge=1, description="Queries in flight at once (look-ahead queries wait for a free slot)."
    )
    query_deadline_s: float = Field(
        60.0,
        gt=0,
        description="A query not answered this long after it was sent is no-go (never clear); the "
        "robot asks a human when it reaches the region (s).",
    )
    reexamine_cleared: bool = Field(
        True,
        description="A region answered clear or caution does not lift lethal cells that a later scan "
        "shows inside it and that were not lethal on the map it was asked from (unknown or free "
        "then): they stay lethal, are asked about as new evidence, and the robot holds short of "
        "them until the answer is in (docs/navigation.md, 'Re-examination of cleared regions').",
    )
    reexamine_min_cells: int = Field(
        3,
        ge=1,
        description="New lethal cells inside a cleared region are re-examined from this many on "
        "(fewer are within the cell alignment of two robot-centred maps): a 0.3 m stopper covers "
        "at least 2 x 2 cells of 0.2 m.",
    )
    propagate: PropagateConfig = Field(
        default_factory=PropagateConfig, description="Answer propagation to more of the same terrain."
    )
    reask_growth: float = Field(
        0.5,
        gt=0,
        description="Looking ahead, a remembered region whose cells beyond the ROI the VLM was shown "
        "reach this multiple of its own (it grew as the robot came closer) is asked about again, "
        "once per region; such cells are never cleared by the old answer (when the planner needs "
        "them they are asked about at once).",
    )
