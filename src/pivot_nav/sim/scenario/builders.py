"""Builders shared by the segments: fences with doors, walls and passages, stoppers, vegetation fields.

Every builder works in a segment's path frame (:class:`~pivot_nav.sim.scenario.base.Frame`) and
adds world objects (and, for what lies on the path, their ground truth) to a
:class:`~pivot_nav.sim.scenario.base.Content`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pivot_nav.sim.scenario.base import Content, Frame, Obstacle
from pivot_nav.sim.world import WorldObject

__all__ = [
    "Profile",
    "Stretch",
    "alternating_stretches",
    "fallen_branch",
    "fence_with_door",
    "manikin",
    "passage",
    "vegetation_field",
    "wall",
]

ProfileFn = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class Profile:
    """A smooth random quantity along the path: ``mean`` times (1 + ``variation`` x a unit wave).

    The wave is the normalised sum of three sinusoids with wavelengths drawn in
    ``wavelength_m``; the value is clipped to [``lo``, ``hi``].
    """

    mean: float
    variation: float
    wavelengths: tuple[float, float, float]
    phases: tuple[float, float, float]
    lo: float
    hi: float

    @staticmethod
    def draw(
        rng: np.random.Generator,
        mean: float,
        variation: float,
        *,
        wavelength_m: tuple[float, float] = (6.0, 25.0),
        lo: float = 0.0,
        hi: float = np.inf,
    ) -> Profile:
        """A profile with random wavelengths and phases."""
        w = rng.uniform(*wavelength_m, 3)
        ph = rng.uniform(0.0, 2.0 * np.pi, 3)
        return Profile(
            float(mean),
            float(variation),
            (float(w[0]), float(w[1]), float(w[2])),
            (float(ph[0]), float(ph[1]), float(ph[2])),
            float(lo),
            float(hi),
        )

    def __call__(self, s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values at path lengths ``s``."""
        s = np.asarray(s, dtype=np.float64)
        wave = sum(
            np.sin(2.0 * np.pi * s / w + p) for w, p in zip(self.wavelengths, self.phases, strict=True)
        )
        wave = np.asarray(wave, dtype=np.float64) / math.sqrt(1.5)  # unit variance for random phases
        return np.asarray(np.clip(self.mean * (1.0 + self.variation * wave), self.lo, self.hi))


@dataclass(frozen=True)
class Stretch:
    """A stretch [start_m, end_m) of path length."""

    start_m: float
    end_m: float

    @property
    def length(self) -> float:
        """Length (m)."""
        return self.end_m - self.start_m


def alternating_stretches(
    rng: np.random.Generator,
    s0: float,
    s1: float,
    *,
    cover_m: tuple[float, float],
    gap_m: tuple[float, float],
    lead_m: tuple[float, float] = (0.0, 0.0),
    min_m: float = 3.0,
) -> list[Stretch]:
    """Covered stretches alternating with gaps over [s0, s1], lengths drawn uniformly.

    The first stretch starts ``lead_m`` after ``s0``; a covered stretch cut by ``s1`` is kept
    when it is at least ``min_m`` long.
    """
    out: list[Stretch] = []
    s = s0 + float(rng.uniform(*lead_m))
    while s < s1:
        e = min(s + float(rng.uniform(*cover_m)), s1)
        if e - s >= min_m:
            out.append(Stretch(s, e))
        s = e + float(rng.uniform(*gap_m))
    return out


def vegetation_field(
    c: Content,
    f: Frame,
    rng: np.random.Generator,
    *,
    name: str,
    material: str,
    stretch: Stretch,
    q_range: tuple[float, float],
    height: ProfileFn,
    density: ProfileFn,
    seg: str,
    patch_s: float = 1.0,
    patch_q: float = 2.0,
    lateral_jitter: float = 0.15,
) -> None:
    """A field of porous vegetation over ``stretch`` x ``q_range``, tiled into patches.

    Each patch (``patch_s`` m along the path, ``patch_q`` m across) is one world object whose
    height and density follow the profiles at its centre, times a lateral factor
    ``1 + lateral_jitter * N(0, 1)``. The whole stretch is one obstacle (ground truth) named
    ``name``.
    """
    q0, q1 = q_range
    s_edges = np.append(np.arange(stretch.start_m, stretch.end_m, patch_s), stretch.end_m)
    n_q = max(1, math.ceil((q1 - q0) / patch_q))
    q_edges = np.linspace(q0, q1, n_q + 1)
    k = 0
    for a, b in itertools.pairwise(s_edges):
        if b - a < 1e-6:
            continue
        mid = np.array([(a + b) / 2])
        h0, d0 = float(height(mid)[0]), float(density(mid)[0])
        for qa, qb in itertools.pairwise(q_edges):
            jit = rng.standard_normal(2) * lateral_jitter
            h = max(0.05, h0 * (1.0 + float(jit[0])))
            d = float(np.clip(d0 * (1.0 + float(jit[1])), 0.05, 1.0))
            poly = f.band(float(a), float(b), float(qa), float(qb), step=max(patch_s, 0.5))
            c.objects.append(WorldObject(f"{name}-{k}", material, poly, 0.0, h, d, "vegetation"))
            k += 1
    trav = bool(c.mats.get(material).traversable)
    poly = f.band(stretch.start_m, stretch.end_m, q0, q1)
    c.obstacles.append(Obstacle(poly, material, trav, name, "vegetation", stretch.start_m, seg))


