"""Small test scenes: a straight (or gently curved) stretch with one feature across the path."""

from __future__ import annotations

import numpy as np

from pivot_nav.config import PivotConfig
from pivot_nav.sim.errors import ScenarioError
from pivot_nav.sim.materials import MaterialTable
from pivot_nav.sim.scenario.base import Content, Frame, Scenario, Segment, turtle
from pivot_nav.sim.scenario.builders import fence_with_door, manikin
from pivot_nav.sim.world import WorldBuilder, WorldObject

__all__ = ["TEST_KINDS", "make_test_scenario"]


TEST_KINDS = (
    "tall-grass",
    "door",
    "branch",
    "asphalt",
    "brush",
    "wall",
    "manikin",
    "mud",
    "gravel",
    "snow",
    "short-grass",
    "leaf-litter",
    "concrete",
    "mixed",
    "rock-in-grass",
)
"""Kinds accepted by :func:`make_test_scenario`."""

_MIXED = ("asphalt", "gravel", "short-grass", "tall-grass", "mud", "leaf-litter", "brush", "snow", "concrete")


def make_test_scenario(
    kind: str,
    seed: int = 0,
    *,
    length: float = 40.0,
    feature_at: float = 20.0,
    cfg: PivotConfig | None = None,
    curved: bool = False,
) -> Scenario:
    """A straight (or gently curved) ``length`` m stretch with one feature across the path at ``feature_at``.

    Kinds: "tall-grass", "brush" (traversable vegetation), "door", "branch", "wall", "manikin"
    (stoppers), "rock-in-grass" (a 0.45 m rock on the path 3.5 m into a band of tall grass: a
    stopper hidden in vegetation), or a ground material name ("asphalt", "mud", "gravel", ...)
    for plain ground.

    Raises:
        ScenarioError: unknown kind.
    """
    if kind not in TEST_KINDS:
        raise ScenarioError(f"unknown test scenario {kind!r}; accepted: {', '.join(TEST_KINDS)}")
    cfg = cfg or PivotConfig()
    mats = MaterialTable.from_config(cfg.sim.materials)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 61]))
    cmds: list[tuple[str, float, float]] = [("S", length, 0.0)]
    if curved:
        cmds = [("S", length * 0.3, 0.0), ("A", 0.3, length * 0.4 / 0.3), ("S", length * 0.3, 0.0)]
    poses = turtle(cmds)
    f = Frame(poses)
    ground = {
        "tall-grass": "short-grass",
        "rock-in-grass": "short-grass",
        "brush": "leaf-litter",
        "door": "leaf-litter",
        "branch": "leaf-litter",
        "wall": "concrete",
        "manikin": "concrete",
        "mixed": "asphalt",
    }.get(kind, kind)
    c = Content(mats)
    s = feature_at

    def vegetation(
        name: str, material: str, depth: tuple[float, float], half: float, top: tuple[float, float]
    ) -> None:
        # A porous band across the path: depth, then top, then density drawn in that order.
        poly = f.band(s, s + rng.uniform(*depth), -half, half)
        height = float(rng.uniform(*top))
        density = float(rng.uniform(0.85, 1.0))
        c.obj(
            WorldObject(name, material, poly, 0.0, height, density, "vegetation"),
            on_path=True,
            s_m=s,
            seg=kind,
        )

    if kind == "tall-grass":
        vegetation("tall-grass-0", "tall-grass", (4.0, 6.0), 5.0, (0.9, 1.1))
    elif kind == "rock-in-grass":
        vegetation("tall-grass-0", "tall-grass", (6.0, 7.0), 5.0, (0.9, 1.1))
        xy = f.at(s + 3.5, 0.0)[0]
        rock = WorldObject.circle("rock-0", "rock", tuple(xy), 0.3, top=0.45, kind="stopper", sides=10)
        c.obj(rock, on_path=True, s_m=s + 3.2, seg=kind)
    elif kind == "brush":
        vegetation("undergrowth-0", "brush", (3.0, 5.0), 4.0, (0.7, 0.9))
    elif kind == "door":
        fence_with_door(c, f, s, door_half=1.15, fence_half=12.0, seg=kind)
    elif kind == "branch":
        a, b = f.at(s, -2.5)[0], f.at(s + rng.uniform(-0.5, 0.5), 2.5)[0]
        c.obj(
            WorldObject.segment(
                "branch", "fallen-branch", tuple(a), tuple(b), 0.25, top=0.35, kind="stopper"
            ),
            on_path=True,
            s_m=s - 0.7,
            seg=kind,
        )
    elif kind == "wall":
        a, b = f.at(s + 0.15, -10.0)[0], f.at(s + 0.15, 10.0)[0]
        c.obj(
            WorldObject.segment("wall", "building-wall", tuple(a), tuple(b), 0.3, top=3.0, kind="stopper"),
            on_path=True,
            s_m=s,
            seg=kind,
        )
    elif kind == "mixed":
        # Consecutive stretches of each terrain, in a seeded order (calibration-style drive).
        order = list(rng.permutation(len(_MIXED)))
        step = length / len(_MIXED)
        for k, idx in enumerate(order):
            name = _MIXED[idx]
            a = k * step
            if name in ("tall-grass", "brush"):
                poly = f.band(a, a + step, -4.0, 4.0)
                o = WorldObject(
                    f"{name}-{k}",
                    name,
                    poly,
                    0.0,
                    float(rng.uniform(0.7, 1.0)),
                    float(rng.uniform(0.7, 1.0)),
                    "vegetation",
                )
                c.obj(o, on_path=True, s_m=a, seg=kind)
            else:
                c.patch(f.band(a, a + step, -4.0, 4.0), name, name=f"{name}-{k}", s_m=a, seg=kind)
    elif kind == "manikin":
        manikin(c, f, s, 0.0, seg=kind)
    margin = 15.0
    lo, hi = poses[:, :2].min(axis=0) - margin, poses[:, :2].max(axis=0) + margin
    b = WorldBuilder(
        (lo[0], lo[1], hi[0], hi[1]), resolution=cfg.sim.cell_size, ground_material=ground, materials=mats
    )
    return c.scenario(b, poses, [Segment(kind, 0.0, float(f.s[-1]))], seed, f"test-{kind}")
