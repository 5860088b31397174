"""Shared types and geometry of the scenarios: segments, obstacles, the scenario, path frames.

A segment is laid out in its own path-aligned frame (:class:`Frame`: s along the path, q to the
left) and filled by its builder into a :class:`Content` (world objects, ground patches and the
ground truth of what lies on the path).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.sim.errors import ScenarioError
from pivot_nav.sim.materials import MaterialTable
from pivot_nav.sim.world import World, WorldBuilder, WorldObject

__all__ = [
    "PATH_STEP",
    "TAUGHT_STEP",
    "Content",
    "Frame",
    "Obstacle",
    "Scenario",
    "Segment",
    "clear_of_path",
    "fit",
    "resample",
    "scatter",
    "spots",
    "turtle",
]

PATH_STEP = 0.1
"""Step (m) of the dense pose polylines segments are laid out on."""
TAUGHT_STEP = 0.25
"""Spacing (m) of the taught path's points."""


@dataclass(frozen=True)
class Segment:
    """A named stretch of the taught path, in metres of path length."""

    name: str
    start_m: float
    end_m: float

    @property
    def length(self) -> float:
        """Length (m)."""
        return self.end_m - self.start_m


@dataclass(frozen=True)
class Obstacle:
    """A feature on the path with its ground truth.

    Attributes:
        polygon: (K, 2) footprint in odom.
        material: material name.
        traversable: could the robot really drive through it.
        name: unique name (also the world object's name when it is one).
        kind: "vegetation", "stopper", "curb" or "ground".
        s_m: path length at which it starts.
        segment: route segment it lies in.
    """

    polygon: NDArray[np.float64]
    material: str
    traversable: bool
    name: str
    kind: str = ""
    s_m: float = 0.0
    segment: str = ""


@dataclass
class Scenario:
    """A world, a taught path through it, its segments and the ground truth of its obstacles."""

    world: World
    taught_path: NDArray[np.float64]
    segments: list[Segment]
    obstacles: list[Obstacle]
    seed: int
    name: str = "route"
    stoppers: list[str] = field(default_factory=list)
    _teach_world: World | None = field(default=None, repr=False)

    @property
    def length(self) -> float:
        """Taught path length (m)."""
        d = np.diff(self.taught_path, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())

    @property
    def path_s(self) -> NDArray[np.float64]:
        """Path length (N,) at each taught-path point."""
        d = np.diff(self.taught_path, axis=0)
        return np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])

    def start_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) at the start of the taught path, heading along it."""
        p = self.taught_path
        return (float(p[0, 0]), float(p[0, 1]), float(math.atan2(p[1, 1] - p[0, 1], p[1, 0] - p[0, 0])))

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, yaw) on the taught path at path length ``s`` (clipped to the path)."""
        ss = self.path_s
        s = float(np.clip(s, 0.0, ss[-1]))
        k = int(np.clip(np.searchsorted(ss, s, side="right") - 1, 0, len(ss) - 2))
        p0, p1 = self.taught_path[k], self.taught_path[k + 1]
        f = (s - ss[k]) / max(ss[k + 1] - ss[k], 1e-12)
        xy = p0 + f * (p1 - p0)
        return (float(xy[0]), float(xy[1]), float(math.atan2(p1[1] - p0[1], p1[0] - p0[0])))

    def project(self, xy: Any) -> tuple[float, float]:
        """(s, distance) of the taught-path point nearest to ``xy``."""
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        a, b = self.taught_path[:-1], self.taught_path[1:]
        ab = b - a
        t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab**2).sum(1), 1e-12), 0.0, 1.0)
        c = a + t[:, None] * ab
        d = np.hypot(*(c - p).T)
        k = int(np.argmin(d))
        return float(self.path_s[k] + t[k] * np.hypot(*ab[k])), float(d[k])

    def is_traversable_region(self, polygon: Any, *, clearance: float = 0.2, height: float = 0.83) -> bool:
        """Ground truth: can the robot really drive through every cell inside ``polygon``."""
        pts = self.world.cell_centers_in(polygon)
        return bool(self.world.traversable_at(pts, clearance=clearance, height=height).all())

    def obstacles_in(self, polygon: Any) -> list[Obstacle]:
        """Obstacles whose footprint overlaps ``polygon`` (vertex or centre inside either way)."""
        from pivot_nav.costmap.polygon import points_in_polygon

        poly = np.asarray(polygon, dtype=np.float64)
        out = []
        for ob in self.obstacles:
            if points_in_polygon(ob.polygon, poly).any() or points_in_polygon(poly, ob.polygon).any():
                out.append(ob)
        return out

    def teach_world(self) -> World:
        """The world of the teach drive: every stopper removed (door open, no branch, no manikin)."""
        if self._teach_world is None:
            self._teach_world = self.world.without(self.stoppers)
        return self._teach_world


