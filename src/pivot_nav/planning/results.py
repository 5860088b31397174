"""What the planner returns (``Plan``, ``NoPath``), where a plan came from, and how one is assembled.

Every plan, whatever found it, is turned into points by :func:`densify` (the chord vertices
the exact edge check integrated) and into a :class:`Plan` by :func:`assemble_plan`, so a
fallback plan and a BIT* plan differ only in ``source``.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import NDArray

from pivot_nav.planning.path import TaughtPath

__all__ = ["CallStats", "NoPath", "Plan", "PlanSource", "assemble_plan", "densify"]


class PlanSource(StrEnum):
    """What produced a plan."""

    #: The BIT* search (also the trivial plan of a robot already at the end of the path).
    BITSTAR = "bitstar"
    #: Fallback: the corridor raster's Dijkstra path, every edge checked exactly.
    GUIDE = "guide"
    #: Last fallback: cell centres of the robot's free grid component, shortcut, checked exactly.
    GRID = "grid"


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
        source: what found the plan: the BIT* search or one of the two fallbacks used when
            the search found nothing within its budget.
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
    source: PlanSource = PlanSource.BITSTAR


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
class CallStats:
    """Counters of one ``plan``/``update`` call (turned into the ``Plan``/``NoPath`` fields).

    Attributes:
        t0: ``time.perf_counter()`` at the call's start.
        evals: exact edge-cost integrations.
        iterations: edges taken from the edge queue.
        batches: sample batches started.
        first_ms: time to the first solution (inf until there is one).
        first_evals: ``evals`` when the first solution was found.
        rechecked: tree edges re-integrated by ``update``.
        kept: ``update`` kept the previous solution (see :class:`Plan`).
        path_broken: ``update`` found an edge of the previous solution invalid.
    """

    t0: float
    evals: int = 0
    iterations: int = 0
    batches: int = 0
    first_ms: float = math.inf
    first_evals: int = 0
    rechecked: int = 0
    kept: bool = False
    path_broken: bool = False

    def elapsed_ms(self) -> float:
        """Milliseconds since the call started."""
        return 1000.0 * (time.perf_counter() - self.t0)

    def mark_first(self) -> None:
        """Record the first solution's time and work (once per call)."""
        if not math.isfinite(self.first_ms):
            self.first_ms = self.elapsed_ms()
            self.first_evals = self.evals


def densify(
    path: TaughtPath, prm: NDArray[np.float64], nodes_pq: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The chord vertices of the (p,q)-straight edges through ``nodes_pq`` (M, 2), exactly as
    the edge check integrated them: returns ``(pq, xy)``, both (N, 2), the shared vertex of two
    edges once. A single node gives itself."""
    from pivot_nav.planning._kernels import map_pq, sample_edge

    nodes = np.asarray(nodes_pq, dtype=np.float64).reshape(-1, 2)
    if len(nodes) < 2:
        xy = map_pq(path.array, np.ascontiguousarray(nodes))[:, :2]
        return nodes.copy(), np.ascontiguousarray(xy)
    rows: list[NDArray[np.float64]] = []
    for a, b in itertools.pairwise(nodes):
        s = sample_edge(path.array, prm, a[0], a[1], b[0], b[1])
        rows.append(s if not rows else s[1:])
    arr = np.concatenate(rows)
    return np.ascontiguousarray(arr[:, :2]), np.ascontiguousarray(arr[:, 2:])


def assemble_plan(
    path: TaughtPath,
    pq: NDArray[np.float64],
    xy: NDArray[np.float64],
    *,
    cost: float,
    stats: CallStats,
    source: PlanSource,
    reused: bool = False,
    vertices: int = 0,
) -> Plan:
    """A :class:`Plan` from densified points, with headings, length and the call's counters."""
    d = np.diff(xy, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    if len(d):
        yaw = np.arctan2(d[:, 1], d[:, 0])
        yaw = np.concatenate([yaw, yaw[-1:]])
    else:
        yaw = np.atleast_1d(path.heading(pq[:1, 0]))
    ms = stats.elapsed_ms()
    found = math.isfinite(stats.first_ms)
    return Plan(
        xy=xy,
        yaw=np.asarray(yaw, dtype=np.float64),
        pq=pq,
        cost=float(cost),
        length=float(seg.sum()),
        first_solution_ms=stats.first_ms if found else ms,
        elapsed_ms=ms,
        iterations=stats.iterations,
        edge_evaluations=stats.evals,
        first_solution_evaluations=stats.first_evals if found else stats.evals,
        batches=stats.batches,
        vertices=vertices,
        reused=reused,
        rechecked_edges=stats.rechecked,
        kept=stats.kept,
        source=source,
    )
