"""Planner settings: the footprint margin a default config gives, and bad values rejected."""

from __future__ import annotations

import numpy as np
import pytest

from pivot_nav.config import (
    PivotConfig,
    PlannerConfig,
    RobotConfig,
    apply_overrides,
    load_config,
    save_config,
)
from pivot_nav.costmap import Costmap
from pivot_nav.errors import ConfigError
from pivot_nav.planning import CBitStar, Plan, TaughtPath

STRAIGHT = TaughtPath.from_points([[0.0, 0.0], [40.0, 0.0]])
RES = 0.2


def _narrowed_corridor() -> tuple[Costmap, np.ndarray]:
    """A lethal block beside the taught path (left side, 0.5 m to 2.5 m) over 7 m <= x <= 9 m."""
    cm = Costmap.empty(size_x=40, size_y=40, resolution=RES, center=(10.1, 0.1))
    X, Y = cm.cell_centers()
    block = (X >= 7.0) & (X <= 9.0) & (Y >= 0.5) & (Y <= 2.5)
    cm.lethal[block] = True
    cm.cost[block] = 1.0
    return cm, np.argwhere(block)


def _clearance(plan: Plan, cm: Costmap, lethal_cells: np.ndarray) -> tuple[float, float]:
    """(smallest distance from a point of the plan to a lethal cell centre, the same from the
    centre of a cell the plan passes through), the plan sampled every 1 cm."""
    seg = np.hypot(*np.diff(plan.xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    fine = np.arange(0.0, s[-1], 0.01)
    pts = np.c_[np.interp(fine, s, plan.xy[:, 0]), np.interp(fine, s, plan.xy[:, 1])]
    centres = cm.cell_to_world(lethal_cells[:, 0], lethal_cells[:, 1])
    d_pts = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1]).min()
    i, j = cm.world_to_cell(pts)
    crossed = cm.cell_to_world(i, j)
    d_cells = np.hypot(
        crossed[:, None, 0] - centres[None, :, 0], crossed[:, None, 1] - centres[None, :, 1]
    ).min()
    return float(d_pts), float(d_cells)


def test_default_footprint_margin_keeps_the_plan_off_a_block_beside_the_path() -> None:
    cfg = PlannerConfig(budget_ms=20000, stall_tolerance=2e-3)
    assert cfg.inflation_radius == pytest.approx(0.85) and cfg.circumscribed_cost == pytest.approx(0.5)
    cm, cells = _narrowed_corridor()
    plan = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(plan, Plan)
    d_pts, d_cells = _clearance(plan, cm, cells)
    # Every cell the plan crosses has its centre more than 0.85 m from every lethal cell centre,
    # and the nearest such cell across the grid is one whole cell farther: at the block's
    # flank (same column) the plan is at least 0.85 m + half a cell from a lethal centre.
    assert d_cells > 0.85
    y_low = cm.cell_to_world(cells[:, 0], cells[:, 1])[:, 1].min()  # the block's nearest centres
    near = np.abs(plan.xy[:, 0] - 8.0) < 0.9  # alongside the block
    assert near.any()
    assert plan.xy[near, 1].max() <= y_low - 0.85 - RES / 2 + 1e-9
    # Beside this block (its flank faces the path) no point of the plan comes within
    # 0.85 m + half a cell of a lethal cell centre, i.e. within 0.85 m of the block's edge.
    # (The grid only guarantees cell centres: near a convex corner a point of a crossed cell may
    # be up to half a cell diagonal nearer than its centre.)
    assert d_pts >= 0.85 + RES / 2
    # The bare inscribed-radius footprint (the old default) lets the plan pass closer.
    bare = cfg.model_copy(
        update={"inflation_radius": RobotConfig().inscribed_radius, "circumscribed_cost": 0.0}
    )
    close = CBitStar(STRAIGHT, bare).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(close, Plan)
    d_bare, _ = _clearance(close, cm, cells)
    assert d_bare < 0.85 < d_pts


def test_default_config_plans_with_the_closed_loop_footprint_without_overrides() -> None:
    planner = CBitStar(STRAIGHT, PivotConfig().planner, robot=PivotConfig().robot)
    assert planner.inflation == pytest.approx(0.85)
    # None still means the robot's inscribed radius.
    bare = CBitStar(STRAIGHT, PlannerConfig(inflation_radius=None), robot=RobotConfig(width=1.0))
    assert bare.inflation == pytest.approx(0.5)


def test_footprint_and_search_settings_survive_a_saved_config(tmp_path) -> None:
    cfg = apply_overrides(
        PivotConfig(),
        ["planner.max_nodes=2500", "planner.back_margin=0.8", "planner.guide_seed_spacing=0.4"],
    )
    path = save_config(cfg, tmp_path / "config.yaml")
    back = load_config(path)
    assert back.planner.max_nodes == 2500
    assert back.planner.back_margin == pytest.approx(0.8)
    assert back.planner.guide_seed_spacing == pytest.approx(0.4)
    assert back.planner.inflation_radius == pytest.approx(0.85)
    assert back.planner.circumscribed_cost == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("planner.max_nodes=5", "max_nodes"),
        ("planner.back_margin=-0.1", "back_margin"),
        ("planner.guide_seed_spacing=0", "guide_seed_spacing"),
        ("planner.inflation_radius=-0.2", "inflation_radius"),
        ("planner.circumscribed_cost=1.5", "circumscribed_cost"),
    ],
)
def test_bad_planner_values_are_config_errors_naming_the_field(override: str, field: str) -> None:
    with pytest.raises(ConfigError, match=rf"planner\.{field}"):
        apply_overrides(PivotConfig(), [override])
