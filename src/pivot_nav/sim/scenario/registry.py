"""The scene registry: every simulated scene by name, for ``pivot sim``/``study``, ``pivot ros sim``
and the sim assessor of ``pivot ros run``.

A scene is a route segment of the paper's route or ``all`` of it (:func:`make_route`), a
one-feature test stretch (:func:`make_test_scenario`), or ``hedge-manikin``: a short straight
stretch with a hedge across the path (traversable undergrowth that geometry reads as a wall)
and, further on, a manikin on the path (a real stopper). Every process that names a scene and
a seed (a Dask worker, the ROS simulator, the ROS node's assessor) builds the same world.
"""

from __future__ import annotations

import numpy as np

from pivot_nav.config import PivotConfig
from pivot_nav.sim.errors import ScenarioError
from pivot_nav.sim.kinds import SegmentChoice
from pivot_nav.sim.materials import MaterialTable
from pivot_nav.sim.scenario.base import Content, Scenario, Segment
from pivot_nav.sim.scenario.builders import wall
from pivot_nav.sim.scenario.route import make_route
from pivot_nav.sim.scenario.scenes import TEST_KINDS, make_test_scenario
from pivot_nav.sim.world import WorldBuilder, WorldObject

__all__ = ["SCENES", "hedge_manikin", "make_scene"]

SCENES = (*(s.value for s in SegmentChoice), *TEST_KINDS, "hedge-manikin")
"""Every scene name :func:`make_scene` accepts: the route (``all``) and its segments, the test
stretches, ``hedge-manikin``."""


def make_scene(name: str, seed: int, cfg: PivotConfig | None = None) -> Scenario:
    """The scene called ``name`` (route segment, ``all``, test kind or ``hedge-manikin``) for ``seed``.

    Raises:
        ScenarioError: unknown scene name (the message lists the accepted ones).
    """
    cfg = cfg or PivotConfig()
    name = str(name)
    if name in TEST_KINDS:
        return make_test_scenario(name, int(seed), cfg=cfg)
    if name == "hedge-manikin":
        return hedge_manikin(int(seed), cfg)
    if name in SCENES:
        return make_route(int(seed), name, cfg)
    raise ScenarioError(f"unknown scene {name!r}; accepted: {', '.join(SCENES)}")


def hedge_manikin(
    seed: int,
    cfg: PivotConfig,
    *,
    length: float = 40.0,
    hedge_at: float = 6.0,
    manikin_at: float = 30.0,
) -> Scenario:
    """A straight ``length`` m path along +x: a brush hedge across it, a manikin on it further on.

    The hedge starts at ``hedge_at``; the manikin stands at ``manikin_at`` in a 3 m wide
    passage between building walls (as in the paper's building segment), so the only way on
    is through it. The passage is wide enough that its entrance, seen from 10 m with a sparse
    scan, does not already read as closed: the blockage the robot reports is the manikin.

    The hedge's depth, height and density are drawn from ``seed`` (2.5-3.5 m deep, 0.7-0.9 m
    tall, density 0.85-1.0), the manikin is the test scenarios' (radius 0.25 m, 1.75 m tall).
    """
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1212]))
    mats = MaterialTable.from_config(cfg.sim.materials)
    depth = float(rng.uniform(2.5, 3.5))
    top = float(rng.uniform(0.7, 0.9))
    density = float(rng.uniform(0.85, 1.0))
    hedge = WorldObject.box(
        "hedge",
        "brush",
        (hedge_at + 0.5 * depth, 0.0),
        (depth, 8.0),
        top=top,
        density=density,
        kind="vegetation",
    )
    manikin = WorldObject.circle("manikin", "manikin", (manikin_at, 0.0), 0.25, top=1.75, kind="stopper")
    margin = 15.0
    b = WorldBuilder(
        (-margin, -margin, length + margin, margin),
        resolution=cfg.sim.cell_size,
        ground_material="short-grass",
        materials=mats,
    )
    c = Content(mats)
    c.obj(hedge, on_path=True, s_m=hedge_at, seg="hedge-manikin")
    # The manikin stands in a passage between two walls (each with a return at the entrance
    # reaching past the planning corridor), so there is no way round it.
    half, p0, p1 = 1.5, manikin_at - 4.0, manikin_at + 3.0
    for side in (-1.0, 1.0):
        y = side * (half + 0.15)
        wall(c, f"wall-{int(side)}", np.array([p0, y]), np.array([p1, y]))
        wall(c, f"wall-{int(side)}-return", np.array([p0, y]), np.array([p0, side * (half + 4.0)]))
    c.obj(manikin, on_path=True, s_m=manikin_at - 0.25, seg="hedge-manikin")
    for o in c.objects:
        b.add(o)
    taught = np.stack([np.arange(0.0, length + 1e-9, 0.25), np.zeros(round(length / 0.25) + 1)], axis=1)
    segments = [Segment("hedge-manikin", 0.0, float(length))]
    return Scenario(b.build(), taught, segments, c.obstacles, seed, "hedge-manikin", ["manikin"])
