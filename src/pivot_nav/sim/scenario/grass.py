"""The grass segment: a meadow whose taught path runs mostly through tall grass.

Designed: the meadow is mown short grass crossed by long stretches of tall grass (20-70 m, with
mown gaps of 3-15 m between them); each stretch has its own mean height (0.5-1.3 m) and stem
density (0.5-1.0), both varying smoothly along the path (+-20 %, wavelengths 6-25 m) and across
it; a few trees stand well off the path. To a LiDAR, tall grass is porous: rays are stopped
inside it at a rate set by the material's porosity and the local density, so it returns points
from the ground up to its top, inside the robot's clearance band (it looks like an obstacle).
To a Warthog it is traversable, with more rolling resistance, drag and slip than mown grass.
With ``sim.scenario.grass.rocks_per_100m`` above 0 (default 0: the paper's meadow had none),
rocks or stumps stand on the path at random (Poisson, at least 8 m apart), inside tall grass or
in the mown gaps: 0.3-0.5 m high, 0.4-0.7 m across, solid to the LiDAR and to the robot (a
stopper). They come from a generator of their own, so the meadow is the same with or without them.
"""

from __future__ import annotations

import numpy as np

from pivot_nav.config.sim import ScenarioConfig
from pivot_nav.sim.scenario.base import Content, Frame, clear_of_path, fit, scatter, spots
from pivot_nav.sim.scenario.builders import Profile, alternating_stretches, vegetation_field
from pivot_nav.sim.world import WorldObject

__all__ = ["GROUND", "LENGTH", "RELIEF", "build", "layout", "rocks"]

LENGTH = 221.0
"""Segment length (m, paper section IV-C)."""
GROUND = "short-grass"
"""Ground material of the segment."""
RELIEF = 0.8
"""Amplitude factor of the rolling ground."""


def layout(rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """Turtle commands of the segment's path: a gentle S-curve through the field."""
    u = rng.uniform
    r, a = u(35, 45), u(0.25, 0.4)
    return fit([("S", u(15, 30), 0.0), ("A", a, r), ("A", -2 * a, r), ("A", a, r)], LENGTH)


def build(
    f: Frame, rng: np.random.Generator, c: Content, stoppers: ScenarioConfig, extra: np.random.Generator
) -> None:
    """Fill the segment: tall-grass stretches across the path, trees off it, rocks (``extra``) on it."""
    s0, s1 = float(f.s[0]), float(f.s[-1])
    seg = "grass"
    stretches = alternating_stretches(
        rng, s0, s1, cover_m=(20.0, 70.0), gap_m=(3.0, 15.0), lead_m=(5.0, 15.0)
    )
    for k, st in enumerate(stretches):
        height = Profile.draw(rng, float(rng.uniform(0.5, 1.3)), 0.2, lo=0.3, hi=1.6)
        density = Profile.draw(rng, float(rng.uniform(0.5, 1.0)), 0.2, lo=0.2, hi=1.0)
        half = float(rng.uniform(5.0, 12.0))
        qc = float(rng.uniform(-1.5, 1.5))
        vegetation_field(
            c,
            f,
            rng,
            name=f"tall-grass-{k}",
            material="tall-grass",
            stretch=st,
            q_range=(qc - half, qc + half),
            height=height,
            density=density,
            seg=seg,
            patch_q=3.0,
        )
    for j, (s, q) in enumerate(scatter(f, rng, s0, s1, 12, 14.0, 22.0)):
        xy = f.at(s, q)[0]
        if clear_of_path(xy, f.poses[:, :2], 12.0):
            c.obj(
                WorldObject.circle(
                    f"grass-tree-{j}",
                    "tree-trunk",
                    tuple(xy),
                    float(rng.uniform(0.15, 0.35)),
                    top=float(rng.uniform(6, 10)),
                    kind="tree",
                )
            )
    rocks(f, extra, c, per_100m=stoppers.grass.rocks_per_100m, seg=seg)


def rocks(f: Frame, rng: np.random.Generator, c: Content, *, per_100m: float, seg: str) -> list[str]:
    """Rocks or stumps on the path of the frame (stoppers), Poisson with ``per_100m`` per 100 m.

    Each stands within 0.5 m of the path's centre line, 0.3-0.5 m high (above the 0.25 m belly
    clearance of a Warthog, so it is driven into, not over), radius 0.2-0.35 m, solid. Returns
    their names.
    """
    s0, s1 = float(f.s[0]) + 10.0, float(f.s[-1]) - 10.0
    if per_100m <= 0 or s1 <= s0:
        return []
    n = int(rng.poisson(per_100m * (s1 - s0) / 100.0))
    names = []
    for k, s in enumerate(spots(rng, s0, s1, n, 8.0)):
        r = float(rng.uniform(0.2, 0.35))
        xy = f.at(s, float(rng.uniform(-0.5, 0.5)))[0]
        name = f"rock-{k}"
        rock = WorldObject.circle(
            name, "rock", tuple(xy), r, top=float(rng.uniform(0.3, 0.5)), kind="stopper", sides=10
        )
        c.obj(rock, on_path=True, s_m=s - r, seg=seg)
        names.append(name)
    return names
