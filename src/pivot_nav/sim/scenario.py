"""The task: the paper's 1277 m route (building, grass, woods, parking lot) and small test scenes.

Each segment is laid out in its own frame from its own seeded generator (so a segment looks the
same whether it is built alone or inside the full route) and then chained: every segment starts
and ends heading along +x. Obstacles on the path carry the ground truth the evaluation needs:
whether the robot could really drive through them. Stoppers (closed door, fallen branch,
manikin) are absent during the teach drive (:meth:`Scenario.teach_world`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config import PivotConfig
from pivot_nav.sim.errors import ScenarioError
from pivot_nav.sim.materials import MaterialTable
from pivot_nav.sim.world import World, WorldBuilder, WorldObject

__all__ = [
    "SEGMENTS",
    "TEST_KINDS",
    "Obstacle",
    "Scenario",
    "Segment",
    "make_route",
    "make_test_scenario",
]

SEGMENTS: dict[str, float] = {"building": 319.0, "grass": 221.0, "woods": 356.0, "parking-lot": 381.0}
"""Route segments and their lengths (m), in driving order (paper section IV-C)."""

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
)
"""Kinds accepted by :func:`make_test_scenario`."""

_MIXED = ("asphalt", "gravel", "short-grass", "tall-grass", "mud", "leaf-litter", "brush", "snow", "concrete")

_PATH_STEP = 0.1
_TAUGHT_STEP = 0.25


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

    def segment_at(self, s: float) -> Segment:
        """The segment containing path length ``s``."""
        for seg in self.segments:
            if seg.start_m <= s < seg.end_m:
                return seg
        return self.segments[-1] if s >= self.segments[-1].start_m else self.segments[0]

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


def _turtle(commands: list[tuple[str, float, float]], step: float = _PATH_STEP) -> NDArray[np.float64]:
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


def _fit(commands: list[tuple[str, float, float]], total: float) -> list[tuple[str, float, float]]:
    """Append the final straight that makes the commands exactly ``total`` long."""
    used = sum(a if k == "S" else abs(a) * b for k, a, b in commands)
    if used >= total - 5.0:
        raise ScenarioError(f"segment layout of {used:.1f} m does not fit in {total} m")
    return [*commands, ("S", total - used, 0.0)]


def _layout(name: str, rng: np.random.Generator) -> list[tuple[str, float, float]]:
    u = rng.uniform
    total = SEGMENTS[name]
    if name == "building":
        r = u(5.0, 7.0)
        cmds = [("S", u(55, 75), 0.0), ("A", math.pi / 2, r), ("S", u(22, 30), 0.0), ("A", -math.pi / 2, r)]
        cmds += [("S", u(60, 80), 0.0), ("A", -math.pi / 2, r), ("S", u(22, 30), 0.0), ("A", math.pi / 2, r)]
    elif name == "grass":
        r, a = u(35, 45), u(0.25, 0.4)
        cmds = [("S", u(15, 30), 0.0), ("A", a, r), ("A", -2 * a, r), ("A", a, r)]
    elif name == "woods":
        cmds = [("S", u(8, 15), 0.0)]
        for _ in range(3):
            r, a = u(18, 28), u(0.3, 0.5)
            cmds += [("A", a, r), ("S", u(10, 20), 0.0), ("A", -2 * a, r), ("S", u(10, 20), 0.0), ("A", a, r)]
    else:
        r = u(7.0, 9.0)
        cmds = [("S", u(60, 80), 0.0), ("A", math.pi / 2, r), ("S", u(18, 26), 0.0), ("A", -math.pi / 2, r)]
        cmds += [
            ("S", u(100, 130), 0.0),
            ("A", -math.pi / 2, r),
            ("S", u(18, 26), 0.0),
            ("A", math.pi / 2, r),
        ]
    return _fit(cmds, total)


class _Frame:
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
class _Content:
    objects: list[WorldObject] = field(default_factory=list)
    ground: list[tuple[NDArray[np.float64], str]] = field(default_factory=list)
    obstacles: list[Obstacle] = field(default_factory=list)

    def obj(
        self, o: WorldObject, *, on_path: bool = False, s_m: float = 0.0, seg: str = "", mats: MaterialTable
    ) -> None:
        self.objects.append(o)
        if on_path:
            trav = bool(mats.get(o.material).traversable) or o.kind == "curb"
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
        # Long bands are painted piece by piece (a point-in-polygon test over a huge bbox is slow).
        for piece in pieces if pieces is not None else [poly]:
            self.ground.append((piece, material))
        if name:
            self.obstacles.append(Obstacle(poly, material, True, name, "ground", s_m, seg))


def _spots(rng: np.random.Generator, s0: float, s1: float, n: int, min_gap: float) -> list[float]:
    """``n`` sorted positions in [s0, s1] at least ``min_gap`` apart (fewer if they do not fit)."""
    out: list[float] = []
    for _ in range(50 * n):
        if len(out) >= n:
            break
        s = float(rng.uniform(s0, s1))
        if all(abs(s - o) >= min_gap for o in out):
            out.append(s)
    return sorted(out)


def _scatter(
    f: _Frame, rng: np.random.Generator, s0: float, s1: float, n: int, q_min: float, q_max: float
) -> list[tuple[float, float]]:
    s = rng.uniform(s0, s1, n)
    q = rng.uniform(q_min, q_max, n) * rng.choice([-1.0, 1.0], n)
    return list(zip(s.tolist(), q.tolist(), strict=True))


def _clear_of_path(xy: NDArray[np.float64], path_xy: NDArray[np.float64], r: float) -> bool:
    return bool(np.min(np.hypot(path_xy[:, 0] - xy[0], path_xy[:, 1] - xy[1])) > r)


def _building(f: _Frame, rng: np.random.Generator, c: _Content, mats: MaterialTable) -> None:
    s0, s1 = f.s[0], f.s[-1]
    seg = "building"
    c.patch(f.band(s0, s1, -1.6, 1.6), "concrete", pieces=f.pieces(s0, s1, -1.6, 1.6))
    k = 0
    # Walls beside the straights, with a perpendicular return at their end (building corners).
    for s in np.arange(s0 + 8.0, s1 - 20.0, 35.0):
        if abs(f.heading(s + 12) - f.heading(s)) > 0.05:
            continue
        side = float(rng.choice([-1.0, 1.0]))
        q = side * rng.uniform(3.5, 5.5)
        length = rng.uniform(12, 25)
        a, b = f.at(s, q)[0], f.at(s + length, q)[0]
        c.obj(
            WorldObject.segment(f"wall-{k}", "building-wall", tuple(a), tuple(b), 0.3, top=6.0, kind="wall"),
            mats=mats,
        )
        out = f.at(s + length, q + side * rng.uniform(5, 10))[0]
        c.obj(
            WorldObject.segment(
                f"wall-{k}b", "building-wall", tuple(b), tuple(out), 0.3, top=6.0, kind="wall"
            ),
            mats=mats,
        )
        k += 1
    # One narrow passage between two walls.
    sg = float(rng.uniform(s0 + 30, s0 + 50))
    half = rng.uniform(1.5, 1.8)
    for side in (-1.0, 1.0):
        a, b = f.at(sg, side * (half + 0.15))[0], f.at(sg + rng.uniform(8, 12), side * (half + 0.15))[0]
        c.obj(
            WorldObject.segment(
                f"gap-wall-{int(side)}", "building-wall", tuple(a), tuple(b), 0.3, top=4.0, kind="wall"
            ),
            mats=mats,
        )
    # Bushes beside the path.
    for j, (s, q) in enumerate(_scatter(f, rng, s0 + 5, s1 - 5, 10, 2.6, 3.5)):
        xy = f.at(s, q)[0]
        r = rng.uniform(0.6, 1.0)
        if _clear_of_path(xy, f.poses[:, :2], r + 1.5):
            c.obj(
                WorldObject.circle(
                    f"bush-{j}",
                    "brush",
                    tuple(xy),
                    r,
                    top=rng.uniform(0.8, 1.4),
                    density=rng.uniform(0.7, 1.0),
                    kind="vegetation",
                ),
                mats=mats,
            )

    # Service passages between two walls, placed on straights away from the first passage: two
    # are overgrown by a hedge (traversable brush that geometry reads as a wall) and one holds
    # the manikin, too narrow to pass it (a real stopper).
    def passage(s: float, length: float, half: float, tag: str) -> None:
        # Two building walls along the way, each with a return at the entrance reaching past the
        # planning corridor, so the passage is the only way through.
        for side in (-1.0, 1.0):
            a, b = f.at(s, side * (half + 0.15))[0], f.at(s + length, side * (half + 0.15))[0]
            out = f.at(s, side * (half + 4.0))[0]
            for k, (p0, p1) in enumerate(((a, b), (a, out))):
                c.obj(
                    WorldObject.segment(
                        f"{tag}-wall-{int(side)}-{k}",
                        "building-wall",
                        tuple(p0),
                        tuple(p1),
                        0.3,
                        top=3.0,
                        kind="wall",
                    ),
                    mats=mats,
                )

    spots: list[float] = []
    for _ in range(400):
        if len(spots) == 3:
            break
        s = float(rng.uniform(s0 + 60, s1 - 25))
        straight = abs(f.heading(s + 8.0) - f.heading(s)) < 0.02
        if straight and abs(s - sg) > 25 and all(abs(s - o) > 25 for o in spots):
            spots.append(s)
    spots.sort()
    manikin_at = int(rng.integers(len(spots))) if spots else -1
    for n, sp in enumerate(spots):
        if n == manikin_at:
            passage(sp, 8.0, float(rng.uniform(1.2, 1.3)), "manikin-passage")
            sm = sp + float(rng.uniform(3.0, 5.0))
            xy = f.at(sm, rng.uniform(-0.2, 0.2))[0]
            c.obj(
                WorldObject.circle("manikin", "manikin", tuple(xy), 0.25, top=1.75, kind="stopper"),
                on_path=True,
                s_m=sm - 0.25,
                seg=seg,
                mats=mats,
            )
        else:
            passage(sp, 8.0, float(rng.uniform(1.5, 1.7)), f"hedge-passage-{n}")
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
                mats=mats,
            )


def _grass(f: _Frame, rng: np.random.Generator, c: _Content, mats: MaterialTable) -> None:
    s0, s1 = f.s[0], f.s[-1]
    seg = "grass"
    for k, s in enumerate(_spots(rng, s0 + 15, s1 - 15, int(rng.integers(3, 6)), 30.0)):
        length = rng.uniform(3, 8)
        width = rng.uniform(6, 14)
        qc = rng.uniform(-1.0, 1.0)
        poly = f.band(s, s + length, qc - width / 2, qc + width / 2)
        o = WorldObject(
            f"tall-grass-{k}",
            "tall-grass",
            poly,
            0.0,
            float(rng.uniform(0.6, 1.2)),
            float(rng.uniform(0.6, 1.0)),
            "vegetation",
        )
        c.obj(o, on_path=True, s_m=s, seg=seg, mats=mats)
    for j, (s, q) in enumerate(_scatter(f, rng, s0, s1, 12, 6.0, 18.0)):
        xy = f.at(s, q)[0]
        if _clear_of_path(xy, f.poses[:, :2], 5.0):
            c.obj(
                WorldObject.circle(
                    f"grass-tree-{j}",
                    "tree-trunk",
                    tuple(xy),
                    rng.uniform(0.15, 0.35),
                    top=rng.uniform(6, 10),
                    kind="tree",
                ),
                mats=mats,
            )


def _woods(f: _Frame, rng: np.random.Generator, c: _Content, mats: MaterialTable) -> None:
    s0, s1 = f.s[0], f.s[-1]
    seg = "woods"
    # Trees, keeping a corridor along the trail open.
    path_xy = f.poses[:: max(1, int(1.0 / _PATH_STEP)), :2]
    for j, (s, q) in enumerate(_scatter(f, rng, s0, s1, 420, 2.4, 18.0)):
        xy = f.at(s, q)[0]
        r = float(rng.uniform(0.12, 0.35))
        if _clear_of_path(xy, path_xy, r + 2.1):
            c.obj(
                WorldObject.circle(
                    f"tree-{j}",
                    "tree-trunk",
                    tuple(xy),
                    r,
                    top=float(rng.uniform(6, 12)),
                    kind="tree",
                    sides=10,
                ),
                mats=mats,
            )
    # A gravel trail over part of the segment and a mud patch on the path.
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
    stops = _spots(rng, s0 + 30, s1 - 20, 6, 25.0)
    rng.shuffle(stops)
    sm = stops[0]
    c.patch(f.band(sm, sm + rng.uniform(3, 6), -2.5, 2.5), "mud", name="mud-0", s_m=sm, seg=seg)
    # Undergrowth across the path.
    for k, s in enumerate(sorted(stops[1:4])):
        length, width = rng.uniform(2, 5), rng.uniform(5, 10)
        qc = rng.uniform(-1.0, 1.0)
        poly = f.band(s, s + length, qc - width / 2, qc + width / 2)
        o = WorldObject(
            f"undergrowth-{k}",
            "brush",
            poly,
            0.0,
            float(rng.uniform(0.5, 1.0)),
            float(rng.uniform(0.6, 1.0)),
            "vegetation",
        )
        c.obj(o, on_path=True, s_m=s, seg=seg, mats=mats)
    # A fence across the path with a closed door on it.
    sf = stops[4]
    door_half = rng.uniform(1.05, 1.25)
    for side in (-1.0, 1.0):
        a, b = f.at(sf, side * door_half)[0], f.at(sf, side * 15.0)[0]
        c.obj(
            WorldObject.segment(
                f"fence-{int(side)}", "fence", tuple(a), tuple(b), 0.08, top=1.6, kind="fence"
            ),
            mats=mats,
        )
    a, b = f.at(sf, -door_half)[0], f.at(sf, door_half)[0]
    c.obj(
        WorldObject.segment("door", "closed-door", tuple(a), tuple(b), 0.08, top=1.6, kind="stopper"),
        on_path=True,
        s_m=sf - 0.04,
        seg=seg,
        mats=mats,
    )
    # A fallen branch across the path.
    sb = stops[5]
    ang = rng.uniform(-0.35, 0.35)
    half = rng.uniform(2.0, 3.0)
    ctr = f.at(sb, 0.0)[0]
    th = f.heading(sb) + math.pi / 2 + ang
    a = (ctr[0] - half * math.cos(th), ctr[1] - half * math.sin(th))
    b = (ctr[0] + half * math.cos(th), ctr[1] + half * math.sin(th))
    br = WorldObject.segment(
        "branch",
        "fallen-branch",
        a,
        b,
        float(rng.uniform(0.2, 0.3)),
        top=float(rng.uniform(0.3, 0.4)),
        kind="stopper",
    )
    c.obj(br, on_path=True, s_m=sb - half * abs(math.sin(ang)) - 0.2, seg=seg, mats=mats)
    # Trees must not stand in the fence line's door or on the branch.
    keep = [
        o
        for o in c.objects
        if not (o.kind == "tree" and (_near(o, f.at(sf, 0.0)[0], 3.0) or _near(o, ctr, 3.5)))
    ]
    c.objects[:] = keep


def _near(o: WorldObject, xy: NDArray[np.float64], r: float) -> bool:
    return bool(np.hypot(*(o.polygon.mean(axis=0) - xy)) < r)


def _parking(f: _Frame, rng: np.random.Generator, c: _Content, mats: MaterialTable) -> None:
    s0, s1 = f.s[0], f.s[-1]
    seg = "parking-lot"
    # A curb across the path where it enters the lot, and curbs along the lot edges.
    sc = s0 + float(rng.uniform(4, 8))
    a, b = f.at(sc, -12.0)[0], f.at(sc, 12.0)[0]
    curb = WorldObject.segment(
        "curb-entry", "concrete", tuple(a), tuple(b), 0.2, top=float(rng.uniform(0.08, 0.14)), kind="curb"
    )
    c.obj(curb, on_path=True, s_m=sc - 0.1, seg=seg, mats=mats)
    for side in (-1.0, 1.0):
        for k, s in enumerate(np.arange(s0 + 15, s1 - 15, 30.0)):
            if abs(f.heading(s + 20) - f.heading(s)) > 0.05:
                continue
            a, b = f.at(s, side * 9.5)[0], f.at(s + 20, side * 9.5)[0]
            c.obj(
                WorldObject.segment(
                    f"curb-{int(side)}-{k}", "concrete", tuple(a), tuple(b), 0.2, top=0.15, kind="curb"
                ),
                mats=mats,
            )
    # Parked cars, nose to the path, in rows on both sides.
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
            c.obj(car, mats=mats)
            k += 1


_BUILDERS: dict[str, Callable[[_Frame, np.random.Generator, _Content, MaterialTable], None]] = {
    "building": _building,
    "grass": _grass,
    "woods": _woods,
    "parking-lot": _parking,
}
_GROUND = {
    "building": "short-grass",
    "grass": "short-grass",
    "woods": "leaf-litter",
    "parking-lot": "asphalt",
}
_RELIEF = {"building": 0.3, "grass": 0.8, "woods": 1.0, "parking-lot": 0.1}


def _segment_seed(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), 6, index]))


def make_route(seed: int, segment: str = "all", cfg: PivotConfig | None = None) -> Scenario:
    """The paper's route (or one segment of it), randomised from ``seed``.

    Args:
        seed: scenario seed; the same seed gives the same world for every method.
        segment: "all" or one of "building", "grass", "woods", "parking-lot".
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
    frames: list[tuple[str, _Frame]] = []
    origin = np.zeros(2)
    s_start = 0.0
    segments: list[Segment] = []
    content = _Content()
    x_edges: list[float] = []
    for name in chosen:
        rng = _segment_seed(seed, names.index(name))
        local = _turtle(_layout(name, rng))
        local[:, :2] += origin
        f = _Frame(local, s_start)
        _BUILDERS[name](f, rng, content, mats)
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
        ground_material=_GROUND[chosen[0]],
        materials=mats,
    )
    terrain_rng = _segment_seed(seed, 99)
    phases = terrain_rng.uniform(0, 2 * np.pi, 4)
    centers = [(x_edges[k] + x_edges[k + 1]) / 2 for k in range(len(chosen))]
    reliefs = [_RELIEF[n] for n in chosen]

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
        b.ground_mat[:, cols] = mats.id(_GROUND[name])
    for poly, material in content.ground:
        b.paint_polygon(poly, material)
    for o in content.objects:
        b.add(o)
    world = b.build()
    taught = _resample(poses[:, :2], _TAUGHT_STEP)
    stoppers = [o.name for o in content.objects if o.kind == "stopper"]
    obstacles = sorted(content.obstacles, key=lambda o: o.s_m)
    return Scenario(world, taught, segments, obstacles, int(seed), f"route-{segment}", stoppers)