# --------------------------------------------------------------------------- path layout


def turtle(commands: list[tuple[str, float, float]], step: float = PATH_STEP) -> NDArray[np.float64]:
    """Poses (N, 3) from ("S", length, 0) straights and ("A", angle, radius) arcs, starting at the origin."""
    x, y, th = 0.0, 0.0, 0.0
    out = [(x, y, th)]
    for kind, a, b in commands:
        length = a if kind == "S" else abs(a) * b
        n = max(1, round(length / step))
        ds = length / n
        k = 0.0 if kind == "S" else math.copysign(1.0 / b, a)
        for _ in range(n):
            if k == 0.0:
                x += ds * math.cos(th)
                y += ds * math.sin(th)
            else:
                th2 = th + k * ds
                x += (math.sin(th2) - math.sin(th)) / k
                y += -(math.cos(th2) - math.cos(th)) / k
                th = th2
            out.append((x, y, th))
    return np.asarray(out)


def fit(commands: list[tuple[str, float, float]], total: float) -> list[tuple[str, float, float]]:
    """Append the final straight that makes the commands exactly ``total`` long."""
    used = sum(a if k == "S" else abs(a) * b for k, a, b in commands)
    if used >= total - 5.0:
        raise ScenarioError(f"segment layout of {used:.1f} m does not fit in {total} m")
    return [*commands, ("S", total - used, 0.0)]


