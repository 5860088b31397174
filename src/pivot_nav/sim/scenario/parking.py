"""The parking-lot segment: asphalt lanes, curbs and rows of parked cars.

Designed: a curb (8-14 cm, climbable) across the path where it enters the lot, curbs along the
lot's edges and cars parked nose to the lane on both sides with an occupancy drawn per seed
(55-90 %). The lane itself is clear: geometry alone should drive it.
"""

from __future__ import annotations

import math

import numpy as np

from pivot_nav.config.sim import ScenarioConfig
from pivot_nav.sim.scenario.base import Content, Frame, fit
from pivot_nav.sim.world import WorldObject

__all__ = ["GROUND", "LENGTH", "RELIEF", "build", "layout"]

LENGTH = 381.0
"""Segment length (m, paper section IV-C)."""
GROUND = "asphalt"
"""Ground material of the segment."""
RELIEF = 0.1
"""Amplitude factor of the rolling ground."""


def layout(rng: np.random.Generator) -> list[tuple[str, float, float]]:
    """Turtle commands of the segment's path: lanes joined by right-angle turns."""
    u = rng.uniform
    r = u(7.0, 9.0)
    cmds = [("S", u(60, 80), 0.0), ("A", math.pi / 2, r), ("S", u(18, 26), 0.0), ("A", -math.pi / 2, r)]
    cmds += [("S", u(100, 130), 0.0), ("A", -math.pi / 2, r), ("S", u(18, 26), 0.0), ("A", math.pi / 2, r)]
    return fit(cmds, LENGTH)


def build(
    f: Frame, rng: np.random.Generator, c: Content, stoppers: ScenarioConfig, extra: np.random.Generator
) -> None:
    """Fill the segment: entry curb, edge curbs, parked cars."""
    s0, s1 = float(f.s[0]), float(f.s[-1])
    seg = "parking-lot"
    sc = s0 + float(rng.uniform(4, 8))
    a, b = f.at(sc, -12.0)[0], f.at(sc, 12.0)[0]
    curb = WorldObject.segment(
        "curb-entry", "concrete", tuple(a), tuple(b), 0.2, top=float(rng.uniform(0.08, 0.14)), kind="curb"
    )
    c.obj(curb, on_path=True, s_m=sc - 0.1, seg=seg)
    for side in (-1.0, 1.0):
        for k, s in enumerate(np.arange(s0 + 15, s1 - 15, 30.0)):
            if abs(f.heading(s + 20) - f.heading(s)) > 0.05:
                continue
            a, b = f.at(s, side * 9.5)[0], f.at(s + 20, side * 9.5)[0]
            c.obj(
                WorldObject.segment(
                    f"curb-{int(side)}-{k}", "concrete", tuple(a), tuple(b), 0.2, top=0.15, kind="curb"
                )
            )
    occupancy = rng.uniform(0.55, 0.9)
    k = 0
    for s in np.arange(s0 + 12, s1 - 8, 2.7):
        if abs(f.heading(s + 3) - f.heading(s - 3)) > 0.05:
            continue
        for side in (-1.0, 1.0):
            if rng.uniform() > occupancy:
                continue
            q = side * (2.6 + float(rng.uniform(0.0, 0.6)) + 2.25)
            ctr = f.at(s, q)[0]
            car = WorldObject.box(
                f"car-{k}",
                "car",
                tuple(ctr),
                (4.5, 1.8),
                yaw=f.heading(s) + math.pi / 2 + rng.uniform(-0.08, 0.08),
                bottom=0.0,
                top=float(rng.uniform(1.4, 1.9)),
                kind="car",
            )
            c.obj(car)
            k += 1
