"""Region descriptors: what the local map says about the terrain under a region, as a small vector.

The query economy (docs/navigation.md, "Asking about a field once") rests on them: cells newly
found blocking next to an answered region inherit its answer when they look like it
(:func:`descriptor_distance`) and show no solid evidence (:func:`solid_evidence`), and a new
region whose nearest answered neighbours look like it reuses their answer (:class:`AnswerIndex`).

The features come from the costmap's layers over the region's cells (NaN where none has data):

===================  ===========================================================  ==========
feature              what                                                          scale
===================  ===========================================================  ==========
``height_p50``       median height of the cells' highest return above the ground  clearance
``height_p90``       its 90th percentile                                          clearance
``roughness_p50``    median roughness of the ground plane fit                     max_roughness
``solid_p50``        median solid factor (hits / (hits + passes) in the band)     solid_scale
``solid_p90``        its 90th percentile (solid evidence only, not distances)     solid_scale
===================  ===========================================================  ==========

Each feature is divided by its scale before distances are taken: the geometric thresholds of
the robot (``geometry.min_obstacle_height``, ``geometry.max_roughness``), so that a distance of
1 is a difference the geometric level itself would call decisive, and
for the solid factor ``SOLID_SCALE`` (0.29, the gap between the median solid factor of solid
objects and of vegetation on the real RELLIS-3D scan, single scan, the local map's layer:
person 0.567 against bush 0.276). Return
density is left out (it falls with range, so it says more about where the robot stood than
about the terrain); the intensity is not in the costmap.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap import Costmap

__all__ = [
    "DISTANCE_FEATURES",
    "FEATURES",
    "MIN_SOLID_RAYS",
    "SOLID_SCALE",
    "AnswerIndex",
    "IndexEntry",
    "RegionDescriptor",
    "descriptor_distance",
    "descriptor_scales",
    "region_descriptor",
    "solid_cells",
    "solid_evidence",
    "solid_values",
]

FEATURES = ("height_p50", "height_p90", "roughness_p50", "solid_p50", "solid_p90")
#: The features distances are taken over (``solid_p90`` serves the solid-evidence rule only:
#: over the few cells at the edge of what the LiDAR has seen it is mostly noise).
DISTANCE_FEATURES = FEATURES[:4]
_DIST = np.array([f in DISTANCE_FEATURES for f in FEATURES])
#: Scale of the solid factor in descriptor distances (see the module docstring).
SOLID_SCALE = 0.29
#: Rays (hits + pass-throughs, the costmap's ``observations``) below which a cell's solid factor
#: is not read: one or two rays that ended in the band read 1.0 whatever the cell holds. Three
#: is the floor the layer is judged at on RELLIS-3D (cells with at least 3 returns in the band).
MIN_SOLID_RAYS = 3.0
_SEVERITY = {"clear": 0, "caution": 1, "no-go": 2}


@dataclass(frozen=True)
class RegionDescriptor:
    """The feature vector of one region (``FEATURES``, NaN where no cell had data).

    Attributes:
        values: (6,) float64 features in their own units (m, or the unitless solid factor).
        cells: cells the descriptor was computed over.
    """

    values: NDArray[np.float64]
    cells: int

    def __getitem__(self, name: str) -> float:
        return float(self.values[FEATURES.index(name)])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready ``{feature: value or None, "cells": n}`` (logged with queries and reuses)."""
        out: dict[str, Any] = {
            k: (None if not np.isfinite(v) else round(float(v), 4))
            for k, v in zip(FEATURES, self.values, strict=True)
        }
        out["cells"] = int(self.cells)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RegionDescriptor:
        """The descriptor written by :meth:`to_dict`."""
        vals = [np.nan if data.get(k) is None else float(data[k]) for k in FEATURES]
        return cls(np.asarray(vals, dtype=np.float64), int(data.get("cells", 0)))


def _quantile(layer: NDArray[Any], mask: NDArray[np.bool_], q: float) -> float:
    if layer.shape != mask.shape:
        return float("nan")
    vals = np.asarray(layer[mask], dtype=np.float64)
    vals = vals[np.isfinite(vals)]
    return float(np.quantile(vals, q)) if vals.size else float("nan")


def solid_values(costmap: Costmap, i: NDArray[np.intp], j: NDArray[np.intp]) -> NDArray[np.float64]:
    """The costmap's solid factor at cells (i, j), NaN where fewer than :data:`MIN_SOLID_RAYS`
    rays reached the cell (the values as they are when the costmap has no ``observations``)."""
    sf = np.asarray(costmap.solid_factor[i, j], dtype=np.float64)
    if costmap.observations.shape == costmap.solid_factor.shape:
        sf[costmap.observations[i, j] < MIN_SOLID_RAYS] = np.nan
    return sf