class Frame:
    """Path-aligned (s, q) coordinates of a dense pose polyline (q to the left)."""

    def __init__(self, poses: NDArray[np.float64], s0: float = 0.0) -> None:
        self.poses = poses
        d = np.diff(poses[:, :2], axis=0)
        self.s = s0 + np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])

    def at(self, s: Any, q: Any) -> NDArray[np.float64]:
        """World xy (N, 2) of path coordinates."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        q = np.broadcast_to(np.asarray(q, dtype=np.float64), s.shape)
        x = np.interp(s, self.s, self.poses[:, 0])
        y = np.interp(s, self.s, self.poses[:, 1])
        th = np.interp(s, self.s, np.unwrap(self.poses[:, 2]))
        return np.stack([x - q * np.sin(th), y + q * np.cos(th)], axis=1)

    def heading(self, s: float) -> float:
        """Path heading at ``s``."""
        return float(np.interp(s, self.s, np.unwrap(self.poses[:, 2])))

    def pieces(
        self, s0: float, s1: float, q0: float, q1: float, chunk: float = 5.0
    ) -> list[NDArray[np.float64]]:
        """:meth:`band` split into pieces of at most ``chunk`` m along the path."""
        edges = np.append(np.arange(s0, s1, chunk), s1)
        return [self.band(a, b, q0, q1) for a, b in itertools.pairwise(edges) if b > a]

    def band(self, s0: float, s1: float, q0: float, q1: float, step: float = 0.5) -> NDArray[np.float64]:
        """Polygon covering s in [s0, s1], q in [q0, q1] (follows the path's curvature)."""
        ss = np.linspace(s0, s1, max(2, math.ceil((s1 - s0) / step) + 1))
        right = self.at(ss, q0)
        left = self.at(ss[::-1], q1)
        return np.concatenate([right, left], axis=0)


# --------------------------------------------------------------------------- segment content


@dataclass
class Content:
    """What segment builders produce: world objects, ground patches and on-path ground truth.

    ``mats`` is the material table of the world the content goes into (it says what is
    traversable).
    """

    mats: MaterialTable
    objects: list[WorldObject] = field(default_factory=list)
    ground: list[tuple[NDArray[np.float64], str]] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)

    def obj(self, o: WorldObject, *, on_path: bool = False, s_m: float = 0.0, seg: str = "") -> None:
        """Add a world object; ``on_path`` also records it as an obstacle with its ground truth."""
        self.objects.append(o)
        if on_path:
            trav = bool(self.mats.get(o.material).traversable) or o.kind == "curb"
            self.obstacles.append(Obstacle(o.polygon, o.material, trav, o.name, o.kind, s_m, seg))

    def patch(
        self,
        poly: NDArray[np.float64],
        material: str,
        *,
        name: str = "",
        s_m: float = 0.0,
        seg: str = "",
        pieces: list[NDArray[np.float64]] | None = None,
    ) -> None:
        """Paint a ground patch; with a ``name`` it is also recorded as a (traversable) obstacle."""
        # Long bands are painted piece by piece (a point-in-polygon test over a huge bbox is slow).
        for piece in pieces if pieces is not None else [poly]:
            self.ground.append((piece, material))
        if name:
            self.obstacles.append(Obstacle(poly, material, True, name, "ground", s_m, seg))

    def scenario(
        self, b: WorldBuilder, poses: NDArray[np.float64], segments: list[Segment], seed: int, name: str
    ) -> Scenario:
        """The scenario of this content on the ground of ``b`` (patches painted, then the objects
        added in order), the taught path along ``poses``, the obstacles in path order."""
        for poly, material in self.ground:
            b.paint_polygon(poly, material)
        for o in self.objects:
            b.add(o)
        taught = resample(poses[:, :2], TAUGHT_STEP)
        stoppers = [o.name for o in self.objects if o.kind == "stopper"]
        obstacles = sorted(self.obstacles, key=lambda o: o.s_m)
        return Scenario(b.build(), taught, segments, obstacles, int(seed), name, stoppers)


def spots(rng: np.random.Generator, s0: float, s1: float, n: int, min_gap: float) -> list[float]:
    """``n`` sorted positions in [s0, s1] at least ``min_gap`` apart (fewer if they do not fit)."""
    out: list[float] = []
    for _ in range(50 * n):
        if len(out) >= n:
            break
        s = float(rng.uniform(s0, s1))
        if all(abs(s - o) >= min_gap for o in out):
            out.append(s)
    return sorted(out)


def scatter(
    f: Frame, rng: np.random.Generator, s0: float, s1: float, n: int, q_min: float, q_max: float
) -> list[tuple[float, float]]:
    """``n`` random (s, q) points with s in [s0, s1] and |q| in [q_min, q_max] on either side."""
    s = rng.uniform(s0, s1, n)
    q = rng.uniform(q_min, q_max, n) * rng.choice([-1.0, 1.0], n)
    return list(zip(s.tolist(), q.tolist(), strict=True))


def clear_of_path(xy: NDArray[np.float64], path_xy: NDArray[np.float64], r: float) -> bool:
    """True when ``xy`` lies farther than ``r`` from every point of ``path_xy``."""
    return bool(np.min(np.hypot(path_xy[:, 0] - xy[0], path_xy[:, 1] - xy[1])) > r)


def resample(xy: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    """The polyline ``xy`` resampled at a uniform ``step`` (m) along its length."""
    d = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(d)])
    n = max(2, round(s[-1] / step) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)