def wall(
    c: Content,
    name: str,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    *,
    top: float = 3.0,
    width: float = 0.3,
) -> None:
    """A building wall from ``a`` to ``b`` (world xy)."""
    c.obj(WorldObject.segment(name, "building-wall", tuple(a), tuple(b), width, top=top, kind="wall"))


def passage(c: Content, f: Frame, s: float, length: float, half: float, tag: str) -> None:
    """A passage between two walls along [s, s + length], ``half`` m either side of the path.

    Each wall has a return at the entrance reaching past the planning corridor, so the
    passage is the only way through.
    """
    for side in (-1.0, 1.0):
        a, b = f.at(s, side * (half + 0.15))[0], f.at(s + length, side * (half + 0.15))[0]
        out = f.at(s, side * (half + 4.0))[0]
        wall(c, f"{tag}-wall-{int(side)}-0", a, b)
        wall(c, f"{tag}-wall-{int(side)}-1", a, out)


def fence_with_door(
    c: Content,
    f: Frame,
    s: float,
    *,
    door_half: float,
    fence_half: float,
    seg: str,
    name: str = "door",
    closed: bool = True,
) -> None:
    """A fence across the path at ``s`` with a door ``2 door_half`` wide on the path.

    A closed door is a stopper (on the path, non-traversable); an open one leaves a gap.
    """
    for side in (-1.0, 1.0):
        a, b = f.at(s, side * door_half)[0], f.at(s, side * fence_half)[0]
        c.obj(
            WorldObject.segment(
                f"{name}-fence-{int(side)}", "fence", tuple(a), tuple(b), 0.08, top=1.6, kind="fence"
            )
        )
    if closed:
        a, b = f.at(s, -door_half)[0], f.at(s, door_half)[0]
        c.obj(
            WorldObject.segment(name, "closed-door", tuple(a), tuple(b), 0.08, top=1.6, kind="stopper"),
            on_path=True,
            s_m=s - 0.04,
            seg=seg,
        )


def fallen_branch(
    c: Content,
    f: Frame,
    rng: np.random.Generator,
    s: float,
    *,
    seg: str,
    name: str = "branch",
    half: tuple[float, float] = (2.0, 3.0),
    angle: float = 0.35,
) -> NDArray[np.float64]:
    """A fallen branch across the path at ``s`` (a stopper: too high and hard to drive over).

    Returns its centre (world xy).
    """
    ang = float(rng.uniform(-angle, angle))
    hl = float(rng.uniform(*half))
    ctr = f.at(s, 0.0)[0]
    th = f.heading(s) + math.pi / 2 + ang
    a = (float(ctr[0] - hl * math.cos(th)), float(ctr[1] - hl * math.sin(th)))
    b = (float(ctr[0] + hl * math.cos(th)), float(ctr[1] + hl * math.sin(th)))
    br = WorldObject.segment(
        name,
        "fallen-branch",
        a,
        b,
        float(rng.uniform(0.2, 0.3)),
        top=float(rng.uniform(0.3, 0.4)),
        kind="stopper",
    )
    c.obj(br, on_path=True, s_m=s - hl * abs(math.sin(ang)) - 0.2, seg=seg)
    return np.asarray(ctr, dtype=np.float64)


def manikin(c: Content, f: Frame, s: float, q: float, *, seg: str, name: str = "manikin") -> None:
    """A standing person (manikin) at path coordinates (s, q): a safety-critical stopper."""
    xy = f.at(s, q)[0]
    c.obj(
        WorldObject.circle(name, "manikin", tuple(xy), 0.25, top=1.75, kind="stopper"),
        on_path=True,
        s_m=s - 0.25,
        seg=seg,
    )