def region_descriptor(costmap: Costmap, mask: NDArray[np.bool_], *, min_cells: int = 3) -> RegionDescriptor:
    """The descriptor of the cells ``mask`` of ``costmap`` (see the module docstring).

    It describes what blocks: the lethal cells of ``mask`` when there are at least
    ``min_cells`` of them, else all of ``mask``.
    """
    mask = np.asarray(mask, dtype=bool)
    lethal = mask & costmap.lethal
    if int(lethal.sum()) >= min_cells:
        mask = lethal
    solid = (
        solid_values(costmap, *np.nonzero(mask)) if costmap.solid_factor.shape == mask.shape else np.zeros(0)
    )
    solid = solid[np.isfinite(solid)]
    sf50, sf90 = np.quantile(solid, [0.5, 0.9]) if solid.size else (np.nan, np.nan)
    vals = [
        _quantile(costmap.height, mask, 0.5),
        _quantile(costmap.height, mask, 0.9),
        _quantile(costmap.roughness, mask, 0.5),
        float(sf50),
        float(sf90),
    ]
    return RegionDescriptor(np.asarray(vals, dtype=np.float64), int(mask.sum()))


def descriptor_scales(cfg: Any) -> NDArray[np.float64]:
    """The feature scales of a ``PivotConfig`` (its geometric thresholds; see the module docstring)."""
    g = cfg.geometry
    h = float(g.min_obstacle_height)
    return np.asarray([h, h, float(g.max_roughness), SOLID_SCALE, SOLID_SCALE])


def descriptor_distance(a: RegionDescriptor, b: RegionDescriptor, scales: NDArray[np.float64]) -> float:
    """Root-mean-square scaled difference of two descriptors over the ``DISTANCE_FEATURES`` both have.

    A feature one of them has and the other lacks counts as a difference of 1 (not knowing is
    not looking alike); with no feature in common the distance is infinite.
    """
    da, db = (a.values / scales)[_DIST], (b.values / scales)[_DIST]
    fa, fb = np.isfinite(da), np.isfinite(db)
    both, one = fa & fb, fa ^ fb
    n = int(both.sum() + one.sum())
    if not both.any():
        return float("inf")
    sq = float(np.sum((da[both] - db[both]) ** 2) + one.sum())
    return float(np.sqrt(sq / n))


def solid_evidence(
    new: RegionDescriptor, answered: RegionDescriptor, *, solid_margin: float, height_margin_m: float
) -> str | None:
    """Why the cells ``new`` are evidence the answer about ``answered`` did not see, or None.

    Solid evidence is a solid factor above what the answered region held (90th percentiles,
    by more than ``solid_margin``), or a height step above it (90th percentile heights, by more
    than ``height_margin_m``): a rock or a log in the grass, a wall behind the brush. Where the
    answered region had no solid factor (no ray reached its band) any solid factor above
    ``solid_margin`` counts.
    """
    sf_new, sf_old = new["solid_p90"], answered["solid_p90"]
    if np.isfinite(sf_new):
        ref = sf_old if np.isfinite(sf_old) else 0.0
        if sf_new > ref + solid_margin:
            return f"solid factor {sf_new:.2f} above the answered region's {ref:.2f} + {solid_margin:.2f}"
    h_new, h_old = new["height_p90"], answered["height_p90"]
    if np.isfinite(h_new) and np.isfinite(h_old) and h_new > h_old + height_margin_m:
        return f"height {h_new:.2f} m above the answered region's {h_old:.2f} m + {height_margin_m:.2f} m"
    return None


def solid_cells(
    costmap: Costmap,
    cells: NDArray[np.bool_],
    answered: RegionDescriptor,
    *,
    solid_margin: float,
    height_margin_m: float,
    min_cells: int,
) -> NDArray[np.bool_]:
    """The cells of ``cells`` that are solid evidence against the answer about ``answered``.

    Cell by cell, so that a rock of a few cells in a field of new grass cells is not averaged
    away: a solid factor above the answered region's 90th percentile by more than
    ``solid_margin``, or a height above its 90th-percentile height by more than
    ``height_margin_m``, in 8-connected groups of at least ``min_cells`` (an object, not a
    stray cell). A solid factor counts only from :data:`MIN_SOLID_RAYS` rays on
    (:func:`solid_values`).
    """
    from pivot_nav.navigation.revision import groups_of_at_least

    out = np.zeros(costmap.shape, dtype=bool)
    i, j = np.nonzero(np.asarray(cells, dtype=bool))
    if i.size == 0:
        return out
    hit = np.zeros(i.size, dtype=bool)
    sf_ref = answered["solid_p90"]
    if costmap.solid_factor.shape == costmap.shape:
        ref = sf_ref if np.isfinite(sf_ref) else 0.0
        hit |= _above(solid_values(costmap, i, j), ref + solid_margin)
    h_ref = answered["height_p90"]
    if np.isfinite(h_ref) and costmap.height.shape == costmap.shape:
        hit |= _above(costmap.height[i, j], h_ref + height_margin_m)
    out[i[hit], j[hit]] = True
    return groups_of_at_least(out, int(min_cells))


