"""Where BIT*'s nodes come from: the window-end roots, the seeds and the random batches.

Pure functions of the problem: each returns (K, 2) points in (p, q) that lie on free cells of
the planning grid; :class:`~pivot_nav.planning.bitstar.BitStar` adds them to its tree.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.planner import PlannerConfig
from pivot_nav.planning import field as fld
from pivot_nav.planning.path import TaughtPath

__all__ = ["draw_samples", "root_points", "seed_points"]

#: Rejection-sampling rounds per batch: the free (and, once solved, informed) part of the window
#: is rarely below a tenth of it, so 12 rounds fill a batch; a batch may come up short.
_SAMPLE_ROUNDS = 12
#: Candidates drawn per missing sample: 2x before a solution (free space only), 4x after it
#: (the informed set is smaller); at least _MIN_DRAW per round.
_OVERSAMPLE, _OVERSAMPLE_INFORMED, _MIN_DRAW = 2, 4, 16
#: q spacing of the candidate roots of a point window end (``end_segment=False``), m.
_POINT_END_STEP = 0.05


def root_points(
    cfg: PlannerConfig, path: TaughtPath, problem: fld.Problem, p_end: float
) -> NDArray[np.float64]:
    """The window end's free points reachable from the robot: the segment p = p_end sampled every
    ``end_spacing``, or (``end_segment=False``) the one free point nearest to q = 0."""
    q_max = cfg.q_max
    if cfg.end_segment:
        k = max(1, round(2 * q_max / cfg.end_spacing))
        qs = np.linspace(-q_max, q_max, k + 1)
    else:
        fine = np.linspace(-q_max, q_max, 2 * int(np.ceil(q_max / _POINT_END_STEP)) + 1)
        qs = fine[np.argsort(np.abs(fine), kind="stable")]
    pq = np.stack([np.full(len(qs), p_end), qs], axis=1)
    free = ~problem.field.blocked_at(path.to_xy(pq[:, 0], pq[:, 1]))
    # A root must also be reachable in the raster (same side of every wall as the robot).
    rq = problem.raster.qq
    nearest = np.clip(np.rint((qs - rq[0]) / (rq[1] - rq[0])).astype(int), 0, len(rq) - 1)
    ok = free & problem.raster.reachable[-1][nearest]
    if not cfg.end_segment:
        first = np.nonzero(ok)[0][:1]
        ok = np.zeros(len(qs), bool)
        ok[first] = True
    return np.asarray(pq[ok])


def seed_points(
    cfg: PlannerConfig,
    path: TaughtPath,
    problem: fld.Problem,
    *,
    p_robot: float,
    p_end: float,
    q_root: float,
) -> NDArray[np.float64]:
    """Free q = 0 points every ``seed_spacing`` along the taught path and (``guide_seeds``) points
    every ``guide_seed_spacing`` along the raster guide path; ``q_root`` is the first root's q
    (the guide ends there for a point window end)."""
    ps = np.arange(p_end - cfg.seed_spacing, p_robot + 1e-9, -cfg.seed_spacing)
    parts = [np.stack([ps, np.zeros_like(ps)], axis=1)]
    if cfg.guide_seeds:
        parts.append(_guide_points(cfg, problem.raster, q_root))
    pq = np.concatenate(parts)
    if len(pq) == 0:
        return pq
    keep = ~problem.field.blocked_at(path.to_xy(pq[:, 0], pq[:, 1]))
    return np.asarray(pq[keep])


def _guide_points(cfg: PlannerConfig, r: fld.Raster, q_root: float) -> NDArray[np.float64]:
    last = r.dist[-1]
    if not np.isfinite(last).any():
        return np.zeros((0, 2))
    end = (len(r.pp) - 1, int(np.argmin(last)))
    if not cfg.end_segment:
        b = int(np.clip(round((q_root - r.qq[0]) / (r.qq[1] - r.qq[0])), 0, len(r.qq) - 1))
        if np.isfinite(last[b]):
            end = (len(r.pp) - 1, b)
    nodes = fld.guide_nodes(r, end)
    stride = max(1, round(cfg.guide_seed_spacing / (r.pp[1] - r.pp[0])))
    nodes = nodes[::stride]
    return np.stack([r.pp[nodes[:, 0]], r.qq[nodes[:, 1]]], axis=1)


def draw_samples(
    cfg: PlannerConfig,
    path: TaughtPath,
    problem: fld.Problem,
    rng: np.random.Generator,
    m: int,
    *,
    p_lo: float,
    p_hi: float,
    lower_bound: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]] | None = None,
    best_cost: float = math.inf,
) -> NDArray[np.float64]:
    """Up to ``m`` free points uniform in ``[p_lo, p_hi] x [-q_max, q_max]``; with a finite
    ``best_cost`` only those whose ``lower_bound(xy, q)`` (root-to-robot estimate through the
    point) beats it (the informed set)."""
    from pivot_nav.planning._kernels import map_pq

    solved = lower_bound is not None and math.isfinite(best_cost)
    got: list[NDArray[np.float64]] = []
    have = 0
    for _ in range(_SAMPLE_ROUNDS):
        k = max((_OVERSAMPLE_INFORMED if solved else _OVERSAMPLE) * (m - have), _MIN_DRAW)
        pq = np.stack([rng.uniform(p_lo, p_hi, k), rng.uniform(-cfg.q_max, cfg.q_max, k)], axis=1)
        xy = map_pq(path.array, pq)[:, :2]
        ok = ~problem.field.blocked_at(xy)
        if solved and lower_bound is not None:
            ok &= lower_bound(xy, pq[:, 1]) < best_cost
        pq = pq[ok][: m - have]
        got.append(pq)
        have += len(pq)
        if have >= m:
            break
    return np.concatenate(got) if got else np.zeros((0, 2))
