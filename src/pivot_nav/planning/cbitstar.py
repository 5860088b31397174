"""C-BIT*: Batch Informed Trees in the curvilinear (p, q) space of the taught path.

Sehn, Wu and Barfoot, "Along similar lines" (CRV 2023); PIVOT section III-D. The tree is rooted
at the far end of the planning window and grows toward the robot, so it survives while the
robot advances. Outline of one call::

    project robot -> inflate costmap -> rasterise corridor (connectivity; NoPath region)
      -> [update: re-check the tree's edges, drop what became invalid, move the target]
      -> BIT* (bitstar.py): batches of informed samples, queues ordered by estimated total
         cost, lazy exact edge checks, rewiring, pruning -> best path when the budget ends
      -> none within the budget: the guide path, then the grid path (fallbacks.py)

Parts: :mod:`~pivot_nav.planning.results` (``Plan``, ``NoPath``), :mod:`~pivot_nav.planning.field`
(planning grid, corridor raster), :mod:`~pivot_nav.planning.blocking` (the NoPath region),
:mod:`~pivot_nav.planning.tree` and :mod:`~pivot_nav.planning.bitstar` (the search),
:mod:`~pivot_nav.planning.fallbacks`.

Details worth knowing:

* Window end: by default the segment p = p_end, |q| <= q_max (several roots with g = 0;
  ``alpha q^2`` pulls the plan back to q = 0 where it can); ``end_segment=False`` uses the point
  (p_end, 0), slid to the nearest free q when blocked.
* Footprint: the point robot is planned on the costmap inflated by ``inflation_radius``
  (:mod:`pivot_nav.planning.field`). A robot that starts inside the inflation may leave it; a
  robot inside an un-inflated lethal cell gets ``NoPath``.
* Determinism: the random generator is seeded from ``cfg.seed``; a call that stops by
  convergence (``stall_batches``) rather than by the clock gives the same answer every run.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pivot_nav.config.planner import PlannerConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.planning import blocking, fallbacks
from pivot_nav.planning import field as fld
from pivot_nav.planning.bitstar import BitStar
from pivot_nav.planning.errors import PlanningError
from pivot_nav.planning.path import TaughtPath
from pivot_nav.planning.results import CallStats, NoPath, Plan, PlanSource, assemble_plan, densify

__all__ = ["CBitStar", "NoPath", "Plan", "PlanSource"]

#: update() plans afresh when the robot projects this far behind where the tree was rooted
#: (m): a reversing robot or a re-projection onto an earlier pass of the path.
_MAX_BACKTRACK = 1.0
#: A robot may project this far beyond either end of the taught path (m) before it is an
#: error: the path continues straight there, and a stop a little past the end is normal.
_PATH_END_SLACK = 1.0
#: Extra p searched around the window when projecting cells onto the path (m): the window's
#: cells may project a little beyond it at bends.
_PROJECTION_SLACK = 2.0

_REASON_ENCLOSED = "the robot is enclosed by the inflated obstacles"
_REASON_END_BLOCKED = "every point of the window end is blocked"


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
        self._search: BitStar | None = None
        from pivot_nav.planning._kernels import warm_up

        warm_up(path.array)

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget the tree and the last projection (the next call plans from scratch)."""
        self._search = None
        self.last_p = None

    def plan(
        self, robot_pose: ArrayLike, costmap: Costmap, *, budget_ms: float | None = None
    ) -> Plan | NoPath:
        """Plan from scratch from the robot pose (x, y[, yaw] in the costmap frame).

        Raises:
            PlanningError: non-finite pose, robot outside the costmap or farther from the
                taught path than the corridor allows, or a budget that is not positive.
        """
        stats = CallStats(t0=time.perf_counter())
        budget = self._budget(budget_ms)
        x, y, p_r, q_r = self._locate(robot_pose, costmap)
        p_end = min(p_r + self.cfg.window_length, self.path.length)
        self._search = None
        if p_end - p_r < 2 * self.cfg.edge_step:
            return self._trivial(x, y, p_r, q_r, costmap, stats)
        prob = self._problem(costmap, x, y, p_r, q_r, p_end)
        early = self._early_nopath(prob, x, y, p_r, stats)
        if early is not None:
            return early
        search = BitStar(self.cfg, self.path, prob, p_r, q_r, p_end, np.random.default_rng(self.cfg.seed))
        if not search.roots:
            return self._nopath(prob, x, y, p_r, stats, _REASON_END_BLOCKED)
        search.add_seeds()
        self._search = search
        return self._finish(search, search.search(stats, budget), prob, x, y, p_r, stats, reused=False)

    def update(
        self, robot_pose: ArrayLike, costmap: Costmap, *, budget_ms: float | None = None
    ) -> Plan | NoPath:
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
        search = self._search
        if search is None:
            return self.plan(robot_pose, costmap, budget_ms=budget_ms)
        stats = CallStats(t0=time.perf_counter())
        budget = self._budget(budget_ms)
        x, y, p_r, q_r = self._locate(robot_pose, costmap)
        advanced = p_r - search.p_rooted
        if (
            (advanced > self.cfg.reroot_distance and search.p_end < self.path.length - 1e-9)
            or advanced < -_MAX_BACKTRACK
            or p_r >= search.p_end - 2 * self.cfg.edge_step
        ):
            self._search = None
            return self.plan(robot_pose, costmap, budget_ms=budget_ms)
        prob = self._problem(costmap, x, y, p_r, q_r, search.p_end)
        early = self._early_nopath(prob, x, y, p_r, stats)
        if early is not None:
            return early
        search.rebind(prob, p_r, q_r, stats)
        if not search.roots:
            return self._nopath(prob, x, y, p_r, stats, _REASON_END_BLOCKED)
        if stats.kept:
            budget = min(budget, self.cfg.update_improve_ms / 1000.0)
        return self._finish(search, search.search(stats, budget), prob, x, y, p_r, stats, reused=True)

    def corridor_cut(self, robot_pose: ArrayLike, costmap: Costmap, *, ahead_m: float) -> NoPath | None:
        """The planner's own blocking rule over ``[robot, robot + ahead_m]`` without a search.

        Returns the ``NoPath`` (with its blocking cells and regions) that :meth:`plan` would
        return if the window ended ``ahead_m`` ahead and lethal cells cut the corridor there,
        else None. The navigator asks about such regions before the robot reaches them.
        """
        stats = CallStats(t0=time.perf_counter())
        x, y, p_r, q_r = self._locate(robot_pose, costmap)
        p_end = min(p_r + float(ahead_m), self.path.length)
        if p_end - p_r < 2 * self.cfg.edge_step:
            return None
        prob = self._problem(costmap, x, y, p_r, q_r, p_end)
        return self._early_nopath(prob, x, y, p_r, stats)

    # ------------------------------------------------------------------ helpers
    def _budget(self, budget_ms: float | None) -> float:
        b = self.cfg.budget_ms if budget_ms is None else budget_ms
        if not (isinstance(b, int | float) and math.isfinite(b) and b > 0):
            raise PlanningError(
                f"budget_ms must be a positive finite number of milliseconds, got {budget_ms!r}"
            )
        return float(b) / 1000.0

    def _locate(self, robot_pose: ArrayLike, costmap: Costmap) -> tuple[float, float, float, float]:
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
        if p > self.path.length + _PATH_END_SLACK or p < -_PATH_END_SLACK:
            raise PlanningError(
                f"robot at ({x:.2f}, {y:.2f}) projects to p = {p:.2f} m, "
                f"outside the taught path [0, {self.path.length:.2f}]"
            )
        self.last_p = p
        return x, y, p, q

    def _problem(
        self, costmap: Costmap, x: float, y: float, p_r: float, q_r: float, p_end: float
    ) -> fld.Problem:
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
        p_lo = p_r - cfg.back_margin
        raster = fld.rasterise(
            self.path,
            f,
            p_lo=p_lo,
            p_hi=p_end,
            q_max=cfg.q_max,
            # Half a cell at most, so every cell the corridor crosses holds a raster node.
            step=min(cfg.raster_step, 0.5 * costmap.resolution),
            start_pq=(p_r, q_r),
            alpha=cfg.alpha,
            beta=cfg.beta,
            robot_xy=(x, y),
        )
        return fld.Problem(field=f, raster=raster, p_lo=p_lo, p_hi=p_end)

    def _early_nopath(
        self, prob: fld.Problem, x: float, y: float, p_r: float, stats: CallStats
    ) -> NoPath | None:
        """NoPath decided before any search: robot in a lethal cell or enclosed, or the corridor cut."""
        f = prob.field
        if f.raw_at(np.array([[x, y]]))[0]:
            mask = self._start_component(prob, x, y, p_r)
            return self._make_nopath(mask, prob, x, y, stats, "the robot is inside a lethal cell")
        if f.blocked_at(np.array([[x, y]]))[0]:
            return self._nopath(prob, x, y, p_r, stats, _REASON_ENCLOSED)
        if not prob.raster.reachable[-1].any():
            where = ""
            i, j = f.costmap.world_to_cell(self.path.to_xy(prob.p_hi, 0.0))
            if not f.costmap.in_bounds(i, j)[0]:
                where = " (the window end lies outside the costmap, which counts as unknown)"
            return self._nopath(prob, x, y, p_r, stats, "lethal cells cut the corridor" + where)
        return None

    def _start_component(self, prob: fld.Problem, x: float, y: float, p_r: float) -> NDArray[np.bool_]:
        """The lethal component under the robot, restricted to the corridor window."""
        from scipy import ndimage

        f = prob.field
        lab, _ = ndimage.label(f.raw, structure=np.ones((3, 3), bool))
        i, j = f.costmap.world_to_cell(np.array([[x, y]]))
        ii, jj = np.nonzero(lab == lab[i[0], j[0]])
        pq = self.path.to_pq(
            f.costmap.cell_to_world(ii, jj), p_hint=p_r, window=self.cfg.window_length + _PROJECTION_SLACK
        )
        keep = (pq[:, 0] >= prob.p_lo) & (pq[:, 0] <= prob.p_hi) & (np.abs(pq[:, 1]) <= self.cfg.q_max + 1e-6)
        mask = np.zeros(f.raw.shape, bool)
        mask[ii[keep], jj[keep]] = True
        return mask

    def _nopath(
        self, prob: fld.Problem, x: float, y: float, p_r: float, stats: CallStats, reason: str
    ) -> NoPath:
        mask = blocking.blocking_cells(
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
        self, mask: NDArray[np.bool_], prob: fld.Problem, x: float, y: float, stats: CallStats, reason: str
    ) -> NoPath:
        cells = np.argwhere(mask).astype(np.int64)
        regions = (
            blocking.regions_from_cells(mask, prob.field.costmap, (x, y), blocked=prob.field.blocked)
            if len(cells)
            else []
        )
        return NoPath(
            blocking_mask=mask,
            blocking_cells=cells,
            regions=regions,
            elapsed_ms=stats.elapsed_ms(),
            reason=reason,
            iterations=stats.iterations,
            edge_evaluations=stats.evals,
        )

    def _trivial(
        self, x: float, y: float, p_r: float, q_r: float, costmap: Costmap, stats: CallStats
    ) -> Plan:
        """The robot is at the end of the taught path: the plan is the robot's own position."""
        return assemble_plan(
            self.path, np.array([[p_r, q_r]]), np.array([[x, y]]), cost=0.0, stats=stats,
            source=PlanSource.BITSTAR,
        )  # fmt: skip

    def _finish(
        self,
        search: BitStar,
        found: bool,
        prob: fld.Problem,
        x: float,
        y: float,
        p_r: float,
        stats: CallStats,
        *,
        reused: bool,
    ) -> Plan | NoPath:
        vertices = len(search.tree.vertices())
        nodes = search.solution_pq() if found else np.zeros((0, 2))
        if len(nodes):
            # A kept tree can report a solution whose chain a rebind broke (no nodes): that is
            # no solution, and the fallbacks below decide, never an empty plan to track.
            pq, xy = densify(self.path, prob.field.prm, nodes)
            return assemble_plan(
                self.path, pq, xy, cost=search.best_cost, stats=stats, source=PlanSource.BITSTAR,
                reused=reused, vertices=vertices,
            )  # fmt: skip
        robot_pq = search.robot_pq
        fallback = fallbacks.guide_plan(self.path, prob, robot_pq, stats)
        if fallback is None:
            fallback = fallbacks.grid_plan(self.path, prob, robot_pq, beta=self.cfg.beta, stats=stats)
        if fallback is not None:
            return dataclasses.replace(fallback, vertices=vertices)
        return self._nopath(prob, x, y, p_r, stats, "no collision-free path found within the time budget")