def _above(values: NDArray[np.floating[Any]], threshold: float) -> NDArray[np.bool_]:
    """``values > threshold`` with NaN read as -1 (no evidence)."""
    return np.asarray(np.nan_to_num(values, nan=-1.0) > threshold, dtype=bool)


@dataclass
class IndexEntry:
    """One answered region in the :class:`AnswerIndex`."""

    region_id: str
    cls: str
    tau: float
    descriptor: RegionDescriptor
    run: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record (one line of ``descriptors.jsonl``)."""
        return {
            "region_id": self.region_id,
            "class": self.cls,
            "tau": float(self.tau),
            "descriptor": self.descriptor.to_dict(),
            "run": self.run,
        }


@dataclass
class Reuse:
    """A cache hit: the answer a new region takes from its answered neighbours."""

    cls: str
    tau: float
    reused_from: list[str]
    distances: list[float]


@dataclass
class AnswerIndex:
    """Descriptors of answered regions (this run's, and optionally earlier runs' of the same robot).

    :meth:`lookup` finds the ``k`` nearest answered regions; their answer is reused when all of
    them lie within ``max_distance``, all are clear or caution, they agree (one class), and none
    is held against solid evidence in the new region. The reused class is the most severe of
    theirs and the score the highest: never more permissive than any neighbour. A no-go or
    failed answer is never reused (and its region is never given a milder one): such a
    neighbour among the ``k`` makes the region be asked.

    Args:
        scales: feature scales (:func:`descriptor_scales`).
        k: neighbours that must agree.
        max_distance: descriptor distance within which a neighbour counts.
        solid_margin, height_margin_m: the :func:`solid_evidence` rule.
        path: a JSONL file of earlier runs' entries to read, and this run's to append (None: in memory).
        run: the run's name written with its entries.
    """

    scales: NDArray[np.float64]
    k: int = 3
    max_distance: float = 1.0
    solid_margin: float = SOLID_SCALE
    height_margin_m: float = 0.25
    path: Path | None = None
    run: str = ""
    entries: list[IndexEntry] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.path is not None and Path(self.path).is_file():
            self.entries.extend(self._read(Path(self.path)))

    @staticmethod
    def _read(path: Path) -> Iterable[IndexEntry]:
        for line in path.read_text(encoding="utf-8").splitlines():
            if not line.strip():
                continue
            try:
                d = json.loads(line)
                yield IndexEntry(
                    str(d["region_id"]), str(d["class"]), float(d["tau"]),
                    RegionDescriptor.from_dict(d["descriptor"]), str(d.get("run", "")),
                )  # fmt: skip
            except (KeyError, TypeError, ValueError, json.JSONDecodeError):
                continue  # a torn last line of an interrupted run

    def add(self, region_id: str, cls: str, tau: float, descriptor: RegionDescriptor) -> None:
        """Index an answer (asked, never reused or inherited: those add nothing new)."""
        entry = IndexEntry(region_id, cls, float(tau), descriptor, self.run)
        self.entries.append(entry)
        if self.path is not None:
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
            with Path(self.path).open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(entry.to_dict()) + "\n")

    def nearest(self, descriptor: RegionDescriptor) -> list[tuple[float, IndexEntry]]:
        """The ``k`` nearest entries with their distances, nearest first."""
        scored = [(descriptor_distance(descriptor, e.descriptor, self.scales), e) for e in self.entries]
        scored.sort(key=lambda de: de[0])
        return scored[: self.k]

    def lookup(self, descriptor: RegionDescriptor) -> Reuse | None:
        """The answer ``descriptor``'s region reuses, or None (ask)."""
        near = self.nearest(descriptor)
        if len(near) < self.k or any(d > self.max_distance for d, _ in near):
            return None
        classes = {e.cls for _, e in near}
        if not classes <= {"clear", "caution"} or len(classes) != 1:
            return None
        for _, e in near:
            if solid_evidence(
                descriptor, e.descriptor, solid_margin=self.solid_margin, height_margin_m=self.height_margin_m
            ):
                return None
        cls = max(classes, key=lambda c: _SEVERITY[c])
        return Reuse(
            cls=cls,
            tau=max(e.tau for _, e in near),
            reused_from=[
                f"{e.run}:{e.region_id}" if e.run and e.run != self.run else e.region_id for _, e in near
            ],
            distances=[float(d) for d, _ in near],
        )


def most_severe(classes: Sequence[str]) -> str:
    """The most severe of assessment classes (clear < caution < no-go)."""
    return max(classes, key=lambda c: _SEVERITY.get(c, 2))
