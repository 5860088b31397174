"""BIT* search in (p, q) over a :class:`~pivot_nav.planning.tree.NodeTree`.

The tree grows from the window end (roots, cost 0) toward the robot's node. One search:
batches of informed samples; a vertex queue and an edge queue ordered by estimated total
cost; lazy exact edge checks (:func:`~pivot_nav.planning._kernels.edge_cost`); rewiring;
pruning by the best cost. Replanning (:meth:`BitStar.rebind`) re-checks every tree edge on
the new costmap in one vectorised pass and moves the robot's node.

Heuristics are Euclidean distances between x,y images plus a lateral bound: admissible because
the integrand ``1 + alpha q^2 + beta c`` is >= 1 and an edge's image is never shorter than its
chord; the raster Dijkstra cost (``order_to_robot``) only orders the queues.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.planner import PlannerConfig
from pivot_nav.planning import field as fld
from pivot_nav.planning import sampling
from pivot_nav.planning.path import TaughtPath
from pivot_nav.planning.results import CallStats
from pivot_nav.planning.tree import DEAD, SAMPLE, VERTEX, NodeTree

__all__ = ["BitStar"]

_INF = math.inf
#: Vertices tried, best estimate first, when joining the moved robot to the kept tree.
_REJOIN_CANDIDATES = 32
#: Edges popped per call of the search kernel between two looks at the clock (~0.1-0.5 ms).
_CHUNK_EDGES = 512


class BitStar:
    """One BIT* search state: the problem, the tree, the queues and the best cost.

    Args:
        cfg: planner settings.
        path: the taught path.
        problem: grid, corridor raster and window of this call.
        p_r, q_r: the robot in (p, q).
        p_end: the window end (p).
        rng: random generator of the samples.
    """

    def __init__(
        self,
        cfg: PlannerConfig,
        path: TaughtPath,
        problem: fld.Problem,
        p_r: float,
        q_r: float,
        p_end: float,
        rng: np.random.Generator,
    ) -> None:
        self.cfg = cfg
        self.path = path
        self.rng = rng
        self.prob = problem
        self.p_end = p_end
        self.p_rooted = p_r
        self.tree = NodeTree()
        self.best_cost = _INF
        self.first_batch = True
        self.stalled = False
        self.stall_credit = 0
        # The queues of a batch (start_batch, search_edges): the vertex heap; the edge heap with
        # one entry per expansion, its best edge not yet taken, over the sorted edge lists of the
        # expansions (merged so, the edges pop in the order of one heap of every (key, v, x),
        # with far fewer pushes); the heaps' sizes.
        self._vk = np.zeros(1)
        self._vi = np.zeros((1, 1), np.int64)
        self._ek = np.zeros(1)
        self._ei = np.zeros((1, 4), np.int64)
        self._pool_k = np.zeros(1)
        self._pool_x = np.zeros(1, np.int64)
        self._lists = np.zeros((1, 2), np.int64)
        self._sizes = np.zeros(4, np.int64)
        self.batch_started = False
        self.radius = cfg.connection_radius
        self.neighbours = np.zeros(0, np.int64)
        self.neighbour_start = np.zeros(1, np.int64)
        self.root_xy = np.zeros((0, 2))
        self.root_q = np.zeros(0)
        self._make_roots()
        self.tree.robot = int(self._add(np.array([[p_r, q_r]]), SAMPLE)[0])
        self._refresh_heuristics()

    @property
    def roots(self) -> list[int]:
        """Ids of the window-end vertices."""
        return self.tree.roots

    @property
    def robot_pq(self) -> NDArray[np.float64]:
        """The robot's node in (p, q)."""
        return np.asarray(self.tree.pq[self.tree.robot])

    # ------------------------------------------------------------------ nodes and heuristics
    def _add(self, pq: NDArray[np.float64], state: int) -> NDArray[np.int64]:
        from pivot_nav.planning._kernels import map_pq

        t = self.tree
        pq = np.ascontiguousarray(pq)
        xy = np.ascontiguousarray(map_pq(self.path.array, pq)[:, :2])
        idx = t.add(pq, xy, state)
        if t.roots:
            from_root, to_robot = self._bounds(xy, pq[:, 1])
            t.lb_from_root[idx] = from_root
            if t.robot >= 0:
                t.lb_to_robot[idx] = to_robot
                t.order_to_robot[idx] = self._order_to_robot(pq, to_robot)
        return idx

    def _bounds(
        self, xy: NDArray[np.float64], q: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Admissible (cost from the nearest root, cost to the robot) of points (see the module doc)."""
        from pivot_nav.planning._search_kernels import node_bounds

        t = self.tree
        r = t.robot
        rx, ry, rq = (float(t.xy[r, 0]), float(t.xy[r, 1]), float(t.pq[r, 1])) if r >= 0 else (0.0, 0.0, 0.0)
        return node_bounds(
            np.ascontiguousarray(xy), np.ascontiguousarray(q), self.root_xy, self.root_q,
            rx, ry, rq, self.cfg.alpha, len(self.root_q) > 0,
        )  # fmt: skip

    def _order_to_robot(self, pq: NDArray[np.float64], lb: NDArray[np.float64]) -> NDArray[np.float64]:
        """Raster Dijkstra cost to the robot (best of the 4 surrounding nodes), never below ``lb``."""
        from pivot_nav.planning._search_kernels import order_estimate

        r = self.prob.raster
        return np.asarray(
            order_estimate(
                np.ascontiguousarray(pq), np.ascontiguousarray(lb), float(r.pp[0]), float(r.pp[1] - r.pp[0]),
                float(r.qq[0]), float(r.qq[1] - r.qq[0]), r.dist,
            )
        )  # fmt: skip

    def _refresh_heuristics(self) -> None:
        t = self.tree
        n = t.n
        from_root, to_robot = self._bounds(t.xy[:n], t.pq[:n, 1])
        t.lb_to_robot[:n] = to_robot
        t.order_to_robot[:n] = self._order_to_robot(t.pq[:n], to_robot)
        t.order_to_robot[t.robot] = 0.0
        if t.roots:
            t.lb_from_root[:n] = from_root
            t.lb_from_root[t.roots] = 0.0

    def _make_roots(self) -> None:
        pq = sampling.root_points(self.cfg, self.path, self.prob, self.p_end)
        if len(pq) == 0:
            return
        t = self.tree
        idx = self._add(pq, VERTEX)
        t.roots = [int(i) for i in idx]
        self.root_xy = t.xy[idx].copy()
        self.root_q = t.pq[idx, 1].copy()
        t.cost_from_root[idx] = 0.0
        t.lb_from_root[idx] = 0.0
        t.parent_edge_cost[idx] = 0.0
        t.rewired[idx] = True

    def add_seeds(self) -> None:
        """Seed samples along the taught path and the raster guide path (:func:`sampling.seed_points`)."""
        pq = sampling.seed_points(
            self.cfg, self.path, self.prob, p_robot=float(self.robot_pq[0]), p_end=self.p_end,
            q_root=float(self.tree.pq[self.roots[0], 1]),
        )  # fmt: skip
        if len(pq):
            self._add(pq, SAMPLE)

    def _sample(self, m: int) -> None:
        """m free samples, uniform in the window, restricted to the informed set once solved."""
        p_lo = max(self.prob.p_lo, float(self.robot_pq[0]) - self.cfg.back_margin)

        def bound(xy: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
            from_root, to_robot = self._bounds(xy, q)
            return np.asarray(from_root + to_robot)

        pq = sampling.draw_samples(
            self.cfg, self.path, self.prob, self.rng, m, p_lo=p_lo, p_hi=self.p_end,
            lower_bound=bound, best_cost=self.best_cost,
        )  # fmt: skip
        if len(pq):
            self._add(pq, SAMPLE)

    def prune(self) -> None:
        """Drop samples that cannot improve the solution and vertices behind the robot."""
        self.tree.prune(self.best_cost, float(self.robot_pq[0]) - self.cfg.back_margin)

    # ------------------------------------------------------------------ BIT*
    def _radius(self) -> float:
        cfg = self.cfg
        n = max(int(self.tree.alive().sum()), 2)
        n0 = max(cfg.initial_samples, 2)
        r = cfg.connection_radius * math.sqrt((math.log(n) / n) / (math.log(n0) / n0))
        return float(min(cfg.connection_radius, max(cfg.min_connection_radius, r)))

    def start_batch(self, stats: CallStats, *, sample: bool) -> None:
        """New samples (with ``sample``), fresh neighbour lists, the vertex queue refilled."""
        from pivot_nav.planning._grid_kernels import neighbour_csr

        stats.batches += 1
        self.batch_started = True
        t = self.tree
        if sample:
            self.prune()
            n_alive = int(t.alive().sum())
            m = self.cfg.initial_samples if self.first_batch else self.cfg.batch_size
            m = min(m, max(0, self.cfg.max_nodes - n_alive))
            if m:
                self._sample(m)
            self.first_batch = False
        n = t.n
        alive = np.nonzero(t.alive())[0]
        self.radius = self._radius()
        # Neighbour lists of every node for this batch, as CSR (one bucket-grid pass).
        self.neighbour_start, self.neighbours = neighbour_csr(t.pq, alive, n, self.radius)
        verts = t.vertices()
        ok = t.cost_from_root[verts] + t.lb_to_robot[verts] < self.best_cost
        verts = verts[ok]
        keys = t.cost_from_root[verts] + t.order_to_robot[verts]
        # The queues of this batch (see search_edges). Each vertex is expanded at most once in a
        # batch (nodes join the tree but never leave it until the next batch), so n entries per
        # heap and the neighbour lists' total for the edge pool always suffice.
        order = np.lexsort((verts, keys))  # sorted by (key, id): already a heap
        self._vk = np.empty(n + 1)
        self._vi = np.empty((n + 1, 1), np.int64)
        self._vk[: len(order)] = keys[order]
        self._vi[: len(order), 0] = verts[order]
        self._ek = np.empty(n + 1)
        self._ei = np.empty((n + 1, 4), np.int64)
        self._pool_k = np.empty(len(self.neighbours) + 1)
        self._pool_x = np.empty(len(self.neighbours) + 1, np.int64)
        self._lists = np.empty((n + 1, 2), np.int64)
        self._sizes = np.array([len(order), 0, 0, 0], np.int64)

    def queues_empty(self) -> bool:
        """Both queues of the batch are empty."""
        return bool(self._sizes[0] == 0 and self._sizes[1] == 0)

    def search(self, stats: CallStats, budget_s: float) -> bool:
        """Run BIT* until the budget ends or the cost stalls; True when a solution exists.

        The cost stalls after ``stall_batches`` batches that improved it by less than
        ``stall_tolerance``, or after ``stall_edges`` edges popped, across at least one new batch
        of samples, without such an improvement.

        The batch loop (samples, stall test, budget) runs here; the queues run in
        :func:`~pivot_nav.planning._search_kernels.search_edges`, ``_CHUNK_EDGES`` edges per call
        between two looks at the clock. With ``budget_edges_per_ms`` the budget is work, not
        time: ``budget_s * 1000 * budget_edges_per_ms`` edges, each new batch counting as
        ``batch_size`` of them.
        """
        from pivot_nav.planning._search_kernels import search_edges

        cfg = self.cfg
        t = self.tree
        deadline = stats.t0 + budget_s
        rate = cfg.budget_edges_per_ms
        work_left = budget_s * 1000.0 * rate if rate is not None else math.inf
        if not self.batch_started:
            self.start_batch(stats, sample=True)
        path_arr = self.path.array
        f = self.prob.field
        blocked, cost, prm = f.blocked, f.cost, f.prm
        stall = self.stall_credit
        self.stall_credit = 0
        self.stalled = False
        batch_start_cost = self.best_cost
        clock = time.perf_counter
        best = np.array([self.best_cost])
        # Edges popped (and batches begun) since the best cost last fell by more than stall_tolerance.
        mark_cost, since_mark, batches_since = self.best_cost, 0, 0
        while True:
            spent = work_left <= 0.0 if rate is not None else clock() > deadline
            if spent:
                break
            if self.queues_empty():
                if math.isfinite(self.best_cost) and math.isfinite(batch_start_cost):
                    gain = (batch_start_cost - self.best_cost) / batch_start_cost
                    stall = stall + 1 if gain < cfg.stall_tolerance else 0
                    if cfg.stall_batches and stall >= cfg.stall_batches:
                        self.stalled = True
                        break
                batch_start_cost = self.best_cost
                batches_since += 1
                self.start_batch(stats, sample=True)
                work_left -= cfg.batch_size
                if self._sizes[0] == 0:
                    if math.isfinite(self.best_cost):
                        continue
                    break
            best[0] = self.best_cost
            chunk = _CHUNK_EDGES if rate is None else max(1, min(_CHUNK_EDGES, math.ceil(work_left)))
            pops, evals, first = search_edges(
                chunk, path_arr, blocked, cost, prm, t.n, t.state, t.xy, t.pq,
                t.cost_from_root, t.lb_from_root, t.lb_to_robot, t.order_to_robot, t.parent,
                t.parent_edge_cost, t.rewired, self.neighbour_start, self.neighbours,
                self._vk, self._vi, self._ek, self._ei, self._pool_k, self._pool_x, self._lists,
                self._sizes, best, t.robot, cfg.alpha,
            )  # fmt: skip
            t.invalidate_children()
            work_left -= max(int(pops), 1)
            stats.iterations += int(pops)
            if first >= 0 and not math.isfinite(stats.first_ms):
                stats.first_ms = stats.elapsed_ms()
                stats.first_evals = stats.evals + int(first)
            stats.evals += int(evals)
            self.best_cost = float(best[0])
            if math.isfinite(self.best_cost) and cfg.stall_edges:
                if not math.isfinite(mark_cost) or self.best_cost < mark_cost * (1.0 - cfg.stall_tolerance):
                    mark_cost, since_mark, batches_since = self.best_cost, 0, 0
                else:
                    since_mark += int(pops)
                    # New samples must have had their chance: at least one batch begun since.
                    if since_mark >= cfg.stall_edges and batches_since > 0:
                        self.stalled = True
                        break
        return bool(math.isfinite(self.best_cost))

    def _connect(self, v: int, x: int, c: float) -> None:
        self.tree.connect(v, x, c)  # the next batch's vertex queue takes x in

    def solution_pq(self) -> NDArray[np.float64]:
        """(M, 2) nodes of the best solution, robot first (empty when there is none)."""
        nodes = self.tree.solution_nodes()
        return np.asarray(self.tree.pq[nodes], dtype=np.float64).reshape(-1, 2)

    # ------------------------------------------------------------------ replanning
    def rebind(self, problem: fld.Problem, p_r: float, q_r: float, stats: CallStats) -> None:
        """Move to a new costmap and robot position, keeping what is still valid."""
        from pivot_nav.planning._kernels import edge_costs

        t = self.tree
        self.prob = problem
        old_robot = t.robot
        old_path = t.solution_nodes()
        old_cost = float(self.best_cost)
        f = problem.field
        n = t.n
        verts = np.nonzero((t.state[:n] == VERTEX) & (t.parent[:n] >= 0))[0]
        bad = np.zeros(n, bool)
        # Roots blocked on the new map are dropped with their subtrees.
        root_arr = np.asarray(t.roots, dtype=np.int64)
        blocked_roots = f.blocked_at(t.xy[root_arr])
        bad[root_arr[blocked_roots]] = True
        changed = False
        if len(verts):
            pa = t.parent[verts]
            edges = np.ascontiguousarray(np.concatenate([t.pq[pa], t.pq[verts]], axis=1))
            new = edge_costs(self.path.array, f.blocked, f.cost, f.prm, edges)
            stats.rechecked += len(verts)
            inval = ~np.isfinite(new)
            bad[verts[inval]] = True
            old_ec = t.parent_edge_cost[verts]
            moved = np.isfinite(new) & (np.abs(new - old_ec) > 1e-9 * np.maximum(1.0, old_ec))
            changed = bool(moved.any() or inval.any())
            t.parent_edge_cost[verts[~inval]] = new[~inval]
        # The old robot node (and anything hanging from it) leaves the tree.
        bad[old_robot] = t.state[old_robot] == VERTEX
        t.detach(bad)
        t.state[old_robot] = DEAD
        if blocked_roots.any():
            t.state[root_arr[blocked_roots]] = DEAD
            t.roots = [int(r) for r, b in zip(root_arr, blocked_roots, strict=True) if not b]
            if t.roots:
                self.root_xy = t.xy[t.roots].copy()
                self.root_q = t.pq[t.roots, 1].copy()
        t.recompute_costs()
        if changed:
            # Costs moved: every vertex may now have a better parent nearby.
            t.rewired[: t.n] = False
        # Samples that fell into blocked cells are dropped.
        samp = np.nonzero(t.state[: t.n] == SAMPLE)[0]
        if len(samp):
            t.state[samp[f.blocked_at(t.xy[samp])]] = DEAD
        t.robot = int(self._add(np.array([[p_r, q_r]]), SAMPLE)[0])
        self._refresh_heuristics()
        self.best_cost = _INF
        self._rejoin_robot(stats)
        path_broken = any(t.state[v] != VERTEX for v in old_path if v != old_robot)
        stats.path_broken = path_broken
        stats.kept = bool(
            old_path
            and not path_broken
            and math.isfinite(self.best_cost)
            and self.best_cost <= old_cost * (1.0 + self.cfg.update_keep_tolerance)
        )
        # A tree that had converged on an unchanged map needs one confirming batch, not a full set.
        if self.stalled and not changed and not path_broken and self.cfg.stall_batches:
            self.stall_credit = self.cfg.stall_batches - 1
        if (path_broken or not old_path) and self.roots:  # no root left: the caller reports NoPath
            self.add_seeds()
        self.first_batch = False
        self.prune()
        self.start_batch(stats, sample=False)

    def _rejoin_robot(self, stats: CallStats) -> None:
        """Join the moved robot to the best nearby vertex (exact checks, best-first, bounded)."""
        from pivot_nav.planning._kernels import edge_cost

        t = self.tree
        r = t.robot
        verts = t.vertices()
        if len(verts) == 0:
            return
        d = np.hypot(t.xy[verts, 0] - t.xy[r, 0], t.xy[verts, 1] - t.xy[r, 1])
        near = d <= self._radius()
        verts, d = verts[near], d[near]
        g = t.cost_from_root
        order = np.argsort(g[verts] + d, kind="stable")
        f = self.prob.field
        best, best_v, best_c = _INF, -1, _INF
        for k in order[:_REJOIN_CANDIDATES]:
            v = int(verts[k])
            if g[v] + d[k] >= best:
                break
            c = edge_cost(self.path.array, f.blocked, f.cost, f.prm, *t.pq[v], *t.pq[r])
            stats.evals += 1
            if g[v] + c < best:
                best, best_v, best_c = g[v] + c, v, c
        if best_v >= 0:
            self._connect(best_v, r, best_c)
            self.best_cost = float(g[r])
            stats.first_ms = stats.elapsed_ms()
            stats.first_evals = stats.evals
