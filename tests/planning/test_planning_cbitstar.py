"""C-BIT*: known answers, the NoPath region, replanning, the footprint, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from pivot_nav.config import PlannerConfig, RobotConfig
from pivot_nav.costmap import Costmap, points_in_polygon
from pivot_nav.planning import CBitStar, NoPath, Plan, PlanningError, TaughtPath
from pivot_nav.planning.blocking import regions_from_cells

ROBOT = RobotConfig()
R_IN = ROBOT.inscribed_radius
STRAIGHT = TaughtPath.from_points([[0.0, 0.0], [40.0, 0.0]])
# Deterministic runs: a generous clock, stopping by convergence.
CFG = PlannerConfig(budget_ms=20000, stall_tolerance=2e-3)
INFLATION = float(CFG.inflation_radius or R_IN)  # the default footprint margin
# The bare footprint (inscribed-radius inflation, no soft ring): the tests whose reference or
# expected geometry is worked out for that footprint pin it.
CFG_BARE = CFG.model_copy(update={"inflation_radius": R_IN, "circumscribed_cost": 0.0})


def _map(center: tuple[float, float] = (10.1, 0.1)) -> Costmap:
    # Centre offset by half a cell: cell centres fall on multiples of 0.2 m, never on |q| = 2.5.
    return Costmap.empty(size_x=40, size_y=40, resolution=0.2, center=center)


def _box(cm: Costmap, x0: float, x1: float, y0: float, y1: float, *, cost: float | None = None) -> np.ndarray:
    X, Y = cm.cell_centers()
    m = (x0 <= X) & (x1 >= X) & (y0 <= Y) & (y1 >= Y)
    if cost is None:
        cm.lethal[m] = True
        cm.cost[m] = 1.0
    else:
        cm.cost[m] = cost
    return m


def _assert_clear(plan: Plan, cm: Costmap) -> None:
    """The plan never touches a lethal (or inflated) cell, checked every 2 cm."""
    xy = plan.xy
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    fine = np.arange(0.0, s[-1], 0.02)
    pts = np.c_[np.interp(fine, s, xy[:, 0]), np.interp(fine, s, xy[:, 1])]
    assert not cm.lookup(pts)["lethal"].any()
    assert not cm.inflate(R_IN).lookup(pts)["lethal"].any()


def _grid_optimum(cm: Costmap, start: tuple[float, float], x_end: float, cfg: PlannerConfig) -> float:
    """Fine-grid (5 cm, 16-connected) Dijkstra on the straight corridor, same cost function."""
    h = 0.05
    xs = np.arange(start[0], x_end + 1e-9, h)
    ys = np.arange(-cfg.q_max, cfg.q_max + 1e-9, h)
    nx, ny = len(xs), len(ys)
    infl = cm.inflate(R_IN)
    idx = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, vals = [], [], []
    offsets = [(1, 0), (0, 1), (1, 1), (1, -1), (2, 1), (2, -1), (1, 2), (1, -2)]
    for di, dj in offsets:
        i0 = np.arange(max(0, -di), nx - max(0, di))
        j0 = np.arange(max(0, -dj), ny - max(0, dj))
        I, J = np.meshgrid(i0, j0, indexing="ij")
        a, b = idx[I, J].ravel(), idx[I + di, J + dj].ravel()
        x0, y0 = xs[I].ravel(), ys[J].ravel()
        L = h * np.hypot(di, dj)
        n = 12
        t = (np.arange(n) + 0.5) / n
        px = x0[:, None] + t[None, :] * di * h
        py = y0[:, None] + t[None, :] * dj * h
        look = infl.lookup(np.c_[px.ravel(), py.ravel()])
        dense = np.linspace(0, 1, 4 * n + 1)
        lx = x0[:, None] + dense[None, :] * di * h
        ly = y0[:, None] + dense[None, :] * dj * h
        bad = infl.lookup(np.c_[lx.ravel(), ly.ravel()])["lethal"].reshape(len(a), -1).any(axis=1)
        integrand = 1 + cfg.alpha * py.ravel() ** 2 + cfg.beta * look["cost"]
        c = L * integrand.reshape(len(a), n).mean(axis=1)
        keep = ~bad
        rows += [a[keep], b[keep]]
        cols += [b[keep], a[keep]]
        vals += [c[keep], c[keep]]
    g = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny,) * 2)
    j_start = int(np.argmin(np.abs(ys - start[1])))
    d = dijkstra(g.tocsr(), indices=int(idx[0, j_start]))
    return float(d[idx[-1]].min())


def test_empty_corridor_is_the_taught_path() -> None:
    plan = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), _map())
    assert isinstance(plan, Plan)
    assert np.abs(plan.pq[:, 1]).max() < 1e-9
    assert plan.cost == pytest.approx(12.0, abs=1e-9)
    assert plan.length == pytest.approx(12.0, abs=1e-9)
    assert plan.xy[0].tolist() == pytest.approx([2.0, 0.0])
    assert plan.xy[-1].tolist() == pytest.approx([14.0, 0.0])
    assert np.abs(plan.yaw).max() < 1e-9


def test_single_box_detour_within_three_percent_of_grid_optimum() -> None:
    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    plan = CBitStar(STRAIGHT, CFG_BARE).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(plan, Plan)
    _assert_clear(plan, cm)
    ref = _grid_optimum(cm, (2.0, 0.0), 14.0, CFG_BARE)
    assert plan.cost / ref == pytest.approx(1.0, abs=0.03)
    assert np.abs(plan.pq[:, 1]).max() > 0.6 + R_IN - 0.2


def test_wall_gives_nopath_with_exactly_its_cells_in_the_corridor() -> None:
    cm = _map()
    wall = _box(cm, 7.9, 8.3, -6.0, 6.0)
    side = _box(cm, 4.9, 5.3, 1.7, 2.1)  # beside the corridor's edge: not blocking
    res = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(res, NoPath)
    _X, Y = cm.cell_centers()
    expected = wall & (np.abs(Y) <= 2.5)
    assert expected.sum() == 2 * 25
    assert (res.blocking_mask == expected).all()
    assert not (res.blocking_mask & side).any()
    assert sorted(map(tuple, res.blocking_cells.tolist())) == sorted(
        map(tuple, np.argwhere(expected).tolist())
    )
    assert len(res.regions) == 1
    poly = res.regions[0]
    assert poly[:, 0].min() == pytest.approx(7.9) and poly[:, 0].max() == pytest.approx(8.3)
    assert poly[:, 1].min() == pytest.approx(-2.5) and poly[:, 1].max() == pytest.approx(2.5)
    # Found by the corridor cut alone, before any search (its time belongs in bench_planner).
    assert res.iterations == 0 and res.edge_evaluations == 0 and res.elapsed_ms > 0


def test_two_walls_with_a_closed_gap_are_one_region() -> None:
    cm = _map()
    _box(cm, 5.9, 6.3, -1.0, 6.0)
    _box(cm, 5.9, 6.3, -6.0, -1.9)  # a 0.9 m gap: closed by the 0.69 m footprint inflation
    res = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(res, NoPath)
    X, Y = cm.cell_centers()
    assert res.blocking_mask.sum() == ((np.abs(X - 6.1) < 0.2) & (np.abs(Y) <= 2.5) & cm.lethal).sum()
    # The footprint cannot pass between the walls: one region spanning both.
    assert len(res.regions) == 1
    poly = res.regions[0]
    assert poly[:, 1].min() == pytest.approx(-2.5) and poly[:, 1].max() == pytest.approx(2.5)
    assert poly[:, 0].min() == pytest.approx(5.9) and poly[:, 0].max() == pytest.approx(6.3)


def test_regions_nearest_first() -> None:
    cm = _map()
    far = _box(cm, 11.9, 12.3, -1.0, 1.0)
    near = _box(cm, 5.9, 6.3, -1.0, 1.0)
    regions = regions_from_cells(far | near, cm, (2.0, 0.0))
    assert len(regions) == 2
    assert regions[0][:, 0].min() == pytest.approx(5.9) and regions[1][:, 0].min() == pytest.approx(11.9)
    # Clustered by the inflated grid: blobs 6 m apart stay separate, blobs 1 m apart merge.
    inflated = cm.inflate(R_IN).lethal
    assert len(regions_from_cells(far | near, cm, (2.0, 0.0), blocked=inflated)) == 2
    close = _box(cm, 7.3, 7.5, -1.0, 1.0)
    infl2 = cm.inflate(R_IN).lethal
    assert len(regions_from_cells(close | near, cm, (2.0, 0.0), blocked=infl2)) == 1


def test_graded_cost_avoided_when_cheap_and_crossed_when_not() -> None:
    cfg = CFG.model_copy(update={"beta": 4.0})
    cm = _map()
    patch = _box(cm, 7.0, 9.0, -1.0, 1.0, cost=0.9)
    plan = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(plan, Plan)
    inside = cm.lookup(plan.xy)["cost"] > 0.5
    assert not inside.any()
    cm2 = _map()
    _box(cm2, 7.0, 9.0, -3.0, 3.0, cost=0.9)
    plan2 = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm2)
    assert isinstance(plan2, Plan)
    assert (cm2.lookup(plan2.xy)["cost"] > 0.5).any()
    # Straight through: length 12 m plus beta * 0.9 over the 2 m of patch.
    assert plan2.cost == pytest.approx(12.0 + 4.0 * 0.9 * 2.0, rel=0.01)
    assert patch.any()


def test_update_after_one_metre_reuses_the_tree() -> None:
    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    planner = CBitStar(STRAIGHT, CFG)
    first = planner.plan((2.0, 0.0, 0.0), cm)
    again = planner.update((3.0, 0.0, 0.0), cm)
    assert isinstance(first, Plan) and isinstance(again, Plan)
    assert again.reused
    _assert_clear(again, cm)
    assert again.xy[0].tolist() == pytest.approx([3.0, 0.0])
    assert 3 * again.first_solution_evaluations <= first.first_solution_evaluations
    work_scratch = first.edge_evaluations
    work_update = again.edge_evaluations + again.rechecked_edges
    assert 3 * work_update <= work_scratch
    fresh = CBitStar(STRAIGHT, CFG).plan((3.0, 0.0, 0.0), cm)
    assert isinstance(fresh, Plan)
    assert again.cost <= fresh.cost * 1.03


def test_new_obstacle_on_the_path_is_repaired() -> None:
    planner = CBitStar(STRAIGHT, CFG)
    first = planner.plan((2.0, 0.0, 0.0), _map())
    assert isinstance(first, Plan) and np.abs(first.pq[:, 1]).max() < 1e-9
    cm = _map()
    _box(cm, 7.8, 8.2, -0.2, 0.2)
    fixed = planner.update((2.5, 0.0, 0.0), cm)
    assert isinstance(fixed, Plan)
    assert fixed.reused
    _assert_clear(fixed, cm)
    assert np.abs(fixed.pq[:, 1]).max() > 0.6


def test_curved_path_with_box_stays_clear() -> None:
    th = np.linspace(0, np.pi, 300)
    path = TaughtPath.from_points(np.c_[15 * np.sin(th), 15 * (1 - np.cos(th))])
    cm = Costmap.empty(size_x=40, size_y=40, resolution=0.2, center=(5.0, 3.0))
    xy = path.to_xy(7.0, 0.0)[0]
    _box(cm, xy[0] - 0.5, xy[0] + 0.5, xy[1] - 0.5, xy[1] + 0.5)
    plan = CBitStar(path, CFG).plan((*path.to_xy(0.5, 0.0)[0], 0.0), cm)
    assert isinstance(plan, Plan)
    _assert_clear(plan, cm)
    assert plan.pq[-1, 0] == pytest.approx(12.5, abs=1e-6)


def test_deterministic_for_a_seed() -> None:
    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    a = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    b = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(a, Plan) and isinstance(b, Plan)
    assert np.array_equal(a.xy, b.xy) and a.cost == b.cost


def test_start_inside_the_inflation_leaves_it() -> None:
    cm = _map()
    _box(cm, 2.3, 2.7, 0.3, 0.7)  # 0.3 m from the robot: inside its inscribed radius
    plan = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(plan, Plan)
    assert not cm.lookup(plan.xy)["lethal"].any()
    later = plan.xy[np.hypot(plan.xy[:, 0] - 2.0, plan.xy[:, 1]) > R_IN + 0.3]
    assert not cm.inflate(R_IN).lookup(later)["lethal"].any()


def test_start_inside_a_lethal_cell_is_nopath() -> None:
    cm = _map()
    cell = _box(cm, 1.7, 2.3, -0.3, 0.3)
    res = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(res, NoPath)
    assert "inside a lethal cell" in res.reason
    assert (res.blocking_mask == (cell & cm.lethal)).all()


def test_blocked_window_end_slides_along_it() -> None:
    cm = _map()
    _box(cm, 13.5, 14.9, -0.5, 0.5)
    plan = CBitStar(STRAIGHT, CFG_BARE).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(plan, Plan) and plan.pq[-1, 0] == pytest.approx(14.0)
    assert abs(plan.pq[-1, 1]) >= 0.5 + R_IN - 0.2
    point = CBitStar(STRAIGHT, CFG_BARE.model_copy(update={"end_segment": False})).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(point, Plan)
    _assert_clear(point, cm)
    assert abs(point.pq[-1, 1]) == pytest.approx(1.1, abs=0.06)  # first free cell centre past the inflation


def test_window_beyond_the_costmap_is_unknown() -> None:
    cm = Costmap.empty(size_x=10, size_y=10, resolution=0.2, center=(5.0, 0.0))
    plan = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(plan, Plan)
    # 4 m outside the map at unknown_cost 0.5 and beta 2: 8 m + 4 m * 2.
    assert plan.cost == pytest.approx(8.0 + 4.0 * 2.0, abs=1e-6)
    res = CBitStar(STRAIGHT, CFG.model_copy(update={"unknown_is_lethal": True})).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(res, NoPath)
    assert "outside the costmap" in res.reason


@pytest.mark.parametrize("budget", [0.0, -5.0, float("nan"), float("inf")])
def test_bad_budget_raises(budget: float) -> None:
    with pytest.raises(PlanningError, match="budget_ms"):
        CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), _map(), budget_ms=budget)


def test_bad_start_raises() -> None:
    planner = CBitStar(STRAIGHT, CFG)
    with pytest.raises(PlanningError, match="from the taught path"):
        planner.plan((5.0, 3.0, 0.0), _map())
    with pytest.raises(PlanningError, match="outside the costmap"):
        planner.plan((35.0, 0.0, 0.0), _map())
    with pytest.raises(PlanningError, match="finite"):
        planner.plan((np.nan, 0.0, 0.0), _map())


def test_small_budget_still_returns_within_reason() -> None:
    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    res = CBitStar(STRAIGHT, PlannerConfig()).plan((2.0, 0.0, 0.0), cm, budget_ms=1.0)
    assert isinstance(res, Plan)  # the collision-checked raster guide path at worst
    _assert_clear(res, cm)


def _vegetation(seed: int, n: int = 200) -> tuple[Costmap, np.ndarray]:
    """n random lethal single cells / 2x2 blobs in the band 6 m <= x <= 9 m across the corridor."""
    cm = _map()
    rng = np.random.default_rng(seed)
    for _ in range(n):
        i, j = cm.world_to_cell(np.array([[rng.uniform(6.0, 8.8), rng.uniform(-3.5, 3.5)]]))
        s = int(rng.integers(1, 3))
        cm.lethal[i[0] : i[0] + s, j[0] : j[0] + s] = True
        cm.cost[i[0] : i[0] + s, j[0] : j[0] + s] = 1.0
    X, _Y = cm.cell_centers()
    return cm, (X >= 6.0) & (X <= 9.0)


def test_vegetation_band_gives_nopath_with_its_lethal_cells() -> None:
    cm, band = _vegetation(3)
    _X, Y = cm.cell_centers()
    in_corridor = band & cm.lethal & (np.abs(Y) <= 2.5)
    planner = CBitStar(STRAIGHT, CFG)
    for res in (planner.plan((2.0, 0.0, 0.0), cm), planner.update((2.5, 0.0, 0.0), cm)):
        assert isinstance(res, NoPath)
        assert res.reason == "lethal cells cut the corridor"
        assert res.iterations == 0 and res.edge_evaluations == 0  # decided before sampling
        i, j = res.blocking_cells.T
        assert len(i) == int(in_corridor.sum()) == 224
        assert cm.lethal[i, j].all() and band[i, j].all() and (np.abs(Y[i, j]) <= 2.5).all()
        # The blobs the footprint cannot pass between form one region that covers them all.
        assert len(res.regions) == 1
        centres = cm.cell_to_world(i, j)
        assert points_in_polygon(centres, res.regions[0]).all()


def test_cells_touching_at_a_corner_cut_a_diagonal_corridor() -> None:
    # A chain of lethal cells touching only at their corners, across a 45 degree path, with no
    # inflation: the exact chord check cannot cross it, and neither may the connectivity test.
    path = TaughtPath.from_points([[0.0, 0.0], [30.0, 30.0]])
    cm = Costmap.empty(size_x=30, size_y=30, resolution=0.2, center=(7.0, 7.0))
    i0, j0 = cm.world_to_cell(np.array([[7.0, 7.0]]))
    ii, jj = np.indices(cm.lethal.shape)
    chain = ii + jj == i0[0] + j0[0]
    cm.lethal[chain] = True
    cfg = CFG.model_copy(update={"inflation_radius": 0.0})
    res = CBitStar(path, cfg).plan((2.0, 2.0, np.pi / 4), cm)
    assert isinstance(res, NoPath)
    assert res.reason == "lethal cells cut the corridor"
    q = path.to_pq(cm.cell_to_world(*np.nonzero(chain)), p_hint=2.8, window=20.0)[:, 1]
    assert len(res.blocking_cells) == int((np.abs(q) <= 2.5).sum()) == 17
    assert chain[tuple(res.blocking_cells.T)].all()
    assert len(res.regions) == 1


def test_update_keeps_a_valid_solution_and_polishes_it_briefly() -> None:
    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    cfg = CFG.model_copy(update={"stall_batches": 0, "budget_ms": 150.0})
    planner = CBitStar(STRAIGHT, cfg)
    first = planner.plan((2.0, 0.0, 0.0), cm)
    kept = planner.update((2.5, 0.0, 0.0), cm)
    assert isinstance(first, Plan) and isinstance(kept, Plan) and kept.reused
    _assert_clear(kept, cm)
    assert kept.cost <= first.cost - 0.45  # 0.5 m of progress, same detour
    # The solution survived the re-check: update polishes it for update_improve_ms only.
    assert kept.kept and not first.kept
    # A broken solution gets the whole budget: an obstacle on the kept path.
    cm2 = _map()
    _box(cm2, 7.4, 8.6, -0.6, 0.6)
    on_path = kept.xy[np.argmin(np.abs(kept.xy[:, 0] - 8.0))]
    _box(cm2, on_path[0] - 0.1, on_path[0] + 0.1, on_path[1] - 0.1, on_path[1] + 0.1)
    fixed = planner.update((3.0, 0.0, 0.0), cm2)
    assert isinstance(fixed, Plan) and fixed.reused and not fixed.kept
    _assert_clear(fixed, cm2)


def test_grid_path_fallback_is_clear_and_reaches_the_window_end() -> None:
    # The last resort when BIT* and the raster guide both fail: a path through the centres of
    # the robot's free grid component, shortcut, every edge checked exactly.
    import time

    from pivot_nav.planning.fallbacks import grid_plan
    from pivot_nav.planning.results import CallStats

    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    planner = CBitStar(STRAIGHT, CFG_BARE)
    best = planner.plan((2.0, 0.0, 0.0), cm)
    assert isinstance(best, Plan) and planner._search is not None
    search = planner._search
    fallback = grid_plan(
        STRAIGHT, search.prob, search.robot_pq, beta=CFG.beta, stats=CallStats(t0=time.perf_counter())
    )
    assert isinstance(fallback, Plan)
    assert fallback.source == "grid" and best.source == "bitstar"
    _assert_clear(fallback, cm)
    assert fallback.xy[0].tolist() == pytest.approx([2.0, 0.0])
    assert fallback.pq[-1, 0] == pytest.approx(14.0)
    # Its Dijkstra weighs the costmap, not alpha q^2: feasible, within 25% here.
    assert best.cost <= fallback.cost <= 1.25 * best.cost


def test_wall_just_beyond_the_window_end_is_reported_as_the_blocking_region() -> None:
    # The window ends at p = 14; a wall at x in [14.1, 14.5] closes the end segment through its
    # footprint inflation only, so the blocking region is taken from beyond the window.
    cm = _map()
    wall = _box(cm, 14.1, 14.5, -6.0, 6.0)
    res = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(res, NoPath)
    assert res.blocking_mask.any() and len(res.regions) >= 1
    assert not (res.blocking_mask & ~wall).any()  # only the wall's own (un-inflated) cells
    _X, Y = cm.cell_centers()
    assert np.abs(Y[res.blocking_mask]).max() <= 2.5 + INFLATION + 1e-6
    assert np.abs(Y[res.blocking_mask]).min() < 0.2  # across the taught path


def test_corridor_cut_is_the_blocking_rule_over_a_shorter_window_without_a_search() -> None:
    cm = _map()
    wall = _box(cm, 7.9, 8.3, -6.0, 6.0)
    planner = CBitStar(STRAIGHT, CFG)
    cut = planner.corridor_cut((2.0, 0.0, 0.0), cm, ahead_m=8.0)
    assert isinstance(cut, NoPath)
    assert cut.iterations == 0 and cut.edge_evaluations == 0
    _X, Y = cm.cell_centers()
    assert (cut.blocking_mask == (wall & (np.abs(Y) <= 2.5))).all() and len(cut.regions) == 1
    # The same cells as the NoPath of a full plan over the whole window.
    full = CBitStar(STRAIGHT, CFG).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(full, NoPath) and (full.blocking_mask == cut.blocking_mask).all()
    # A window that ends before the wall (and its footprint inflation) is not cut.
    assert planner.corridor_cut((2.0, 0.0, 0.0), cm, ahead_m=4.0) is None


def test_edge_count_stall_ends_the_search_on_work_not_on_the_clock() -> None:
    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    _box(cm, 12.0, 12.6, 0.4, 1.6)
    cfg = CFG.model_copy(update={"stall_edges": 2048})  # a 20 s budget no search reaches
    a = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm)
    b = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(a, Plan) and isinstance(b, Plan)
    # The same work, so the same plan: where the search stopped did not depend on timing.
    assert a.edge_evaluations == b.edge_evaluations
    assert a.cost == b.cost and np.array_equal(a.pq, b.pq)
    _assert_clear(a, cm)
    # Against the batch stall alone (also converged, also deterministic): a quarter of the work,
    # a plan within 2 % of its cost.
    ref = CBitStar(STRAIGHT, CFG.model_copy(update={"stall_edges": 0})).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(ref, Plan)
    assert ref.edge_evaluations > 3 * a.edge_evaluations
    assert a.cost <= ref.cost * 1.02


def test_a_work_budget_ends_the_search_on_edges_not_on_the_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    # budget_edges_per_ms: the search stops after budget_ms x rate edges, however slow the
    # machine. A clock that runs 1 s per look would end a wall-clock search at once; the work
    # budget gives the very same plan as on a normal clock, with the edges it was allowed.
    import time as time_mod

    cm = _map()
    _box(cm, 7.4, 8.6, -0.6, 0.6)
    cfg = PlannerConfig(budget_ms=10.0, budget_edges_per_ms=200.0, stall_batches=0, stall_edges=0)
    normal = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(normal, Plan)
    # All 2000 edges of the budget, less what the batches after the first were charged.
    assert 2000 - normal.batches * cfg.batch_size <= normal.iterations <= 2000

    ticks = iter(range(10**9))
    monkeypatch.setattr(time_mod, "perf_counter", lambda: float(next(ticks)))
    slow = CBitStar(STRAIGHT, cfg).plan((2.0, 0.0, 0.0), cm)
    assert isinstance(slow, Plan)
    assert slow.iterations == normal.iterations and slow.cost == normal.cost
    np.testing.assert_array_equal(slow.xy, normal.xy)
    # The wall-clock budget under that clock: over after the first look.
    wall = CBitStar(STRAIGHT, cfg.model_copy(update={"budget_edges_per_ms": None})).plan((2.0, 0.0, 0.0), cm)
    assert wall.iterations < normal.iterations // 2


def test_a_kept_search_reporting_a_solution_without_nodes_is_not_an_empty_plan(monkeypatch) -> None:
    """A rebind can leave the kept tree saying 'found' with a broken solution chain (no nodes).
    That is no solution: the update falls back (guide or grid plan) or reports no path; it never
    returns a plan without points (the tracker cannot follow one; a closed-loop run crashed so)."""
    from pivot_nav.planning.bitstar import BitStar

    planner = CBitStar(STRAIGHT, CFG)
    cm = _map()
    assert isinstance(planner.plan((2.0, 0.0, 0.0), cm), Plan)
    monkeypatch.setattr(BitStar, "solution_pq", lambda self: np.zeros((0, 2)))
    out = planner.update((3.0, 0.0, 0.0), cm)
    assert isinstance(out, NoPath) or (isinstance(out, Plan) and len(out.xy) >= 2)
    if isinstance(out, Plan):
        assert out.source != "bitstar"  # a fallback's plan, not the broken tree's
