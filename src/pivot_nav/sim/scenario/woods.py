"""The woods segment: a trail through trees, undergrowth, leaf litter, roots and mud.

Designed: trees stand off a 2 m corridor along the trail; the trail runs over leaf litter with a
gravel stretch, root-laced stretches (rough, slippery, below the clearance band) and mud
patches; undergrowth (brush: porous, 0.4-1.1 m high, density 0.4-1.0, varying along the path)
covers stretches of 8-40 m with gaps of 5-30 m. Stoppers appear with a probability: a fence
across the trail with a closed door (probability ``sim.scenario.woods.door_p``) and fallen branches
(Poisson with mean ``sim.scenario.woods.branch_mean``), each anywhere along the trail.
"""

from __future__ import annotations

import numpy as np

from pivot_nav.config.sim import ScenarioConfig
from pivot_nav.sim.scenario.base import PATH_STEP, Content, Frame, clear_of_path, fit, scatter, spots
from pivot_nav.sim.scenario.builders import (
    Profile,
    alternating_stretches,
    fallen_branch,
    fence_with_door,
    vegetation_field,
)
from pivot_nav.sim.world import WorldObject

__all__ = ["GROUND", "LENGTH", "RELIEF", "build", "layout"]

LENGTH = 356.0
"""Segment length (m, paper section IV-C)."""
GROUND = "leaf-litter"
"""Ground material of the segment."""
RELIEF = 1.0
"""Amplitude factor of the rolling ground."""


def layout(rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """Turtle commands of the trail: three S-bends between straights."""
    u = rng.uniform
    cmds = [("S", u(8, 15), 0.0)]
    for _ in range(3):
        r, a = u(18, 28), u(0.3, 0.5)
        cmds += [("A", a, r), ("S", u(10, 20), 0.0), ("A", -2 * a, r), ("S", u(10, 20), 0.0), ("A", a, r)]
    return fit(cmds, LENGTH)


def build(
    f: Frame, rng: np.random.Generator, c: Content, stoppers: ScenarioConfig, extra: np.random.Generator
) -> None:
    """Fill the segment: trees, ground patches, undergrowth, then the stoppers drawn for this seed."""
    s0, s1 = float(f.s[0]), float(f.s[-1])
    seg = "woods"
    path_xy = f.poses[:: max(1, int(1.0 / PATH_STEP)), :2]
    for j, (s, q) in enumerate(scatter(f, rng, s0, s1, 420, 2.4, 18.0)):
        xy = f.at(s, q)[0]
        r = float(rng.uniform(0.12, 0.35))
        if clear_of_path(xy, path_xy, r + 2.1):
            c.obj(
                WorldObject.circle(
                    f"tree-{j}",
                    "tree-trunk",
                    tuple(xy),
                    r,
                    top=float(rng.uniform(6, 12)),
                    kind="tree",
                    sides=10,
                )
            )
    # Ground of the trail: a gravel stretch, root-laced stretches and mud patches.
    g0 = float(rng.uniform(s0 + 40, s0 + 120))
    g1 = g0 + float(rng.uniform(40, 80))
    c.patch(
        f.band(g0, g1, -1.5, 1.5),
        "gravel",
        name="gravel-trail",
        s_m=g0,
        seg=seg,
        pieces=f.pieces(g0, g1, -1.5, 1.5),
    )
    for k, st in enumerate(
        alternating_stretches(rng, s0, s1, cover_m=(5.0, 20.0), gap_m=(20.0, 60.0), lead_m=(10.0, 40.0))
    ):
        c.patch(
            f.band(st.start_m, st.end_m, -2.0, 2.0),
            "roots",
            name=f"roots-{k}",
            s_m=st.start_m,
            seg=seg,
            pieces=f.pieces(st.start_m, st.end_m, -2.0, 2.0),
        )
    for k in range(int(rng.poisson(2.0))):
        sm = float(rng.uniform(s0 + 10, s1 - 15))
        c.patch(
            f.band(sm, sm + float(rng.uniform(3, 10)), -2.5, 2.5), "mud", name=f"mud-{k}", s_m=sm, seg=seg
        )
    # Undergrowth of varying height and density across the trail.
    for k, st in enumerate(
        alternating_stretches(rng, s0, s1, cover_m=(8.0, 40.0), gap_m=(5.0, 30.0), lead_m=(5.0, 25.0))
    ):
        height = Profile.draw(rng, float(rng.uniform(0.4, 1.1)), 0.2, lo=0.3, hi=1.4)
        density = Profile.draw(rng, float(rng.uniform(0.4, 1.0)), 0.2, lo=0.2, hi=1.0)
        half = float(rng.uniform(3.0, 6.0))
        vegetation_field(
            c,
            f,
            rng,
            name=f"undergrowth-{k}",
            material="brush",
            stretch=st,
            q_range=(-half, half),
            height=height,
            density=density,
            seg=seg,
            patch_q=2.0,
        )
    # Stoppers: drawn per seed, at least 25 m apart.
    n_door = int(rng.uniform() < stoppers.woods.door_p)
    n_branch = int(rng.poisson(stoppers.woods.branch_mean))
    where = spots(rng, s0 + 30, s1 - 20, n_door + n_branch, 25.0)
    rng.shuffle(where)
    keep_clear: list[tuple[np.ndarray, float]] = []
    if n_door and where:
        sf = where.pop()
        fence_with_door(c, f, sf, door_half=float(rng.uniform(1.05, 1.25)), fence_half=15.0, seg=seg)
        keep_clear.append((f.at(sf, 0.0)[0], 3.0))
    for k, sb in enumerate(where):
        ctr = fallen_branch(c, f, rng, sb, seg=seg, name=f"branch-{k}")
        keep_clear.append((ctr, 3.5))
    # Trees must not stand in the fence line's door or on a branch.
    c.objects[:] = [
        o
        for o in c.objects
        if not (
            o.kind == "tree" and any(np.hypot(*(o.polygon.mean(axis=0) - xy)) < r for xy, r in keep_clear)
        )
    ]
