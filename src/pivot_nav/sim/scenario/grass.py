"""The grass segment: a meadow whose taught path runs mostly through tall grass.

Designed: the meadow is mown short grass crossed by long stretches of tall grass (20-70 m, with
mown gaps of 3-15 m between them); each stretch has its own mean height (0.5-1.3 m) and stem
density (0.5-1.0), both varying smoothly along the path (+-20 %, wavelengths 6-25 m) and across
it; a few trees stand well off the path. To a LiDAR, tall grass is porous: rays are stopped
inside it at a rate set by the material's porosity and the local density, so it returns points
from the ground up to its top, inside the robot's clearance band (it looks like an obstacle).
To a Warthog it is traversable, with more rolling resistance, drag and slip than mown grass.
Nothing in this segment is a stopper.
"""

from __future__ import annotations

import numpy as np

from pivot_nav.sim.materials import MaterialTable
from pivot_nav.sim.scenario.base import Content, Frame, clear_of_path, fit, scatter
from pivot_nav.sim.scenario.builders import Profile, alternating_stretches, vegetation_field
from pivot_nav.sim.world import WorldObject

__all__ = ["GROUND", "LENGTH", "RELIEF", "build", "layout"]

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


def build(f: Frame, rng: np.random.Generator, c: Content, mats: MaterialTable) -> None:
    """Fill the segment: tall-grass stretches across the path, trees off it."""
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
            mats,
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
                ),
                mats=mats,
            )