def _resample(xy: NDArray[np.float64], step: float) -> NDArray[np.float64]:
    d = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(d)])
    n = max(2, round(s[-1] / step) + 1)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)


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
    (stoppers), or a ground material name ("asphalt", "mud", "gravel", ...) for plain ground.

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
    poses = _turtle(cmds)
    f = _Frame(poses)
    ground = {
        "tall-grass": "short-grass",
        "brush": "leaf-litter",
        "door": "leaf-litter",
        "branch": "leaf-litter",
        "wall": "concrete",
        "manikin": "concrete",
        "mixed": "asphalt",
    }.get(kind, kind)
    c = _Content()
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
            mats=mats,
        )

    if kind == "tall-grass":
        vegetation("tall-grass-0", "tall-grass", (4.0, 6.0), 5.0, (0.9, 1.1))
    elif kind == "brush":
        vegetation("undergrowth-0", "brush", (3.0, 5.0), 4.0, (0.7, 0.9))
    elif kind == "door":
        half = 1.15
        for side in (-1.0, 1.0):
            a, b = f.at(s, side * half)[0], f.at(s, side * 12.0)[0]
            c.obj(
                WorldObject.segment(
                    f"fence-{int(side)}", "fence", tuple(a), tuple(b), 0.08, top=1.6, kind="fence"
                ),
                mats=mats,
            )
        a, b = f.at(s, -half)[0], f.at(s, half)[0]
        c.obj(
            WorldObject.segment("door", "closed-door", tuple(a), tuple(b), 0.08, top=1.6, kind="stopper"),
            on_path=True,
            s_m=s - 0.04,
            seg=kind,
            mats=mats,
        )
    elif kind == "branch":
        a, b = f.at(s, -2.5)[0], f.at(s + rng.uniform(-0.5, 0.5), 2.5)[0]
        c.obj(
            WorldObject.segment(
                "branch", "fallen-branch", tuple(a), tuple(b), 0.25, top=0.35, kind="stopper"
            ),
            on_path=True,
            s_m=s - 0.7,
            seg=kind,
            mats=mats,
        )
    elif kind == "wall":
        a, b = f.at(s + 0.15, -10.0)[0], f.at(s + 0.15, 10.0)[0]
        c.obj(
            WorldObject.segment("wall", "building-wall", tuple(a), tuple(b), 0.3, top=3.0, kind="stopper"),
            on_path=True,
            s_m=s,
            seg=kind,
            mats=mats,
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
                c.obj(o, on_path=True, s_m=a, seg=kind, mats=mats)
            else:
                c.patch(f.band(a, a + step, -4.0, 4.0), name, name=f"{name}-{k}", s_m=a, seg=kind)
    elif kind == "manikin":
        c.obj(
            WorldObject.circle("manikin", "manikin", tuple(f.at(s, 0.0)[0]), 0.25, top=1.75, kind="stopper"),
            on_path=True,
            s_m=s - 0.25,
            seg=kind,
            mats=mats,
        )
    margin = 15.0
    lo, hi = poses[:, :2].min(axis=0) - margin, poses[:, :2].max(axis=0) + margin
    b = WorldBuilder(
        (lo[0], lo[1], hi[0], hi[1]), resolution=cfg.sim.cell_size, ground_material=ground, materials=mats
    )
    for poly, material in c.ground:
        b.paint_polygon(poly, material)
    for o in c.objects:
        b.add(o)
    world = b.build()
    taught = _resample(poses[:, :2], _TAUGHT_STEP)
    stoppers = [o.name for o in c.objects if o.kind == "stopper"]
    seg = Segment(kind, 0.0, float(f.s[-1]))
    return Scenario(world, taught, [seg], c.obstacles, int(seed), f"test-{kind}", stoppers)
