"""The BIT* tree: nodes (samples and vertices) in (p, q), their x,y images, costs and links.

Storage only, no search policy (that is :mod:`pivot_nav.planning.bitstar`). Nodes live in
parallel numpy arrays indexed by node id; ``state`` says whether a node is dead, a sample
(not yet connected) or a vertex of the tree. The tree is rooted at the window end (several
roots with cost 0 when the end is a segment) and grows toward the robot's node.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["DEAD", "SAMPLE", "VERTEX", "NodeTree"]

DEAD, SAMPLE, VERTEX = 0, 1, 2

#: Initial array capacity (nodes); arrays double when full, so this only saves early copies.
_INITIAL_CAPACITY = 1024
#: Compact the arrays once dead nodes are this large a fraction of them: fewer copies than
#: compacting on every prune, small enough that vectorised passes do not scan mostly dead nodes.
_COMPACT_DEAD_FRACTION = 0.4

_INF = math.inf

#: Per-node float arrays and their fill value (the names :meth:`NodeTree.compact` remaps).
_FLOAT_FIELDS = ("cost_from_root", "parent_edge_cost", "lb_from_root", "lb_to_robot", "order_to_robot")


class NodeTree:
    """Nodes and the tree over them.

    Attributes:
        n: nodes in use (ids ``0 .. n-1``; dead ones stay until :meth:`compact`).
        pq: (n, 2) curvilinear coordinates.
        xy: (n, 2) their images in the odometry frame.
        state: (n,) ``DEAD``, ``SAMPLE`` or ``VERTEX``.
        parent: (n,) parent vertex id, -1 for roots, samples and dead nodes.
        children: child ids of each node.
        cost_from_root: (n,) cost of the tree path from the window end (inf off the tree).
        parent_edge_cost: (n,) exact cost of the edge from the parent.
        lb_from_root: (n,) admissible lower bound of the cost from the nearest root.
        lb_to_robot: (n,) admissible lower bound of the cost to the robot's node.
        order_to_robot: (n,) ordering estimate of the cost to the robot (raster Dijkstra,
            never below ``lb_to_robot``); orders the queues, never prunes.
        rewired: (n,) the vertex's neighbours were already queued as rewiring candidates.
        roots: ids of the window-end vertices (cost 0).
        robot: id of the robot's node (the search's target).
    """

    def __init__(self) -> None:
        cap = _INITIAL_CAPACITY
        self.n = 0
        self.pq = np.zeros((cap, 2))
        self.xy = np.zeros((cap, 2))
        self.state = np.zeros(cap, np.int8)
        self.parent = np.full(cap, -1, np.int64)
        self.rewired = np.zeros(cap, bool)
        self.cost_from_root = np.full(cap, _INF)
        self.parent_edge_cost = np.full(cap, _INF)
        self.lb_from_root = np.full(cap, _INF)
        self.lb_to_robot = np.full(cap, _INF)
        self.order_to_robot = np.full(cap, _INF)
        self._children: list[list[int]] | None = []
        self.roots: list[int] = []
        self.robot = -1

    # ------------------------------------------------------------------ storage
    def _grow(self, extra: int) -> None:
        need = self.n + extra
        cap = len(self.state)
        if need <= cap:
            return
        new = max(need, 2 * cap)

        def ext(a: NDArray[Any], fill: Any) -> NDArray[Any]:
            return np.concatenate([a, np.full((new - cap, *a.shape[1:]), fill, dtype=a.dtype)])

        self.pq = ext(self.pq, 0.0)
        self.xy = ext(self.xy, 0.0)
        self.state = ext(self.state, DEAD)
        self.parent = ext(self.parent, -1)
        self.rewired = ext(self.rewired, False)
        for name in _FLOAT_FIELDS:
            setattr(self, name, ext(getattr(self, name), _INF))

    def add(self, pq: NDArray[np.float64], xy: NDArray[np.float64], state: int) -> NDArray[np.int64]:
        """Append nodes (off the tree, heuristics unset); returns their ids."""
        m = len(pq)
        self._grow(m)
        idx = np.arange(self.n, self.n + m)
        self.pq[idx] = pq
        self.xy[idx] = xy
        self.state[idx] = state
        self.cost_from_root[idx] = _INF
        self.parent[idx] = -1
        self.rewired[idx] = False
        if self._children is not None:
            self._children.extend([] for _ in range(m))
        self.n += m
        return idx

    def alive(self) -> NDArray[np.bool_]:
        """(n,) nodes that are not dead."""
        return np.asarray(self.state[: self.n] != DEAD)

    def vertices(self) -> NDArray[np.intp]:
        """Ids of the tree's vertices."""
        return np.nonzero(self.state[: self.n] == VERTEX)[0]

    def compact(self) -> None:
        """Drop dead nodes from the arrays when they are a large part of them (ids change)."""
        n = self.n
        alive = self.alive()
        if alive.sum() > (1.0 - _COMPACT_DEAD_FRACTION) * n:
            return
        keep = np.nonzero(alive)[0]
        remap = np.full(n, -1, np.int64)
        remap[keep] = np.arange(len(keep))
        for name in ("pq", "xy", "state", "rewired", *_FLOAT_FIELDS):
            setattr(self, name, getattr(self, name)[keep].copy())
        par = self.parent[keep]
        self.parent = np.where(par >= 0, remap[np.maximum(par, 0)], -1)
        self.n = len(keep)
        self.roots = [int(remap[r]) for r in self.roots]
        self.robot = int(remap[self.robot])
        self.rebuild_children()

    # ------------------------------------------------------------------ links
    @property
    def children(self) -> list[list[int]]:
        """Child ids of each node (rebuilt from ``parent`` after the search kernel linked nodes)."""
        children = self._children
        return self.rebuild_children() if children is None else children

    def invalidate_children(self) -> None:
        """``parent`` was changed outside this class (the search kernel): rebuild on next use."""
        self._children = None

    def rebuild_children(self) -> list[list[int]]:
        """Children lists from ``parent`` (returned and kept)."""
        children: list[list[int]] = [[] for _ in range(self.n)]
        n = self.n
        for v in np.nonzero((self.state[:n] == VERTEX) & (self.parent[:n] >= 0))[0].tolist():
            children[int(self.parent[v])].append(v)
        self._children = children
        return children

    def breadth_first(self) -> list[int]:
        """Vertices in breadth-first order from the roots."""
        out = list(self.roots)
        k = 0
        while k < len(out):
            out.extend(self.children[out[k]])
            k += 1
        return out

    def detach(self, bad: NDArray[np.bool_]) -> int:
        """Vertices in ``bad`` and all their descendants go back to samples; returns how many."""
        drop = np.zeros(self.n, bool)
        for v in self.breadth_first():
            pa = self.parent[v]
            if bad[v] or (pa >= 0 and drop[pa]):
                drop[v] = True
        idx = np.nonzero(drop)[0]
        if len(idx):
            self.state[idx] = SAMPLE
            self.cost_from_root[idx] = _INF
            self.parent_edge_cost[idx] = _INF
            self.parent[idx] = -1
            self.rewired[idx] = False
            self.rebuild_children()
        return len(idx)

    def recompute_costs(self) -> None:
        """``cost_from_root`` from the (re-checked) edge costs, roots first."""
        for v in self.breadth_first():
            pa = self.parent[v]
            if pa >= 0:
                self.cost_from_root[v] = self.cost_from_root[pa] + self.parent_edge_cost[v]

    def connect(self, v: int, x: int, c: float) -> bool:
        """Make vertex ``v`` the parent of ``x`` through an edge of cost ``c``.

        A vertex ``x`` is rewired (its descendants' costs follow); a sample becomes a vertex.
        Returns True when ``x`` is a new vertex.
        """
        cost = self.cost_from_root
        if self.state[x] == VERTEX:
            old = int(self.parent[x])
            if old >= 0:
                self.children[old].remove(x)
            self.parent[x] = v
            self.parent_edge_cost[x] = c
            self.children[v].append(x)
            stack = [x]
            while stack:
                u = stack.pop()
                cost[u] = cost[self.parent[u]] + self.parent_edge_cost[u]
                stack.extend(self.children[u])
            return False
        self.state[x] = VERTEX
        self.parent[x] = v
        self.parent_edge_cost[x] = c
        cost[x] = cost[v] + c
        self.children[v].append(x)
        self.rewired[x] = False
        return True

    def prune(self, best_cost: float, p_min: float) -> None:
        """Kill samples whose bound through them is not below ``best_cost`` and detach vertices
        whose cost plus bound exceeds it; also everything behind ``p_min`` (but the robot)."""
        n = self.n
        st = self.state[:n]
        behind = self.pq[:n, 0] < p_min - 1e-9
        behind[self.robot] = False
        solved = math.isfinite(best_cost)
        f_hat = self.lb_from_root[:n] + self.lb_to_robot[:n]
        if solved:
            st[(st == SAMPLE) & ((f_hat >= best_cost) | behind)] = DEAD
            g = self.cost_from_root[:n]
            bad = (st == VERTEX) & ((g + self.lb_to_robot[:n] > best_cost * (1 + 1e-9)) | behind)
        else:
            st[(st == SAMPLE) & behind] = DEAD
            bad = (st == VERTEX) & behind
        bad[self.roots] = False
        if bad.any():
            self.detach(bad)
            if solved:
                st[(st == SAMPLE) & (f_hat >= best_cost)] = DEAD
            st[(st == SAMPLE) & behind] = DEAD
        self.state[self.robot] = max(int(self.state[self.robot]), SAMPLE)
        self.compact()

    def solution_nodes(self) -> list[int]:
        """The robot's node and its ancestors up to a root (empty when the robot is off the tree)."""
        if self.robot < 0 or self.state[self.robot] != VERTEX:
            return []
        out = [self.robot]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return out
