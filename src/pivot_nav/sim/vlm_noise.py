"""The simulated VLM's score noise for a given R^2, measured as the paper measured it.

The paper's R^2 (0.74, 0.67, 0.57) are those of GPT-5's window predictions against the
robot's measurements over its drives. A simulated VLM reproduces them when *its* window
predictions over a drive of the simulated route have that R^2 against the noise-free scores
(the simulator's measurements follow those scores with R^2 about 0.98-0.99, so the scores
stand in for them). This depends on how the route's windows spread over the terrain, and on
what else the error model does (confusions, clipping to [0, 1]), so the noise is solved for
numerically here instead of taken from a formula:

1. :func:`route_parts` asks the simulated VLM about every distance window along the taught
   path of each world (the teach drive's windows, stoppers removed), each from the returns of
   the scan taken ``calibration.lookahead_m`` before it, and keeps the noise-free
   scores, the scores the noise is added to and the unit noise of each answer
   (:func:`~pivot_nav.sim.vlm.evidence_scores` ``parts``);
2. :func:`route_r2` gives the R^2 of the answers a noise sigma would give;
3. :func:`noise_for_r2` bisects sigma per score until that R^2 is the target.

``pivot vlm-noise`` runs this; the default ``sim.vlm.noise`` comes from it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config import PivotConfig
from pivot_nav.grounding.correlation import MODALITIES, pearson
from pivot_nav.grounding.errors import CalibrationError
from pivot_nav.sim.scenario import Scenario
from pivot_nav.sim.teach import window_answers

__all__ = ["RouteParts", "noise_for_r2", "route_parts", "route_predictions", "route_r2"]

#: Spacing of the points the taught path is resampled to before it is cut into windows (m).
_PATH_STEP_M = 0.1


@dataclass(frozen=True)
class RouteParts:
    """The simulated VLM's answers about the windows of some drives, taken apart (n, 3 each).

    Attributes:
        truth: noise-free (power, vibration, slip) of each window.
        base: the scores the noise is added to (another material's where confused).
        z: the unit score noise of each answer (the world's error field at the window).
        skipped: windows answered as a stopper, or no-go for want of returns in the scan before
            them (not part of the R^2: the answer is not about the terrain's scores).
    """

    truth: NDArray[np.float64]
    base: NDArray[np.float64]
    z: NDArray[np.float64]
    skipped: int = 0

    @property
    def windows(self) -> int:
        """Number of windows."""
        return int(self.truth.shape[0])

    @staticmethod
    def concat(parts: Sequence[RouteParts]) -> RouteParts:
        """The windows of several drives pooled."""
        if not parts:
            raise ValueError("RouteParts.concat needs at least one drive")
        return RouteParts(
            truth=np.concatenate([p.truth for p in parts]),
            base=np.concatenate([p.base for p in parts]),
            z=np.concatenate([p.z for p in parts]),
            skipped=sum(p.skipped for p in parts),
        )


def _resampled(path: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.arange(0.0, float(s[-1]), _PATH_STEP_M)
    pts = np.stack([np.interp(d, s, path[:, 0]), np.interp(d, s, path[:, 1])], axis=1)
    return pts, d


def route_parts(scenario: Scenario, cfg: PivotConfig, *, seed: int) -> RouteParts:
    """Ask the simulated VLM about every window along ``scenario``'s taught path (teach world).

    The windows and answers are the teach drive's (:func:`~pivot_nav.sim.teach.window_answers`,
    the path standing in for the driven trajectory), the error field the one trials and teach
    drives of world ``seed`` see.
    """
    traj, dist = _resampled(np.asarray(scenario.taught_path, dtype=np.float64))
    truth, base, z = [], [], []
    skipped = 0
    for _, _, parts in window_answers(scenario.teach_world(), traj, dist, cfg, seed=seed):
        if not parts:
            skipped += 1
            continue
        truth.append(parts["truth"])
        base.append(parts["base"])
        z.append(parts["z"])
    return RouteParts(
        truth=np.asarray(truth, dtype=np.float64).reshape(-1, 3),
        base=np.asarray(base, dtype=np.float64).reshape(-1, 3),
        z=np.asarray(z, dtype=np.float64).reshape(-1, 3),
        skipped=skipped,
    )


def route_predictions(
    parts: RouteParts,
    sigma: NDArray[np.float64] | Sequence[float],
    relative: Sequence[float] = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """The answers (n, 3) the simulated VLM gives with score noise ``sigma`` (3,)."""
    s = np.asarray(sigma, dtype=np.float64).reshape(1, 3)
    rel = np.asarray(relative, dtype=np.float64).reshape(1, 3)
    scale = s + rel * np.clip(parts.base, 0.0, 1.0)
    return np.asarray(np.clip(parts.base + scale * parts.z, 0.0, 1.0), dtype=np.float64)


def _r2(pred: NDArray[np.float64], truth: NDArray[np.float64]) -> NDArray[np.float64]:
    """R^2 per score as the grounding computes it (:func:`~pivot_nav.grounding.correlation.pearson`);
    0 where the answers or the scores are constant (no correlation to speak of)."""
    out = np.zeros(3)
    for k, name in enumerate(MODALITIES):
        try:
            out[k] = pearson(pred[:, k], truth[:, k], what=name).r2
        except CalibrationError:
            out[k] = 0.0
    return out


def route_r2(
    parts: RouteParts,
    sigma: NDArray[np.float64] | Sequence[float],
    relative: Sequence[float] = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """R^2 (3,) of the answers with noise ``sigma`` against the noise-free scores, per score."""
    return _r2(route_predictions(parts, sigma, relative), parts.truth)


def noise_for_r2(
    parts: RouteParts,
    r2: Sequence[float],
    *,
    relative: Sequence[float] = (0.0, 0.0, 0.0),
    tol: float = 1e-4,
    hi: float = 4.0,
) -> NDArray[np.float64]:
    """Score noise sigma (3,) whose answers have R^2 ``r2`` over ``parts``' windows.

    Bisection per score on [0, ``hi``] (R^2 falls as sigma grows). A score whose R^2 is below
    the target even without noise (the confusions alone) gets 0; one the target cannot be
    reached for within ``hi`` gets ``hi``.
    """
    if parts.windows < 3:
        raise ValueError(f"noise_for_r2 needs at least 3 windows, got {parts.windows}")
    target = np.asarray(r2, dtype=np.float64).reshape(3)
    if np.any((target <= 0) | (target > 1)):
        raise ValueError(f"R^2 targets must lie in (0, 1], got {tuple(target)}")
    out = np.zeros(3)
    for k in range(3):

        def at(sig: float, k: int = k) -> float:
            s = np.zeros(3)
            s[k] = sig
            return float(route_r2(parts, s, relative)[k])

        out[k] = _bisect(at, float(target[k]), 0.0, hi, tol)
    return out


def _bisect(f: Callable[[float], float], target: float, lo: float, hi: float, tol: float) -> float:
    if f(lo) <= target:
        return lo
    if f(hi) >= target:
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if f(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
