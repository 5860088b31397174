"""The paper's route: building, grass, woods and parking lot, chained, on one rolling ground.

Each segment is laid out in its own frame from its own seeded generator (so a segment looks the
same whether it is built alone or inside the full route) and then chained: every segment starts
and ends heading along +x.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config import PivotConfig
from pivot_nav.sim.errors import ScenarioError
from pivot_nav.sim.kinds import Segment as RouteSegment
from pivot_nav.sim.materials import MaterialTable
from pivot_nav.sim.scenario import building, grass, parking, woods
from pivot_nav.sim.scenario.base import Content, Frame, Scenario, Segment, turtle
from pivot_nav.sim.world import WorldBuilder

__all__ = ["SEGMENTS", "make_route"]

_MODULES: dict[str, ModuleType] = {
    RouteSegment.BUILDING.value: building,
    RouteSegment.GRASS.value: grass,
    RouteSegment.WOODS.value: woods,
    RouteSegment.PARKING_LOT.value: parking,
}

SEGMENTS: dict[str, float] = {name: float(m.LENGTH) for name, m in _MODULES.items()}
"""Route segments and their lengths (m), in driving order (paper section IV-C)."""


def _segment_seed(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), 6, index]))


def make_route(seed: int, segment: str = "all", cfg: PivotConfig | None = None) -> Scenario:
    """The paper's route (or one segment of it), randomised from ``seed``.

    Args:
        seed: scenario seed; the same seed gives the same world for every method.
        segment: "all" or one route segment (:class:`~pivot_nav.sim.kinds.Segment`).
        cfg: configuration (materials, cell size, margin); defaults when None.

    Raises:
        ScenarioError: unknown segment.
    """
    cfg = cfg or PivotConfig()
    names = list(SEGMENTS)
    if segment != "all" and segment not in SEGMENTS:
        raise ScenarioError(f"unknown route segment {segment!r}; accepted: all, {', '.join(names)}")
    chosen = names if segment == "all" else [segment]
    mats = MaterialTable.from_config(cfg.sim.materials)
    poses_all: list[NDArray[np.float64]] = []
    frames: list[tuple[str, Frame]] = []
    origin = np.zeros(2)
    s_start = 0.0
    segments: list[Segment] = []
    content = Content(mats)
    x_edges: list[float] = []
    for name in chosen:
        rng = _segment_seed(seed, names.index(name))
        local = turtle(_MODULES[name].layout(rng))
        local[:, :2] += origin
        f = Frame(local, s_start)
        extra = _segment_seed(seed, 100 + names.index(name))  # stoppers added by config, own stream
        _MODULES[name].build(f, rng, content, cfg.sim.scenario, extra)
        segments.append(Segment(name, s_start, float(f.s[-1])))
        frames.append((name, f))
        poses_all.append(local if not poses_all else local[1:])
        x_edges.append(float(local[0, 0]))
        origin = local[-1, :2].copy()
        s_start = float(f.s[-1])
    x_edges.append(float(origin[0]))
    poses = np.concatenate(poses_all, axis=0)
    margin = cfg.sim.margin_m
    lo, hi = poses[:, :2].min(axis=0) - margin, poses[:, :2].max(axis=0) + margin
    b = WorldBuilder(
        (lo[0], lo[1], hi[0], hi[1]),
        resolution=cfg.sim.cell_size,
        ground_material=_MODULES[chosen[0]].GROUND,
        materials=mats,
    )
    terrain_rng = _segment_seed(seed, 99)
    phases = terrain_rng.uniform(0, 2 * np.pi, 4)
    centers = [(x_edges[k] + x_edges[k + 1]) / 2 for k in range(len(chosen))]
    reliefs = [float(_MODULES[n].RELIEF) for n in chosen]

    def height(X: NDArray[np.float64], Y: NDArray[np.float64]) -> NDArray[np.float64]:
        amp = np.interp(X, centers, reliefs) if len(centers) > 1 else np.full_like(X, reliefs[0])
        z = 0.45 * np.sin(2 * np.pi * X / 70.0 + phases[0]) * np.cos(2 * np.pi * Y / 55.0 + phases[1])
        z += 0.2 * np.sin(2 * np.pi * (X + Y) / 31.0 + phases[2]) + 0.1 * np.cos(
            2 * np.pi * (X - Y) / 13.0 + phases[3]
        )
        return np.asarray(amp * z)

    b.set_ground_height(height)
    xs, _ = b.cell_centers()
    for k, name in enumerate(chosen):
        cols = (xs >= x_edges[k] - (margin if k == 0 else 0.0)) & (
            xs < (x_edges[k + 1] if k + 1 < len(chosen) else np.inf)
        )
        b.ground_mat[:, cols] = mats.id(_MODULES[name].GROUND)
    return content.scenario(b, poses, segments, seed, f"route-{segment}")
