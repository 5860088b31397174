"""The building segment: concrete paths between buildings, walls, passages and hedges.

Designed: a concrete path with building walls beside its straights (and their corners), a
narrow open passage between two walls, bushes beside the path, and service passages
(Poisson with mean :data:`PASSAGE_RATE`), each overgrown by a hedge with probability
:data:`HEDGE_PROBABILITY` (brush: porous and traversable, but a wall to geometry). A person
(the manikin, a stopper) stands on the path with probability ``sim.scenario.building.manikin_p``, in a
passage when there is one left, else on the open path.
"""

from __future__ import annotations

import math

import numpy as np

from pivot_nav.config.sim import ScenarioConfig
from pivot_nav.sim.scenario.base import Content, Frame, clear_of_path, fit, scatter
from pivot_nav.sim.scenario.builders import manikin, passage, wall
from pivot_nav.sim.world import WorldObject

__all__ = [
    "GROUND",
    "HEDGE_PROBABILITY",
    "LENGTH",
    "PASSAGE_RATE",
    "RELIEF",
    "build",
    "layout",
]

LENGTH = 319.0
"""Segment length (m, paper section IV-C)."""
GROUND = "short-grass"
"""Ground material beside the paths."""
RELIEF = 0.3
"""Amplitude factor of the rolling ground."""
PASSAGE_RATE = 2.5
"""Mean number of service passages on the path (Poisson; as many as fit 25 m apart)."""
HEDGE_PROBABILITY = 0.6
"""Probability that a passage is overgrown by a hedge."""


def layout(rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """Turtle commands of the path: straights around building corners."""
    u = rng.uniform
    r = u(5.0, 7.0)
    cmds = [("S", u(55, 75), 0.0), ("A", math.pi / 2, r), ("S", u(22, 30), 0.0), ("A", -math.pi / 2, r)]
    cmds += [("S", u(60, 80), 0.0), ("A", -math.pi / 2, r), ("S", u(22, 30), 0.0), ("A", math.pi / 2, r)]
    return fit(cmds, LENGTH)


def build(
    f: Frame, rng: np.random.Generator, c: Content, stoppers: ScenarioConfig, extra: np.random.Generator
) -> None:
    """Fill the segment: path, walls, the open passage, bushes, service passages, maybe the manikin."""
    s0, s1 = float(f.s[0]), float(f.s[-1])
    seg = "building"
    c.patch(f.band(s0, s1, -1.6, 1.6), "concrete", pieces=f.pieces(s0, s1, -1.6, 1.6))
    k = 0
    for s in np.arange(s0 + 8.0, s1 - 20.0, 35.0):
        if abs(f.heading(s + 12) - f.heading(s)) > 0.05:
            continue
        side = float(rng.choice([-1.0, 1.0]))
        q = side * rng.uniform(3.5, 5.5)
        length = rng.uniform(12, 25)
        a, b = f.at(s, q)[0], f.at(s + length, q)[0]
        wall(c, f"wall-{k}", a, b, top=6.0)
        wall(c, f"wall-{k}b", b, f.at(s + length, q + side * rng.uniform(5, 10))[0], top=6.0)
        k += 1
    sg = float(rng.uniform(s0 + 30, s0 + 50))
    half = rng.uniform(1.5, 1.8)
    glen = rng.uniform(8, 12)
    for side in (-1.0, 1.0):
        wall(
            c,
            f"gap-wall-{int(side)}",
            f.at(sg, side * (half + 0.15))[0],
            f.at(sg + glen, side * (half + 0.15))[0],
            top=4.0,
        )
    for j, (s, q) in enumerate(scatter(f, rng, s0 + 5, s1 - 5, 10, 2.6, 3.5)):
        xy = f.at(s, q)[0]
        r = rng.uniform(0.6, 1.0)
        if clear_of_path(xy, f.poses[:, :2], r + 1.5):
            c.obj(
                WorldObject.circle(
                    f"bush-{j}",
                    "brush",
                    tuple(xy),
                    r,
                    top=rng.uniform(0.8, 1.4),
                    density=rng.uniform(0.7, 1.0),
                    kind="vegetation",
                )
            )
    # Service passages on straights, away from the open passage and from each other.
    n_passages = int(rng.poisson(PASSAGE_RATE))
    places: list[float] = []
    for _ in range(400):
        if len(places) >= n_passages:
            break
        s = float(rng.uniform(s0 + 60, s1 - 25))
        straight = abs(f.heading(s + 8.0) - f.heading(s)) < 0.02
        if straight and abs(s - sg) > 25 and all(abs(s - o) > 25 for o in places):
            places.append(s)
    places.sort()
    hedged = [bool(rng.uniform() < HEDGE_PROBABILITY) for _ in places]
    person = bool(rng.uniform() < stoppers.building.manikin_p)
    free = [n for n, h in enumerate(hedged) if not h]
    in_passage = int(free[int(rng.integers(len(free)))]) if person and free else -1
    for n, sp in enumerate(places):
        if n == in_passage:
            passage(c, f, sp, 8.0, float(rng.uniform(1.2, 1.3)), "manikin-passage")
            manikin(c, f, sp + float(rng.uniform(3.0, 5.0)), float(rng.uniform(-0.2, 0.2)), seg=seg)
        elif hedged[n]:
            passage(c, f, sp, 8.0, float(rng.uniform(1.5, 1.7)), f"hedge-passage-{n}")
            sh = sp + float(rng.uniform(3.0, 5.0))
            r = float(rng.uniform(0.9, 1.1))
            xy = f.at(sh, rng.uniform(-0.3, 0.3))[0]
            c.obj(
                WorldObject.circle(
                    f"hedge-{n}",
                    "brush",
                    tuple(xy),
                    r,
                    top=float(rng.uniform(1.0, 1.4)),
                    density=float(rng.uniform(0.8, 1.0)),
                    kind="vegetation",
                ),
                on_path=True,
                s_m=sh - r,
                seg=seg,
            )
        else:
            passage(c, f, sp, 8.0, float(rng.uniform(1.5, 1.7)), f"passage-{n}")
    if person and in_passage < 0:
        # On the open path, on a straight away from the passages.
        for _ in range(400):
            s = float(rng.uniform(s0 + 40, s1 - 20))
            straight = abs(f.heading(s + 6.0) - f.heading(s - 6.0)) < 0.02
            if straight and abs(s - sg) > 15 and all(abs(s - o) > 15 for o in places):
                manikin(c, f, s, float(rng.uniform(-0.3, 0.3)), seg=seg)
                break
