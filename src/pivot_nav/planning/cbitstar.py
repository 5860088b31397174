"""C-BIT*: Batch Informed Trees in the curvilinear (p, q) space of the taught path.

Sehn, Wu and Barfoot, "Along similar lines" (CRV 2023); PIVOT section III-D. The tree is rooted
at the far end of the planning window and grows toward the robot, so it survives while the
robot advances. Outline of one call::

    project robot -> inflate costmap -> rasterise corridor (connectivity; NoPath region)
      -> [update: re-check the tree's edges, drop what became invalid, move the target]
      -> BIT*: batches of informed samples, vertex/edge queues ordered by estimated total
         cost, lazy exact edge checks, rewiring, pruning -> best path when the budget ends

Details worth knowing:

* Window end: by default the segment p = p_end, |q| <= q_max (several roots with g = 0;
  ``alpha q^2`` pulls the plan back to q = 0 where it can); ``end_segment=False`` uses the point
  (p_end, 0), slid to the nearest free q when blocked.
* Footprint: the point robot is planned on the costmap inflated by the inscribed radius
  (:mod:`pivot_nav.planning.field`). A robot that starts inside the inflation may leave it; a
  robot inside an un-inflated lethal cell gets ``NoPath``.
* Heuristics are Euclidean distances between the x,y images of (p, q) points: admissible
  because the integrand is >= 1 and an edge's image is never shorter than its chord.
* Determinism: the random generator is seeded from ``cfg.seed``; a call that stops by
  convergence (``stall_batches``) rather than by the clock gives the same answer every run.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from pivot_nav.config.planner import PlannerConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.planning import field as fld
from pivot_nav.planning.errors import PlanningError
from pivot_nav.planning.path import TaughtPath

__all__ = ["CBitStar", "NoPath", "Plan"]

_DEAD, _SAMPLE, _VERTEX = 0, 1, 2
_BACK_MARGIN = 0.5
_MAX_NODES = 4000
_INF = math.inf


@dataclass(frozen=True, eq=False)
class Plan:
    """A path from the robot to the window end.

    Attributes:
        xy: (N, 2) odom-frame points, robot first, spaced at most ``edge_step`` along (p, q).
        yaw: (N,) heading of the path at each point (rad).
        pq: (N, 2) curvilinear coordinates of the points.
        cost: integral of (1 + alpha q^2 + beta c) ds along the path.
        length: length of the path in x,y (m).
        first_solution_ms: time from the call's start to its first solution (ms).
        elapsed_ms: duration of the call (ms).
        iterations: edges taken from the edge queue.
        edge_evaluations: exact edge-cost integrations (the planner's main work).
        first_solution_evaluations: exact edge integrations until the first solution.
        batches: sample batches processed in this call.
        vertices: tree size when the call returned.
        reused: the call kept the tree from the previous one.
        rechecked_edges: tree edges re-integrated on the new costmap by ``update`` (one
            vectorised pass, not counted in ``edge_evaluations``).
        kept: ``update`` found the previous solution still valid and only polished it for
            ``update_improve_ms``.
    """

    xy: NDArray[np.float64]
    yaw: NDArray[np.float64]
    pq: NDArray[np.float64]
    cost: float
    length: float
    first_solution_ms: float
    elapsed_ms: float
    iterations: int
    edge_evaluations: int = 0
    first_solution_evaluations: int = 0
    batches: int = 0
    vertices: int = 0
    reused: bool = False
    rechecked_edges: int = 0
    kept: bool = False


@dataclass(frozen=True, eq=False)
class NoPath:
    """No path inside the corridor: the cells that cut it.

    Attributes:
        blocking_mask: (H, W) bool on the grid of the costmap given to the call.
        blocking_cells: (K, 2) int rows [i, j] of that mask.
        regions: polygons (M, 2) in the costmap frame, one per 8-connected cluster of
            blocking cells (convex hull of the cells), nearest to the robot first.
        elapsed_ms: duration of the call (ms).
        reason: what blocked the plan, in words.
        iterations, edge_evaluations: work done before giving up.
    """

    blocking_mask: NDArray[np.bool_]
    blocking_cells: NDArray[np.int64]
    regions: list[NDArray[np.float64]]
    elapsed_ms: float
    reason: str
    iterations: int = 0
    edge_evaluations: int = 0


@dataclass
class _Problem:
    field: fld.Field
    raster: fld.Raster
    p_lo: float
    p_hi: float


@dataclass
class _Stats:
    t0: float
    evals: int = 0
    iterations: int = 0
    batches: int = 0
    first_ms: float = _INF
    first_evals: int = 0
    rechecked: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


class CBitStar:
    """Curvilinear BIT* along a taught path.

    Args:
        path: the taught path.
        cfg: planner settings.
        robot: platform (footprint radii); defaults to the Warthog.
    """

    def __init__(
        self, path: TaughtPath, cfg: PlannerConfig | None = None, *, robot: RobotConfig | None = None
    ) -> None:
        self.path = path
        self.cfg = cfg if cfg is not None else PlannerConfig()
        self.robot = robot if robot is not None else RobotConfig()
        self.inflation = (
            float(self.cfg.inflation_radius)
            if self.cfg.inflation_radius is not None
            else self.robot.inscribed_radius
        )
        self.last_p: float | None = None
        self._tree: _Tree | None = None
        _warm_up(path)

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget the tree and the last projection (the next call plans from scratch)."""
        self._tree = None
        self.last_p = None

    def plan(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Plan | NoPath:
        """Plan from scratch from the robot pose (x, y, yaw in the costmap frame).

        Raises:
            PlanningError: non-finite pose, robot outside the costmap or farther from the
                taught path than the corridor allows, or a budget that is not positive.
        """
        stats = _Stats(t0=time.perf_counter())
        budget = self._budget(budget_ms)
        x, y, p_r, q_r = self._locate(robot_pose, costmap)
        p_end = min(p_r + self.cfg.window_length, self.path.length)
        self._tree = None
        if p_end - p_r < 2 * self.cfg.edge_step:
            return self._trivial(x, y, p_r, q_r, p_end, costmap, stats)
        prob = self._problem(costmap, x, y, p_r, q_r, p_end)
        early = self._early_nopath(prob, x, y, p_r, q_r, stats)
        if early is not None:
            return early
        tree = _Tree(self, prob, p_r, q_r, p_end, np.random.default_rng(self.cfg.seed))
        if not tree.roots:
            return self._nopath(prob, x, y, p_r, stats, "every point of the window end is blocked")
        tree.add_seeds(guide=True)
        self._tree = tree
        return self._finish(tree.search(stats, budget), prob, x, y, p_r, stats, reused=False)

    def update(self, robot_pose: Any, costmap: Costmap, *, budget_ms: float | None = None) -> Plan | NoPath:
        """Replan keeping the tree: re-project the robot, re-check the tree on the new costmap,
        repair what became invalid, continue the search. Falls back to :meth:`plan` when no
        tree exists or the robot has advanced ``reroot_distance`` since the tree was rooted.

        When the kept solution survives (every tree edge re-integrated on the new costmap is
        still finite, the robot joins the tree, and the re-rooted cost is at most
        ``1 + update_keep_tolerance`` times the previous one), the search only polishes it for
        ``update_improve_ms`` (a few ms) instead of the whole budget; a broken or much dearer
        solution gets the whole budget. The connectivity test (NoPath with its blocking region)
        runs first in every case.
        """
        tree = self._tree
        if tree is None:
            return self.plan(robot_pose, costmap, budget_ms=budget_ms)
        stats = _Stats(t0=time.perf_counter())
        budget = self._budget(budget_ms)
        x, y, p_r, q_r = self._locate(robot_pose, costmap)
        advanced = p_r - tree.p_rooted
        if (
            (advanced > self.cfg.reroot_distance and tree.p_end < self.path.length - 1e-9)
            or advanced < -1.0
            or p_r >= tree.p_end - 2 * self.cfg.edge_step
        ):
            self._tree = None
            return self.plan(robot_pose, costmap, budget_ms=budget_ms)
        prob = self._problem(costmap, x, y, p_r, q_r, tree.p_end)
        early = self._early_nopath(prob, x, y, p_r, q_r, stats)
        if early is not None:
            return early
        tree.rebind(prob, p_r, q_r, stats)
        if not tree.roots:
            return self._nopath(prob, x, y, p_r, stats, "every point of the window end is blocked")
        if stats.extra.get("kept"):
            budget = min(budget, self.cfg.update_improve_ms / 1000.0)
        return self._finish(tree.search(stats, budget), prob, x, y, p_r, stats, reused=True)

    def corridor_cut(self, robot_pose: Any, costmap: Costmap, *, ahead_m: float) -> NoPath | None:
        """The planner's own blocking rule over ``[robot, robot + ahead_m]`` without a search.

        Returns the ``NoPath`` (with its blocking cells and regions) that :meth:`plan` would
        return if the window ended ``ahead_m`` ahead and lethal cells cut the corridor there,
        else None. The navigator asks about such regions before the robot reaches them.
        """
        stats = _Stats(t0=time.perf_counter())
        x, y, p_r, q_r = self._locate(robot_pose, costmap)
        p_end = min(p_r + float(ahead_m), self.path.length)
        if p_end - p_r < 2 * self.cfg.edge_step:
            return None
        prob = self._problem(costmap, x, y, p_r, q_r, p_end)
        return self._early_nopath(prob, x, y, p_r, q_r, stats)

    # ------------------------------------------------------------------ helpers
    def _budget(self, budget_ms: float | None) -> float:
        b = self.cfg.budget_ms if budget_ms is None else budget_ms
        if not (isinstance(b, int | float) and math.isfinite(b) and b > 0):
            raise PlanningError(
                f"budget_ms must be a positive finite number of milliseconds, got {budget_ms!r}"
            )
        return float(b) / 1000.0

    def _locate(self, robot_pose: Any, costmap: Costmap) -> tuple[float, float, float, float]:
        try:
            pose = np.asarray(robot_pose, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise PlanningError(f"robot pose must be (x, y, yaw) numbers, got {robot_pose!r}") from None
        if pose.shape[0] not in (2, 3) or not np.isfinite(pose).all():
            raise PlanningError(f"robot pose must be 2 or 3 finite numbers (x, y[, yaw]), got {robot_pose!r}")
        x, y = float(pose[0]), float(pose[1])
        i, j = costmap.world_to_cell(np.array([[x, y]]))
        if not costmap.in_bounds(i, j)[0]:
            x0, x1, y0, y1 = costmap.extent
            raise PlanningError(
                f"robot at ({x:.2f}, {y:.2f}) is outside the costmap "
                f"(x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f})"
            )
        p, q = self.path.project(x, y, last_p=self.last_p, ahead=self.cfg.projection_window)
        limit = self.cfg.max_start_offset if self.cfg.max_start_offset is not None else self.cfg.q_max
        if abs(q) > limit + 1e-9:
            raise PlanningError(
                f"robot at ({x:.2f}, {y:.2f}) is {abs(q):.2f} m from the taught path (p = {p:.2f} m); "
                f"the corridor allows at most {limit:.2f} m (planner.q_max / planner.max_start_offset)"
            )
        if p > self.path.length + 1.0 or p < -1.0:
            raise PlanningError(
                f"robot at ({x:.2f}, {y:.2f}) projects to p = {p:.2f} m, "
                f"outside the taught path [0, {self.path.length:.2f}]"
            )
        self.last_p = p
        return x, y, p, q

    def _problem(
        self, costmap: Costmap, x: float, y: float, p_r: float, q_r: float, p_end: float
    ) -> _Problem:
        cfg = self.cfg
        f = fld.build_field(
            costmap,
            inflation=self.inflation,
            circumscribed=self.robot.circumscribed_radius,
            circumscribed_cost=cfg.circumscribed_cost,
            unknown_is_lethal=cfg.unknown_is_lethal,
            unknown_cost=cfg.unknown_cost,
            alpha=cfg.alpha,
            beta=cfg.beta,
            edge_step=cfg.edge_step,
            start_xy=(x, y),
        )
        p_lo = p_r - _BACK_MARGIN
        step = min(cfg.raster_step, 0.5 * costmap.resolution)
        raster = fld.rasterise(
            self.path,
            f,
            p_lo=p_lo,
            p_hi=p_end,
            q_max=cfg.q_max,
            step=step,
            start_pq=(p_r, q_r),
            alpha=cfg.alpha,
            beta=cfg.beta,
            robot_xy=(x, y),
        )
        return _Problem(field=f, raster=raster, p_lo=p_lo, p_hi=p_end)

    def _early_nopath(
        self, prob: _Problem, x: float, y: float, p_r: float, q_r: float, stats: _Stats
    ) -> NoPath | None:
        f = prob.field
        if f.raw_at(np.array([[x, y]]))[0]:
            mask = self._start_component(prob, x, y, p_r)
            return self._make_nopath(mask, prob, x, y, stats, "the robot is inside a lethal cell")
        if f.blocked_at(np.array([[x, y]]))[0]:
            return self._nopath(prob, x, y, p_r, stats, "the robot is enclosed by the inflated obstacles")
        if not self._end_reachable(prob):
            where = ""
            end_xy = self.path.to_xy(prob.p_hi, 0.0)
            i, j = f.costmap.world_to_cell(end_xy)
            if not f.costmap.in_bounds(i, j)[0]:
                where = " (the window end lies outside the costmap, which counts as unknown)"
            return self._nopath(prob, x, y, p_r, stats, "lethal cells cut the corridor" + where)
        return None

    def _end_reachable(self, prob: _Problem) -> bool:
        return bool(prob.raster.reachable[-1].any())

    def _start_component(self, prob: _Problem, x: float, y: float, p_r: float) -> NDArray[np.bool_]:
        from scipy import ndimage

        f = prob.field
        lab, _ = ndimage.label(f.raw, structure=np.ones((3, 3), bool))
        i, j = f.costmap.world_to_cell(np.array([[x, y]]))
        comp = lab == lab[i[0], j[0]]
        ii, jj = np.nonzero(comp)
        pq = self.path.to_pq(f.costmap.cell_to_world(ii, jj), p_hint=p_r, window=self.cfg.window_length + 2)
        keep = (pq[:, 0] >= prob.p_lo) & (pq[:, 0] <= prob.p_hi) & (np.abs(pq[:, 1]) <= self.cfg.q_max + 1e-6)
        mask = np.zeros(f.raw.shape, bool)
        mask[ii[keep], jj[keep]] = True
        return mask

    def _nopath(self, prob: _Problem, x: float, y: float, p_r: float, stats: _Stats, reason: str) -> NoPath:
        mask = fld.blocking_cells(
            self.path,
            prob.field,
            prob.raster,
            p_lo=prob.p_lo,
            p_hi=prob.p_hi,
            q_max=self.cfg.q_max,
            p_hint=p_r,
            margin=self.inflation,
        )
        return self._make_nopath(mask, prob, x, y, stats, reason)

    def _make_nopath(
        self, mask: NDArray[np.bool_], prob: _Problem, x: float, y: float, stats: _Stats, reason: str
    ) -> NoPath:
        cells = np.argwhere(mask).astype(np.int64)
        regions = (
            fld.regions_from_cells(mask, prob.field.costmap, (x, y), blocked=prob.field.blocked)
            if len(cells)
            else []
        )
        return NoPath(
            blocking_mask=mask,
            blocking_cells=cells,
            regions=regions,
            elapsed_ms=1000.0 * (time.perf_counter() - stats.t0),
            reason=reason,
            iterations=stats.iterations,
            edge_evaluations=stats.evals,
        )

    def _trivial(
        self, x: float, y: float, p_r: float, q_r: float, p_end: float, costmap: Costmap, stats: _Stats
    ) -> Plan | NoPath:
        """The robot is at the end of the taught path: the plan is the robot's own position."""
        xy = np.array([[x, y]])
        ms = 1000.0 * (time.perf_counter() - stats.t0)
        yaw = self.path.heading(p_r)
        return Plan(
            xy=xy, yaw=yaw, pq=np.array([[p_r, q_r]]), cost=0.0, length=0.0,
            first_solution_ms=ms, elapsed_ms=ms, iterations=0,
        )  # fmt: skip

    def _finish(
        self, found: bool, prob: _Problem, x: float, y: float, p_r: float, stats: _Stats, *, reused: bool
    ) -> Plan | NoPath:
        tree = self._tree
        assert tree is not None
        if found:
            return tree.make_plan(stats, reused=reused)
        fallback = tree.guide_plan(stats)
        if fallback is None:
            fallback = tree.grid_plan(stats)
        if fallback is not None:
            return fallback
        return self._nopath(prob, x, y, p_r, stats, "no collision-free path found within the time budget")


def _warm_up(path: TaughtPath) -> None:
    """Load (or compile) the numba kernels now, so the first plan's budget is not spent on it."""
    from pivot_nav.planning import _kernels as k

    blocked = np.zeros((2, 2), np.uint8)
    cost = np.zeros((2, 2), np.float32)
    prm = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.5])
    k.edge_cost(path.array, blocked, cost, prm, 0.0, 0.0, 0.1, 0.0)
    k.edge_costs(path.array, blocked, cost, prm, np.zeros((1, 4)))
    k.sample_edge(path.array, prm, 0.0, 0.0, 0.1, 0.0)
    k.dijkstra_raster(np.ones((2, 2), np.bool_), np.ones((2, 2)), 0.1, 0.1, 0, 0)
    z = np.zeros(2)
    k.expand_vertex(0, np.array([1]), np.array([2, 1], np.int8), np.zeros((2, 2)), np.zeros((2, 2)),
                    z, z, z, z,
                    np.array([-1, -1]), True, 1.0, 0.0)  # fmt: skip


class _Tree:
    """BIT* state: nodes (samples and vertices) in (p, q), their x,y images, costs and queues."""

    def __init__(
        self, owner: CBitStar, prob: _Problem, p_r: float, q_r: float, p_end: float, rng: np.random.Generator
    ) -> None:
        self.o = owner
        self.cfg = owner.cfg
        self.path = owner.path
        self.rng = rng
        self.prob = prob
        self.p_end = p_end
        self.p_rooted = p_r
        cap = 1024
        self.n = 0
        self.pq = np.zeros((cap, 2))
        self.xy = np.zeros((cap, 2))
        self.g = np.full(cap, _INF)
        self.ec = np.full(cap, _INF)
        self.gh = np.full(cap, _INF)
        self.hh = np.full(cap, _INF)
        self.ho = np.full(cap, _INF)
        self.parent = np.full(cap, -1, np.int64)
        self.state = np.zeros(cap, np.int8)
        self.rewired = np.zeros(cap, bool)
        self.children: list[list[int]] = []
        self.roots: list[int] = []
        self.c_best = _INF
        self.first_batch = True
        self.stalled = False
        self.stall_credit = 0
        self._make_roots()
        self.target = self._add(np.array([[p_r, q_r]]), _SAMPLE)[0]
        self._refresh_heuristics()

    # ------------------------------------------------------------------ node storage
    def _grow(self, extra: int) -> None:
        need = self.n + extra
        cap = len(self.g)
        if need <= cap:
            return
        new = max(need, 2 * cap)

        def ext(a: NDArray[Any], fill: Any) -> NDArray[Any]:
            shape = (new - cap, *a.shape[1:])
            return np.concatenate([a, np.full(shape, fill, dtype=a.dtype)])

        self.pq = ext(self.pq, 0.0)
        self.xy = ext(self.xy, 0.0)
        self.g = ext(self.g, _INF)
        self.ec = ext(self.ec, _INF)
        self.gh = ext(self.gh, _INF)
        self.hh = ext(self.hh, _INF)
        self.ho = ext(self.ho, _INF)
        self.parent = ext(self.parent, -1)
        self.state = ext(self.state, _DEAD)
        self.rewired = ext(self.rewired, False)

    def _add(self, pq: NDArray[np.float64], state: int) -> NDArray[np.int64]:
        from pivot_nav.planning._kernels import map_pq

        m = len(pq)
        self._grow(m)
        idx = np.arange(self.n, self.n + m)
        self.pq[idx] = pq
        self.xy[idx] = map_pq(self.path.array, np.ascontiguousarray(pq))[:, :2]
        self.state[idx] = state
        self.g[idx] = _INF
        self.parent[idx] = -1
        self.rewired[idx] = False
        self.children.extend([] for _ in range(m))
        self.n += m
        if self.roots:
            self.gh[idx] = self._g_hat(self.xy[idx], self.pq[idx, 1])
            if hasattr(self, "target"):
                self.hh[idx] = self._h_hat(self.xy[idx], self.pq[idx, 1])
                self.ho[idx] = self._h_order(self.pq[idx], self.hh[idx])
        return idx

    def _h_order(self, pq: NDArray[np.float64], h_adm: NDArray[np.float64]) -> NDArray[np.float64]:
        """Ordering heuristic (AIT*-like): the raster Dijkstra cost-to-robot, never below the admissible one.

        Used only to order the queues; pruning and the batch bound use the admissible ``hh``.
        """
        r = self.prob.raster
        dp = r.pp[1] - r.pp[0]
        dq = r.qq[1] - r.qq[0]
        a = (pq[:, 0] - r.pp[0]) / dp
        b = (pq[:, 1] - r.qq[0]) / dq
        best = np.full(len(pq), _INF)
        for fa in (np.floor, np.ceil):
            for fb in (np.floor, np.ceil):
                ia = np.clip(fa(a).astype(np.int64), 0, len(r.pp) - 1)
                ib = np.clip(fb(b).astype(np.int64), 0, len(r.qq) - 1)
                best = np.minimum(best, r.dist[ia, ib])
        out = np.where(np.isfinite(best), np.maximum(best, h_adm), h_adm)
        return np.asarray(out)

    def _make_roots(self) -> None:
        cfg = self.cfg
        q_max = cfg.q_max
        f = self.prob.field
        if cfg.end_segment:
            k = max(1, round(2 * q_max / cfg.end_spacing))
            qs = np.linspace(-q_max, q_max, k + 1)
        else:
            fine = np.linspace(-q_max, q_max, 2 * int(np.ceil(q_max / 0.05)) + 1)
            qs = fine[np.argsort(np.abs(fine), kind="stable")]
        pq = np.stack([np.full(len(qs), self.p_end), qs], axis=1)
        xy = self.path.to_xy(pq[:, 0], pq[:, 1])
        free = ~f.blocked_at(xy)
        # A root must also be reachable in the raster (same side of every wall as the robot).
        reach_end = self.prob.raster.reachable[-1]
        rq = self.prob.raster.qq
        nearest = np.clip(np.rint((qs - rq[0]) / (rq[1] - rq[0])).astype(int), 0, len(rq) - 1)
        ok = free & reach_end[nearest]
        if not cfg.end_segment:
            first = np.nonzero(ok)[0][:1]
            ok = np.zeros(len(qs), bool)
            ok[first] = True
        pq = pq[ok]
        if len(pq) == 0:
            return
        idx = self._add(pq, _VERTEX)
        self.roots = [int(i) for i in idx]
        self.root_xy = self.xy[idx].copy()
        self.root_q = self.pq[idx, 1].copy()
        self.g[idx] = 0.0
        self.gh[idx] = 0.0
        self.ec[idx] = 0.0
        self.rewired[idx] = True

    def _lateral_bound(self, qa: NDArray[np.float64], qb: Any) -> NDArray[np.float64]:
        # int alpha q^2 ds >= alpha |int q^2 dq| = alpha |qb^3 - qa^3| / 3, since ds >= |dq|.
        return np.asarray(self.cfg.alpha * np.abs(np.asarray(qb) ** 3 - qa**3) / 3.0)

    def _g_hat(self, xy: NDArray[np.float64], q: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        d = np.hypot(xy[:, None, 0] - self.root_xy[None, :, 0], xy[:, None, 1] - self.root_xy[None, :, 1])
        if q is not None:
            d = d + self._lateral_bound(q[:, None], self.root_q[None, :])
        return np.asarray(d.min(axis=1))

    def _h_hat(self, xy: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
        t = self.target
        d = np.hypot(xy[:, 0] - self.xy[t, 0], xy[:, 1] - self.xy[t, 1])
        return np.asarray(d + self._lateral_bound(q, self.pq[t, 1]))

    def _refresh_heuristics(self) -> None:
        n = self.n
        self.hh[:n] = self._h_hat(self.xy[:n], self.pq[:n, 1])
        self.ho[:n] = self._h_order(self.pq[:n], self.hh[:n])
        self.ho[self.target] = 0.0
        if self.roots:
            self.gh[:n] = self._g_hat(self.xy[:n], self.pq[:n, 1])
            self.gh[self.roots] = 0.0

    # ------------------------------------------------------------------ seeds and samples
    def add_seeds(self, *, guide: bool) -> None:
        """q = 0 samples along the taught path and (optionally) samples along the raster guide path."""
        cfg = self.cfg
        p0 = self.pq[self.target, 0]
        ps = np.arange(self.p_end - cfg.seed_spacing, p0 + 1e-9, -cfg.seed_spacing)
        pq = [np.stack([ps, np.zeros_like(ps)], axis=1)]
        if guide and cfg.guide_seeds:
            pq.append(self._guide_pq())
        seeds = np.concatenate(pq) if pq else np.zeros((0, 2))
        self._add_free(seeds)

    def _guide_pq(self) -> NDArray[np.float64]:
        r = self.prob.raster
        end = self._best_end_node()
        if end is None:
            return np.zeros((0, 2))
        nodes = fld.guide_nodes(r, end)
        stride = max(1, round(0.3 / (r.pp[1] - r.pp[0])))
        nodes = nodes[::stride]
        return np.stack([r.pp[nodes[:, 0]], r.qq[nodes[:, 1]]], axis=1)

    def _best_end_node(self) -> tuple[int, int] | None:
        r = self.prob.raster
        last = r.dist[-1]
        if not np.isfinite(last).any():
            return None
        if not self.cfg.end_segment:
            rq = r.qq
            b = int(np.clip(round((self.pq[self.roots[0], 1] - rq[0]) / (rq[1] - rq[0])), 0, len(rq) - 1))
            if np.isfinite(last[b]):
                return (len(r.pp) - 1, b)
        return (len(r.pp) - 1, int(np.argmin(last)))

    def _add_free(self, pq: NDArray[np.float64]) -> None:
        if len(pq) == 0:
            return
        xy = self.path.to_xy(pq[:, 0], pq[:, 1])
        keep = ~self.prob.field.blocked_at(xy)
        if keep.any():
            self._add(pq[keep], _SAMPLE)

    def _sample(self, m: int) -> None:
        """m free samples, uniform in the window, restricted to the informed set once solved."""
        from pivot_nav.planning._kernels import map_pq

        cfg = self.cfg
        p_lo = max(self.prob.p_lo, self.pq[self.target, 0] - _BACK_MARGIN)
        p_hi = self.p_end
        got: list[NDArray[np.float64]] = []
        have = 0
        self.xy[self.target]
        for _ in range(12):
            k = max(4 * (m - have), 16) if math.isfinite(self.c_best) else max(2 * (m - have), 16)
            pq = np.stack(
                [self.rng.uniform(p_lo, p_hi, k), self.rng.uniform(-cfg.q_max, cfg.q_max, k)], axis=1
            )
            xy = map_pq(self.path.array, pq)[:, :2]
            ok = ~self.prob.field.blocked_at(xy)
            if math.isfinite(self.c_best):
                f = self._g_hat(xy, pq[:, 1]) + self._h_hat(xy, pq[:, 1])
                ok &= f < self.c_best
            pq = pq[ok][: m - have]
            got.append(pq)
            have += len(pq)
            if have >= m:
                break
        if have:
            self._add(np.concatenate(got), _SAMPLE)

    # ------------------------------------------------------------------ tree surgery
    def _rebuild_children(self) -> None:
        self.children = [[] for _ in range(self.n)]
        for v in np.nonzero((self.state[: self.n] == _VERTEX) & (self.parent[: self.n] >= 0))[0]:
            self.children[int(self.parent[v])].append(int(v))

    def _order(self) -> list[int]:
        """Vertices in breadth-first order from the roots."""
        out = list(self.roots)
        k = 0
        while k < len(out):
            out.extend(self.children[out[k]])
            k += 1
        return out

    def _detach(self, bad: NDArray[np.bool_]) -> int:
        """Vertices in ``bad`` and all their descendants go back to samples; returns how many."""
        order = self._order()
        drop = np.zeros(self.n, bool)
        for v in order:
            pa = self.parent[v]
            if bad[v] or (pa >= 0 and drop[pa]):
                drop[v] = True
        idx = np.nonzero(drop)[0]
        if len(idx):
            self.state[idx] = _SAMPLE
            self.g[idx] = _INF
            self.ec[idx] = _INF
            self.parent[idx] = -1
            self.rewired[idx] = False
            self._rebuild_children()
        return len(idx)

    def _recompute_g(self) -> None:
        for v in self._order():
            pa = self.parent[v]
            if pa >= 0:
                self.g[v] = self.g[pa] + self.ec[v]

    def _prune(self) -> None:
        n = self.n
        st = self.state[:n]
        p_min = self.pq[self.target, 0] - _BACK_MARGIN - 1e-9
        behind = self.pq[:n, 0] < p_min
        behind[self.target] = False
        if math.isfinite(self.c_best):
            f_hat = self.gh[:n] + self.hh[:n]
            gone = (st == _SAMPLE) & ((f_hat >= self.c_best) | behind)
            self.state[:n][gone] = _DEAD
            bad = (st == _VERTEX) & ((self.g[:n] + self.hh[:n] > self.c_best * (1 + 1e-9)) | behind)
        else:
            self.state[:n][(st == _SAMPLE) & behind] = _DEAD
            bad = (st == _VERTEX) & behind
        bad[self.roots] = False
        if bad.any():
            self._detach(bad)
            if math.isfinite(self.c_best):
                f_hat = self.gh[:n] + self.hh[:n]
                self.state[:n][(self.state[:n] == _SAMPLE) & (f_hat >= self.c_best)] = _DEAD
            self.state[:n][(self.state[:n] == _SAMPLE) & behind] = _DEAD
        self.state[self.target] = max(int(self.state[self.target]), _SAMPLE)
        self._compact()

    def _compact(self) -> None:
        """Drop dead nodes from the arrays when they are the majority."""
        n = self.n
        alive = self.state[:n] != _DEAD
        if alive.sum() > 0.6 * n:
            return
        keep = np.nonzero(alive)[0]
        remap = np.full(n, -1, np.int64)
        remap[keep] = np.arange(len(keep))
        for name in ("pq", "xy", "g", "ec", "gh", "hh", "ho", "state", "rewired"):
            arr = getattr(self, name)
            setattr(self, name, arr[keep].copy())
        par = self.parent[keep]
        self.parent = np.where(par >= 0, remap[np.maximum(par, 0)], -1)
        self.n = len(keep)
        self.roots = [int(remap[r]) for r in self.roots]
        self.target = int(remap[self.target])
        self._rebuild_children()

    # ------------------------------------------------------------------ replanning
    def rebind(self, prob: _Problem, p_r: float, q_r: float, stats: _Stats) -> None:
        """Move to a new costmap and robot position, keeping what is still valid."""
        from pivot_nav.planning._kernels import edge_costs

        self.prob = prob
        old_target = self.target
        old_path = self._solution_nodes()
        old_cost = float(self.c_best)
        # Roots blocked on the new map are dropped with their subtrees.
        f = prob.field
        n = self.n
        verts = np.nonzero((self.state[:n] == _VERTEX) & (self.parent[:n] >= 0))[0]
        bad = np.zeros(n, bool)
        root_arr = np.asarray(self.roots, dtype=np.int64)
        blocked_roots = f.blocked_at(self.xy[root_arr])
        if blocked_roots.any():
            bad[root_arr[blocked_roots]] = True
        changed = False
        if len(verts):
            pa = self.parent[verts]
            edges = np.ascontiguousarray(np.concatenate([self.pq[pa], self.pq[verts]], axis=1))
            new = edge_costs(self.path.array, f.blocked, f.cost, f.prm, edges)
            stats.rechecked += len(verts)
            inval = ~np.isfinite(new)
            bad[verts[inval]] = True
            delta = np.abs(new - self.ec[verts])
            moved = np.isfinite(new) & (delta > 1e-9 * np.maximum(1.0, self.ec[verts]))
            changed = bool(moved.any() or inval.any())
            self.ec[verts[~inval]] = new[~inval]
        # The old robot node (and anything hanging from it) leaves the tree.
        bad[old_target] = self.state[old_target] == _VERTEX
        self._detach(bad)
        self.state[old_target] = _DEAD
        if blocked_roots.any():
            self.state[root_arr[blocked_roots]] = _DEAD
            self.roots = [int(r) for r, b in zip(root_arr, blocked_roots, strict=True) if not b]
            if self.roots:
                self.root_xy = self.xy[self.roots].copy()
                self.root_q = self.pq[self.roots, 1].copy()
        self._recompute_g()
        if changed:
            # Costs moved: every vertex may now have a better parent nearby.
            self.rewired[: self.n] = False
        # Samples that fell into blocked cells are dropped.
        samp = np.nonzero(self.state[: self.n] == _SAMPLE)[0]
        if len(samp):
            self.state[samp[f.blocked_at(self.xy[samp])]] = _DEAD
        self.target = int(self._add(np.array([[p_r, q_r]]), _SAMPLE)[0])
        self._refresh_heuristics()
        self.c_best = _INF
        self._connect_target(stats)
        path_broken = any(self.state[v] != _VERTEX for v in old_path if v != old_target)
        stats.extra["path_broken"] = path_broken
        stats.extra["kept"] = bool(
            old_path
            and not path_broken
            and math.isfinite(self.c_best)
            and self.c_best <= old_cost * (1.0 + self.cfg.update_keep_tolerance)
        )
        # A tree that had converged on an unchanged map needs one confirming batch, not a full set.
        if self.stalled and not changed and not path_broken and self.cfg.stall_batches:
            self.stall_credit = self.cfg.stall_batches - 1
        if path_broken or not old_path:
            self.add_seeds(guide=True)
        self.first_batch = False
        self._prune()
        self._start_batch(stats, sample=False)

    def _connect_target(self, stats: _Stats) -> None:
        """Join the moved robot to the best nearby vertex (exact checks, best-first, bounded)."""
        from pivot_nav.planning._kernels import edge_cost

        n = self.n
        t = self.target
        verts = np.nonzero(self.state[:n] == _VERTEX)[0]
        if len(verts) == 0:
            return
        d = np.hypot(self.xy[verts, 0] - self.xy[t, 0], self.xy[verts, 1] - self.xy[t, 1])
        near = d <= self._radius()
        verts, d = verts[near], d[near]
        order = np.argsort(self.g[verts] + d, kind="stable")
        f = self.prob.field
        best, best_v, best_c = _INF, -1, _INF
        for k in order[:32]:
            v = int(verts[k])
            if self.g[v] + d[k] >= best:
                break
            c = edge_cost(self.path.array, f.blocked, f.cost, f.prm, *self.pq[v], *self.pq[t])
            stats.evals += 1
            if self.g[v] + c < best:
                best, best_v, best_c = self.g[v] + c, v, c
        if best_v >= 0:
            self._connect(best_v, t, best_c)
            self.c_best = float(self.g[t])
            stats.first_ms = 1000.0 * (time.perf_counter() - stats.t0)
            stats.first_evals = stats.evals

    def _solution_nodes(self) -> list[int]:
        if self.state[self.target] != _VERTEX:
            return []
        out = [self.target]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return out

    # ------------------------------------------------------------------ BIT*
    def _radius(self) -> float:
        cfg = self.cfg
        n = max(int((self.state[: self.n] != _DEAD).sum()), 2)
        n0 = max(cfg.initial_samples, 2)
        r = cfg.connection_radius * math.sqrt((math.log(n) / n) / (math.log(n0) / n0))
        return float(min(cfg.connection_radius, max(cfg.min_connection_radius, r)))

    def _start_batch(self, stats: _Stats, *, sample: bool) -> None:
        stats.batches += 1
        if sample:
            self._prune()
            n_alive = int((self.state[: self.n] != _DEAD).sum())
            m = self.cfg.initial_samples if self.first_batch else self.cfg.batch_size
            m = min(m, max(0, _MAX_NODES - n_alive))
            if m:
                self._sample(m)
            self.first_batch = False
        n = self.n
        alive = np.nonzero(self.state[:n] != _DEAD)[0]
        self.r = self._radius()
        # Neighbour lists of every node for this batch, as CSR (one vectorised query).
        pairs = cKDTree(self.pq[alive]).query_pairs(self.r, output_type="ndarray")
        src_i = alive[np.concatenate([pairs[:, 0], pairs[:, 1]])]
        dst_i = alive[np.concatenate([pairs[:, 1], pairs[:, 0]])]
        order = np.argsort(src_i, kind="stable")
        self.nbr = np.ascontiguousarray(dst_i[order])
        self.indptr = np.concatenate([[0], np.cumsum(np.bincount(src_i, minlength=n))]).astype(np.int64)
        verts = np.nonzero(self.state[:n] == _VERTEX)[0]
        ok = self.g[verts] + self.hh[verts] < self.c_best
        keys = self.g[verts] + self.ho[verts]
        self.qv: list[tuple[float, int]] = [
            (float(k), int(v)) for k, v in zip(keys[ok], verts[ok], strict=True)
        ]
        heapq.heapify(self.qv)
        self.qe: list[tuple[float, int, int]] = []

    def _expand(self, v: int) -> None:
        from pivot_nav.planning._kernels import expand_vertex

        nb = self.nbr[self.indptr[v] : self.indptr[v + 1]]
        if len(nb) == 0:
            return
        keys, xs = expand_vertex(
            v, nb, self.state, self.xy, self.pq, self.g, self.gh, self.hh, self.ho, self.parent,
            not self.rewired[v], self.c_best, self.cfg.alpha,
        )  # fmt: skip
        self.rewired[v] = True
        push = heapq.heappush
        qe = self.qe
        for k, x in zip(keys.tolist(), xs.tolist(), strict=True):
            push(qe, (k, v, x))

    def search(self, stats: _Stats, budget_s: float) -> bool:
        """Run BIT* until the budget ends or the cost stalls; True when a solution exists."""
        from pivot_nav.planning._kernels import edge_cost

        cfg = self.cfg
        deadline = stats.t0 + budget_s
        if not hasattr(self, "qv"):
            self._start_batch(stats, sample=True)
        path_arr = self.path.array
        f = self.prob.field
        blocked, cost, prm = f.blocked, f.cost, f.prm
        stall = self.stall_credit
        self.stall_credit = 0
        self.stalled = False
        batch_start_cost = self.c_best
        clock = time.perf_counter
        while True:
            if clock() > deadline:
                break
            if not self.qe and not self.qv:
                if math.isfinite(self.c_best) and math.isfinite(batch_start_cost):
                    gain = (batch_start_cost - self.c_best) / batch_start_cost
                    stall = stall + 1 if gain < cfg.stall_tolerance else 0
                    if cfg.stall_batches and stall >= cfg.stall_batches:
                        self.stalled = True
                        break
                batch_start_cost = self.c_best
                self._start_batch(stats, sample=True)
                if not self.qv:
                    if math.isfinite(self.c_best):
                        continue
                    break
            qv, qe = self.qv, self.qe
            while qv and (not qe or qv[0][0] <= qe[0][0]):
                _key, v = heapq.heappop(qv)
                if self.state[v] == _VERTEX and self.g[v] + self.hh[v] < self.c_best:
                    self._expand(v)
            if not qe:
                continue
            _key, v, x = heapq.heappop(qe)
            stats.iterations += 1
            if self.state[x] == _DEAD or self.state[v] != _VERTEX:
                continue
            d = math.hypot(self.xy[x, 0] - self.xy[v, 0], self.xy[x, 1] - self.xy[v, 1])
            gv = self.g[v]
            if gv + d >= self.g[x] or gv + d + self.hh[x] >= self.c_best:
                continue
            c = edge_cost(
                path_arr, blocked, cost, prm, self.pq[v, 0], self.pq[v, 1], self.pq[x, 0], self.pq[x, 1]
            )
            stats.evals += 1
            if c == _INF or self.gh[v] + c + self.hh[x] >= self.c_best or gv + c >= self.g[x]:
                continue
            self._connect(v, x, c)
            if self.state[self.target] == _VERTEX:
                best = float(self.g[self.target])
                if best < self.c_best:
                    if not math.isfinite(self.c_best):
                        stats.first_ms = 1000.0 * (clock() - stats.t0)
                        stats.first_evals = stats.evals
                    self.c_best = best
        return bool(math.isfinite(self.c_best))

    def _connect(self, v: int, x: int, c: float) -> None:
        if self.state[x] == _VERTEX:
            old = int(self.parent[x])
            if old >= 0:
                self.children[old].remove(x)
            self.parent[x] = v
            self.ec[x] = c
            self.children[v].append(x)
            # Propagate the improvement to the descendants.
            stack = [x]
            while stack:
                u = stack.pop()
                self.g[u] = self.g[self.parent[u]] + self.ec[u]
                stack.extend(self.children[u])
        else:
            self.state[x] = _VERTEX
            self.parent[x] = v
            self.ec[x] = c
            self.g[x] = self.g[v] + c
            self.children[v].append(x)
            self.rewired[x] = False
            heapq.heappush(self.qv, (float(self.g[x] + self.ho[x]), x))

    # ------------------------------------------------------------------ results
    def _densify(self, nodes: list[int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        from pivot_nav.planning._kernels import sample_edge

        prm = self.prob.field.prm
        rows: list[NDArray[np.float64]] = []
        for a, b in itertools.pairwise(nodes):
            s = sample_edge(self.path.array, prm, self.pq[a, 0], self.pq[a, 1], self.pq[b, 0], self.pq[b, 1])
            rows.append(s if not rows else s[1:])
        arr = np.concatenate(rows) if rows else np.zeros((0, 4))
        return arr[:, :2].copy(), arr[:, 2:].copy()

    def make_plan(self, stats: _Stats, *, reused: bool) -> Plan:
        nodes = self._solution_nodes()
        pq, xy = self._densify(nodes)
        return self._plan_from(pq, xy, float(self.c_best), stats, reused)

    def _plan_from(
        self, pq: NDArray[np.float64], xy: NDArray[np.float64], cost: float, stats: _Stats, reused: bool
    ) -> Plan:
        d = np.diff(xy, axis=0)
        seg = np.hypot(d[:, 0], d[:, 1])
        yaw = np.arctan2(d[:, 1], d[:, 0]) if len(d) else self.path.heading(pq[:1, 0])
        yaw = np.concatenate([yaw, yaw[-1:]]) if len(d) else yaw
        # Zero-length chords (repeated points) take the heading of their neighbour.
        ms = 1000.0 * (time.perf_counter() - stats.t0)
        return Plan(
            xy=xy,
            yaw=np.asarray(yaw, dtype=np.float64),
            pq=pq,
            cost=cost,
            length=float(seg.sum()),
            first_solution_ms=stats.first_ms if math.isfinite(stats.first_ms) else ms,
            elapsed_ms=ms,
            iterations=stats.iterations,
            edge_evaluations=stats.evals,
            first_solution_evaluations=stats.first_evals if math.isfinite(stats.first_ms) else stats.evals,
            batches=stats.batches,
            vertices=int((self.state[: self.n] == _VERTEX).sum()),
            reused=reused,
            rechecked_edges=stats.rechecked,
            kept=bool(stats.extra.get("kept", False)),
        )

    def grid_plan(self, stats: _Stats) -> Plan | None:
        """A path through the centres of the robot's free grid component (the cells the
        connectivity test found connected), shortcut greedily, every edge checked exactly."""
        from pivot_nav.planning._kernels import dijkstra_raster, edge_cost, sample_edge

        r = self.prob.raster
        g = r.grid
        if g is None or not g.end_reachable:
            return None
        f = self.prob.field
        comp = g.label == g.robot_label
        h, w = comp.shape
        cm = f.costmap
        H, W = f.cost.shape
        ci = np.clip(np.arange(h) + g.i0, 0, H - 1)
        cj = np.clip(np.arange(w) + g.j0, 0, W - 1)
        inside = ((np.arange(h) + g.i0 >= 0) & (np.arange(h) + g.i0 < H))[:, None] & (
            (np.arange(w) + g.j0 >= 0) & (np.arange(w) + g.j0 < W)
        )[None, :]
        c_loc = np.where(inside, f.cost[np.ix_(ci, cj)], f.prm[4])
        weight = 1.0 + self.cfg.beta * c_loc.astype(np.float64)
        res = cm.resolution
        dist = dijkstra_raster(comp, weight, res, res, g.robot[0], g.robot[1])
        ends = g.node_cells[-1][g.reach_nodes[-1]]
        d_end = dist[ends[:, 0], ends[:, 1]]
        if not np.isfinite(d_end).any():
            return None
        k = int(np.argmin(d_end))
        cells = fld.descend(dist, g.robot, (int(ends[k, 0]), int(ends[k, 1])))[::-1]
        x0, y0 = cm.origin
        centres = np.stack(
            [x0 + (cells[:, 1] + g.j0 + 0.5) * res, y0 + (cells[:, 0] + g.i0 + 0.5) * res], axis=1
        )
        p_r = float(self.pq[self.target, 0])
        pq = self.path.to_pq(centres, p_hint=p_r, window=self.p_end - p_r + 2.0)
        pq[0] = self.pq[self.target]
        last = np.nonzero(g.reach_nodes[-1] & (g.node_cells[-1] == ends[k]).all(axis=1))[0]
        pq = np.concatenate([pq, [[r.pp[-1], r.qq[int(last[0])]]]]) if len(last) else pq
        arr = self.path.array

        def cost(a: int, b: int) -> float:
            stats.evals += 1
            return float(edge_cost(arr, f.blocked, f.cost, f.prm, pq[a, 0], pq[a, 1], pq[b, 0], pq[b, 1]))

        keep, costs = [0], []
        a = 0
        while a < len(pq) - 1:
            for b in range(min(a + 24, len(pq) - 1), a, -1):
                c = cost(a, b)
                if math.isfinite(c):
                    break
            else:
                return None
            keep.append(b)
            costs.append(c)
            a = b
        rows: list[NDArray[np.float64]] = []
        for a, b in itertools.pairwise(keep):
            s_ = sample_edge(arr, f.prm, pq[a, 0], pq[a, 1], pq[b, 0], pq[b, 1])
            rows.append(s_ if not rows else s_[1:])
        out = np.concatenate(rows)
        stats.first_ms = 1000.0 * (time.perf_counter() - stats.t0)
        return self._plan_from(out[:, :2].copy(), out[:, 2:].copy(), float(sum(costs)), stats, False)

    def guide_plan(self, stats: _Stats) -> Plan | None:
        """The raster guide path as a plan, if every one of its edges checks out exactly."""
        from dataclasses import replace

        from pivot_nav.planning._kernels import dijkstra_raster, edge_cost

        # A stricter raster (a node is free only if the points around it are) keeps the exact
        # chord check from failing on a node that sits on the edge of a blocked cell.
        r0 = self.prob.raster
        h = 0.3 * (r0.pp[1] - r0.pp[0])
        free = r0.free.copy()
        xy = r0.xy.reshape(-1, 2)
        for dx, dy in ((h, h), (h, -h), (-h, h), (-h, -h)):
            free &= ~self.prob.field.blocked_at(xy + np.array([dx, dy])).reshape(free.shape)
        a0, b0 = r0.start
        free[a0, b0] = True
        dist = dijkstra_raster(
            free, r0.weight, float(r0.pp[1] - r0.pp[0]), float(r0.qq[1] - r0.qq[0]), a0, b0
        )
        r = replace(r0, free=free, dist=dist)
        last = dist[-1]
        if not np.isfinite(last).any():
            return None
        end = (len(r.pp) - 1, int(np.argmin(last)))
        nodes = fld.guide_nodes(r, end)[::-1]
        pq = np.stack([r.pp[nodes[:, 0]], r.qq[nodes[:, 1]]], axis=1)
        pq[0] = self.pq[self.target]
        f = self.prob.field
        total = 0.0
        for a, b in itertools.pairwise(pq):
            c = edge_cost(self.path.array, f.blocked, f.cost, f.prm, a[0], a[1], b[0], b[1])
            stats.evals += 1
            if c == _INF:
                return None
            total += c
        from pivot_nav.planning._kernels import sample_edge

        rows: list[NDArray[np.float64]] = []
        for a, b in itertools.pairwise(pq):
            s = sample_edge(self.path.array, f.prm, a[0], a[1], b[0], b[1])
            rows.append(s if not rows else s[1:])
        arr = np.concatenate(rows)
        stats.first_ms = 1000.0 * (time.perf_counter() - stats.t0)
        return self._plan_from(arr[:, :2].copy(), arr[:, 2:].copy(), total, stats, False)
