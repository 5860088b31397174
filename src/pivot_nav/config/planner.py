"""C-BIT* planner parameters (paper section III-D; Sehn, Wu and Barfoot 2023).

Lengths are metres along (p, q) of the taught path: p is arc length, q the lateral offset
(+q to the left). The edge cost is the integral of ``1 + alpha q^2 + beta c(x, y)`` over the
edge's length in the odometry frame; lethal cells (and, when ``unknown_is_lethal``, unknown
cells) make it infinite.
"""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class PlannerConfig(Section):
    """Curvilinear BIT* settings; lengths in metres along (p, q) of the taught path."""

    window_length: float = Field(12.0, gt=0, description="Planning window along p ahead of the robot.")
    q_max: float = Field(2.5, gt=0, description="Corridor half-width (m).")
    initial_samples: int = Field(300, ge=1, description="Samples in the first batch.")
    batch_size: int = Field(150, ge=1, description="Samples per later batch.")
    alpha: float = Field(0.5, ge=0, description="Weight of the lateral term alpha*q^2.")
    beta: float = Field(2.0, ge=0, description="Weight of the costmap term beta*c(x,y).")
    connection_radius: float = Field(
        1.5,
        gt=0,
        description="Neighbour radius in (p,q) for the first batch (m); later batches shrink it "
        "with the BIT* rate sqrt(log n / n), never below min_connection_radius.",
    )
    min_connection_radius: float = Field(0.6, gt=0, description="Floor of the shrinking radius (m).")
    edge_step: float = Field(
        0.05,
        gt=0,
        description="Edge discretisation (m): edges are mapped to x,y as chords of this length "
        "along p,q; every chord is checked cell by cell (exact grid traversal).",
    )
    budget_ms: float = Field(200.0, gt=0, description="Time budget of one plan/update (ms).")
    budget_edges_per_ms: float | None = Field(
        None,
        gt=0,
        description="Count every budget in work instead of wall-clock time: a search ends after "
        "budget_ms x this many edges taken from the queue (each new batch of samples counts as "
        "batch_size edges). Where a search ends then depends on the problem only, not on the "
        "machine's speed or load, so a simulated run is the same on any machine and with any "
        "number of workers. None: the wall clock (what a robot needs).",
    )
    unknown_is_lethal: bool = Field(False, description="Treat unknown cells (and outside the map) as lethal.")
    unknown_cost: float = Field(0.5, ge=0, le=1, description="Cost of unknown cells when not lethal.")
    seed: int = Field(0, description="Seed of the planner's random generator.")
    inflation_radius: float | None = Field(
        0.85,
        ge=0,
        description="Footprint inflation of lethal cells (m); the robot is planned as a point on "
        "the inflated map. The default is the Warthog's inscribed radius (0.69 m) plus a margin: "
        "its 1.52 m x 1.38 m footprint swerving 0.3 rad off the plan reaches 0.69 cos 0.3 + "
        "0.76 sin 0.3 = 0.88 m sideways, and plans on the bare inscribed inflation let a passing "
        "robot clip obstacles in the closed loop. Size it for another platform; None = "
        "robot.inscribed_radius (no margin).",
    )
    circumscribed_cost: float = Field(
        0.5,
        ge=0,
        le=1,
        description="Minimum cost of cells within robot.circumscribed_radius of a lethal cell "
        "(a soft margin for the corners of the footprint, so plans keep off obstacles where the "
        "corridor allows); 0 disables it.",
    )
    seed_spacing: float = Field(
        0.5, gt=0, description="Spacing of the q = 0 seed samples on the taught path (m)."
    )
    end_segment: bool = Field(
        True,
        description="The window end is the segment p = p_end, |q| <= q_max (a plan may end anywhere "
        "on it); False = the single point (p_end, 0), slid to the nearest free q when blocked.",
    )
    end_spacing: float = Field(0.25, gt=0, description="Spacing of the roots along the window end (m).")
    guide_seeds: bool = Field(
        True,
        description="Seed samples along a coarse grid path through the corridor (found by a "
        "Dijkstra search on the (p,q) raster) whenever no current solution exists.",
    )
    raster_step: float = Field(
        0.1, gt=0, description="(p,q) raster step of the connectivity check and the guide path (m)."
    )
    reroot_distance: float = Field(
        3.0,
        ge=0,
        description="update() keeps the tree until the robot has advanced this far since the tree "
        "was rooted; then it re-roots at the new window end and plans afresh.",
    )
    update_improve_ms: float = Field(
        5.0,
        gt=0,
        description="update(): when the kept solution is still valid on the new costmap (every "
        "tree edge re-checked, cost at most 1 + update_keep_tolerance times the previous one), "
        "polish it for at most this long instead of the whole budget (ms).",
    )
    update_keep_tolerance: float = Field(
        0.05,
        ge=0,
        description="Relative cost growth of the re-rooted solution still counted as kept.",
    )
    stall_batches: int = Field(
        3,
        ge=0,
        description="Stop before the budget after this many consecutive batches improving the "
        "cost by less than stall_tolerance (0 = always use the whole budget).",
    )
    stall_tolerance: float = Field(1e-3, ge=0, description="Relative improvement counted as a stall.")
    stall_edges: int = Field(
        0,
        ge=0,
        description="Stop before the budget once this many edges have been taken from the queue "
        "since the best cost last improved by more than stall_tolerance, with at least one new "
        "batch of samples begun in that time (0 = off). A count of "
        "work, not of time, so where it ends a search does not depend on the machine's speed; "
        "2048 edges are 5-9 ms of search on one core. It ends most searches well before a "
        "50 ms budget at a cost within 1 % of the whole budget's, but it can stop short of a "
        "late, larger improvement (bench_planner: median cost unchanged, worst +10 %).",
    )
    max_start_offset: float | None = Field(
        None,
        gt=0,
        description="Largest |q| of the robot accepted (m); None = q_max. A robot farther from "
        "the taught path is a PlanningError.",
    )
    projection_window: float = Field(
        5.0, gt=0, description="How far ahead of the last p the robot's projection searches (m)."
    )
    back_margin: float = Field(
        0.5,
        ge=0,
        description="The window starts this far behind the robot's p (m): room to leave the "
        "inflation backwards or around a robot that stands beside the path; samples and vertices "
        "farther behind are pruned.",
    )
    max_nodes: int = Field(
        4000,
        ge=10,
        description="Cap on live tree nodes (samples + vertices); new batches only fill up to it, "
        "bounding the neighbour queries and the memory of a long search.",
    )
    guide_seed_spacing: float = Field(
        0.3,
        gt=0,
        description="Spacing along p of the seed samples taken from the raster guide path (m).",
    )
