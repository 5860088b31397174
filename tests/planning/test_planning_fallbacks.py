"""Plan.source: a BIT* plan says bitstar; each fallback, forced, says guide or grid."""

from __future__ import annotations

import numpy as np
import pytest

from pivot_nav.config import PlannerConfig
from pivot_nav.costmap import Costmap
from pivot_nav.planning import CBitStar, NoPath, Plan, PlanSource, TaughtPath, fallbacks

STRAIGHT = TaughtPath.from_points([[0.0, 0.0], [40.0, 0.0]])
CFG = PlannerConfig(budget_ms=20000, stall_tolerance=2e-3)
START = (2.0, 0.0, 0.0)


def _map_with_box() -> Costmap:
    cm = Costmap.empty(size_x=40, size_y=40, resolution=0.2, center=(10.1, 0.1))
    X, Y = cm.cell_centers()
    box = (np.abs(X - 8.0) <= 0.6) & (np.abs(Y) <= 0.6)
    cm.lethal[box] = True
    cm.cost[box] = 1.0
    return cm


def _check_reaches_the_end_clear(plan: Plan, cm: Costmap, inflation: float) -> None:
    assert plan.xy[0].tolist() == pytest.approx([2.0, 0.0])
    assert plan.pq[-1, 0] == pytest.approx(14.0)
    # Every 2 cm of the plan lies off the footprint-inflated obstacles.
    seg = np.hypot(*np.diff(plan.xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    fine = np.arange(0.0, s[-1], 0.02)
    pts = np.c_[np.interp(fine, s, plan.xy[:, 0]), np.interp(fine, s, plan.xy[:, 1])]
    assert not cm.inflate(inflation).lookup(pts)["lethal"].any()
    assert plan.length == pytest.approx(float(seg.sum()))


def test_a_bitstar_plan_says_bitstar() -> None:
    cm = _map_with_box()
    plan = CBitStar(STRAIGHT, CFG).plan(START, cm)
    assert isinstance(plan, Plan)
    assert plan.source is PlanSource.BITSTAR and plan.source == "bitstar"
    assert plan.batches >= 1 and plan.vertices > 0


def test_no_time_for_bitstar_gives_the_guide_plan() -> None:
    # A budget that ends before the first batch is searched: BIT* has no solution, the raster
    # guide path (every edge checked exactly) is returned and says so.
    cm = _map_with_box()
    planner = CBitStar(STRAIGHT, CFG)
    plan = planner.plan(START, cm, budget_ms=1e-6)
    assert isinstance(plan, Plan)
    assert plan.source is PlanSource.GUIDE
    assert plan.iterations == 0 and plan.edge_evaluations > 0
    _check_reaches_the_end_clear(plan, cm, planner.inflation)
    # It detours around the box like the BIT* plan, at a cost no better than BIT*'s.
    best = CBitStar(STRAIGHT, CFG).plan(START, cm)
    assert isinstance(best, Plan)
    assert np.abs(plan.pq[:, 1]).max() > 0.6 + planner.inflation - 0.2
    assert plan.cost >= best.cost - 1e-9


def test_guide_failing_too_gives_the_grid_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    cm = _map_with_box()
    calls: list[int] = []

    def no_guide(*args: object, **kwargs: object) -> None:
        calls.append(1)
        return None

    monkeypatch.setattr(fallbacks, "guide_plan", no_guide)
    planner = CBitStar(STRAIGHT, CFG)
    plan = planner.plan(START, cm, budget_ms=1e-6)
    assert calls == [1]
    assert isinstance(plan, Plan)
    assert plan.source is PlanSource.GRID and plan.source == "grid"
    _check_reaches_the_end_clear(plan, cm, planner.inflation)


def test_no_fallback_and_no_search_is_nopath_not_a_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fallbacks, "guide_plan", lambda *a, **k: None)
    monkeypatch.setattr(fallbacks, "grid_plan", lambda *a, **k: None)
    res = CBitStar(STRAIGHT, CFG).plan(START, _map_with_box(), budget_ms=1e-6)
    assert isinstance(res, NoPath)
    assert res.reason == "no collision-free path found within the time budget"


def test_update_reports_the_source_of_its_plan() -> None:
    cm = _map_with_box()
    planner = CBitStar(STRAIGHT, CFG)
    first = planner.plan(START, cm)
    again = planner.update((2.5, 0.0, 0.0), cm)
    assert isinstance(first, Plan) and isinstance(again, Plan)
    assert again.reused and again.source is PlanSource.BITSTAR
