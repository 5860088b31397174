"""Asking about a field once: region descriptors, answer propagation and the descriptor cache.

Unit tier: synthetic local maps whose layers (height above ground, roughness, solid factor) are
written cell by cell, so each rule is checked against the numbers it reads.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.costmap import Costmap
from pivot_nav.navigation import AssessmentRecord
from pivot_nav.navigation.descriptor import (
    AnswerIndex,
    RegionDescriptor,
    descriptor_distance,
    descriptor_scales,
    region_descriptor,
    solid_cells,
)
from pivot_nav.navigation.memory import SemanticMemory
from pivot_nav.navigation.semantic_level import SemanticLevel

RES = 0.2


def _map() -> Costmap:
    """A 20 x 6 m field: every cell lethal tall grass (0.6 m above ground, solid factor 0.1)."""
    cm = Costmap.empty(size_x=20.0, size_y=6.0, resolution=RES, center=(10.0, 0.0), cost=1.0)
    rng = np.random.default_rng(7)
    shape = cm.shape
    cm.lethal[:] = True
    cm.unknown[:] = False
    cm.height = (0.6 + 0.03 * rng.standard_normal(shape)).astype(np.float32)
    cm.roughness = (0.03 + 0.005 * rng.standard_normal(shape)).astype(np.float32)
    cm.solid_factor = np.clip(0.1 + 0.03 * rng.standard_normal(shape), 0, 1).astype(np.float32)
    cm.observations = np.full(shape, 20.0, np.float32)
    return cm


def _box(cm: Costmap, x0: float, x1: float, y0: float = -1.0, y1: float = 1.0) -> np.ndarray:
    xs, ys = cm.cell_centers()
    return (xs >= x0) & (xs < x1) & (ys >= y0) & (ys < y1)


def _level(*sets: str) -> SemanticLevel:
    from pivot_nav.navigation.roi import RoiGeometry
    from pivot_nav.planning import TaughtPath

    cfg = apply_overrides(PivotConfig(), list(sets))
    path = TaughtPath.from_points(np.column_stack([np.linspace(0.0, 20.0, 81), np.zeros(81)]))
    geometry = RoiGeometry.from_config(path, cfg)
    return SemanticLevel(None, SemanticMemory(reuse_overlap=0.3), geometry, cfg, lambda *a, **k: None)  # type: ignore[arg-type]


def _answered(cm: Costmap, mask: np.ndarray, cls: str = "caution", tau: float = 0.4) -> AssessmentRecord:
    i, j = np.nonzero(mask)
    xy = cm.cell_to_world(i, j)
    return AssessmentRecord(
        region_id="r1", cls=cls, tau=tau, cells_xy=xy, resolution=RES,
        polygon=np.array([[2.0, -1.0], [6.0, -1.0], [6.0, 1.0], [2.0, 1.0]]),
        lethal_then_xy=xy, descriptor=region_descriptor(cm, mask), asked_xy=xy,
    )  # fmt: skip


def test_descriptor_reads_the_layers_and_is_logged_as_json() -> None:
    cm = _map()
    d = region_descriptor(cm, _box(cm, 2.0, 6.0))
    assert d["height_p50"] == pytest.approx(0.6, abs=0.01)
    assert d["solid_p50"] == pytest.approx(0.1, abs=0.01)
    assert d.cells == 20 * 10
    back = RegionDescriptor.from_dict(json.loads(json.dumps(d.to_dict())))
    assert np.allclose(back.values, d.values, atol=1e-4)
    # A region with no ray layers (a single-scan map without them): NaN, never a guess.
    bare = Costmap.empty(size_x=4.0, size_y=4.0, resolution=RES, center=(0.0, 0.0))
    assert np.isnan(region_descriptor(bare, np.ones(bare.shape, bool))["solid_p50"])


def test_distance_is_in_units_of_the_geometric_thresholds() -> None:
    scales = descriptor_scales(PivotConfig())
    a = RegionDescriptor(np.array([0.60, 0.65, 0.03, 0.10, 0.15]), 10)
    b = RegionDescriptor(np.array([0.60, 0.65, 0.03, 0.10, 0.15]), 10)
    assert descriptor_distance(a, b, scales) == 0.0
    # 0.25 m higher on both height features (one clearance each) out of four features: RMS sqrt(2/4).
    c = RegionDescriptor(np.array([0.85, 0.90, 0.03, 0.10, 0.15]), 10)
    assert descriptor_distance(a, c, scales) == pytest.approx(np.sqrt(0.5))
    # A feature one side lacks counts as a difference of one; nothing in common: infinitely far.
    d = RegionDescriptor(np.array([0.60, 0.65, 0.03, np.nan, 0.15]), 10)
    assert descriptor_distance(a, d, scales) == pytest.approx(0.5)
    none = RegionDescriptor(np.full(5, np.nan), 0)
    assert descriptor_distance(a, none, scales) == float("inf")


def test_propagation_carries_an_answer_over_more_of_the_same_grass() -> None:
    cm, level = _map(), _level()
    rec = _answered(cm, _box(cm, 2.0, 6.0))
    assert level.inherits(cm, rec, _box(cm, 6.0, 9.0))


def test_propagation_stops_at_a_rock_in_the_field() -> None:
    cm, level = _map(), _level()
    rec = _answered(cm, _box(cm, 2.0, 6.0))
    new = _box(cm, 6.0, 9.0)
    rock = _box(cm, 7.0, 7.4, -0.2, 0.2)  # 2 x 2 cells of solid returns, lower than the grass
    cm.solid_factor[rock], cm.height[rock] = 0.9, 0.45
    assert int(rock.sum()) == 4
    assert not level.inherits(cm, rec, new)
    # Found cell by cell (a group of the cells' own), not averaged away over the 150 new cells.
    got = solid_cells(cm, new, rec.descriptor, solid_margin=0.25, height_margin_m=0.25, min_cells=3)
    assert np.array_equal(got, rock)
    assert "solid" in (level._solid(cm, rec, new) or "")
    # Read from three rays on: the same cells reached by two rays each are no evidence.
    cm.observations[rock] = 2.0
    assert not solid_cells(cm, new, rec.descriptor, solid_margin=0.25, height_margin_m=1.0, min_cells=3).any()
    cm.observations[rock] = 3.0
    got = solid_cells(cm, new, rec.descriptor, solid_margin=0.25, height_margin_m=1.0, min_cells=3)
    assert np.array_equal(got, rock)


def test_propagation_stops_at_a_change_of_terrain_tall_grass_to_brush() -> None:
    cm, level = _map(), _level()
    rec = _answered(cm, _box(cm, 2.0, 6.0))
    brush = _box(cm, 6.0, 9.0)
    cm.height[brush], cm.solid_factor[brush] = 1.2, 0.18  # 1.2 m brush: a height step of 0.6 m
    assert not level.inherits(cm, rec, brush)
    assert "150 cells of solid evidence" in (level._solid(cm, rec, brush) or "")
    cm.solid_factor[brush] = 0.1  # the height step alone is enough
    assert "solid evidence" in (level._solid(cm, rec, brush) or "")
    # Denser, rougher ground at the same height is a different terrain by the descriptor alone.
    cm2 = _map()
    scrub = _box(cm2, 6.0, 9.0)
    cm2.roughness[scrub], cm2.solid_factor[scrub] = 0.22, 0.35  # over twice max_roughness
    assert level._solid(cm2, rec, scrub) is None
    assert descriptor_distance(region_descriptor(cm2, scrub), rec.descriptor, level.scales) > 1.0
    assert not level.inherits(cm2, rec, scrub)


def test_propagation_reaches_only_max_m_from_what_was_shown_and_can_be_switched_off() -> None:
    cm = _map()
    rec = _answered(cm, _box(cm, 2.0, 6.0))
    near, far = _box(cm, 6.0, 9.0), _box(cm, 6.0, 17.0)
    assert _level().inherits(cm, rec, near)
    assert not _level().inherits(cm, rec, far)  # 11 m from the shown cells: beyond 10 m
    assert _level("navigation.propagate.max_m=12").inherits(cm, rec, far)
    assert not _level("navigation.propagate.enabled=false").inherits(cm, rec, near)


def test_no_go_and_failed_answers_never_propagate() -> None:
    cm, level = _map(), _level()
    for cls, failed in (("no-go", False), ("caution", True)):
        rec = _answered(cm, _box(cm, 2.0, 6.0), cls=cls)
        rec.failed = failed
        assert not level.inherits(cm, rec, _box(cm, 6.0, 9.0))


def _index(tmp: Path | None = None, **kw: object) -> AnswerIndex:
    return AnswerIndex(descriptor_scales(PivotConfig()), path=tmp, run="this", **kw)  # type: ignore[arg-type]


GRASS = RegionDescriptor(np.array([0.60, 0.70, 0.03, 0.10, 0.15]), 50)


def _near(dh: float, sf: float = 0.10) -> RegionDescriptor:
    return RegionDescriptor(np.array([0.60 + dh, 0.70 + dh, 0.03, sf, sf + 0.05]), 50)


def test_cache_hit_takes_the_most_severe_neighbour_and_the_highest_score() -> None:
    idx = _index()
    for k, (dh, tau) in enumerate([(0.00, 0.31), (0.02, 0.42), (-0.02, 0.36)]):
        idx.add(f"r{k}", "caution", tau, _near(dh))
    hit = idx.lookup(GRASS)
    assert hit is not None and hit.cls == "caution" and hit.tau == pytest.approx(0.42)
    assert sorted(hit.reused_from) == ["r0", "r1", "r2"]
    assert all(d < 1.0 for d in hit.distances)


def test_cache_miss_on_new_terrain_disagreement_no_go_and_solid_evidence() -> None:
    idx = _index()
    for k in range(3):
        idx.add(f"r{k}", "clear", 0.2, _near(0.01 * k))
    # New terrain: brush 0.6 m taller than every answered region.
    assert idx.lookup(_near(0.6)) is None
    # The same grass, but with solid evidence its neighbours never had.
    assert idx.lookup(_near(0.0, sf=0.6)) is None
    # Too few answered neighbours.
    assert _index().lookup(GRASS) is None
    # Neighbours that disagree (clear and caution), or a no-go among them: ask.
    mixed = _index()
    for k, cls in enumerate(["clear", "caution", "clear"]):
        mixed.add(f"m{k}", cls, 0.3, _near(0.01 * k))
    assert mixed.lookup(GRASS) is None
    nogo = _index()
    for k, cls in enumerate(["caution", "no-go", "caution"]):
        nogo.add(f"n{k}", cls, 0.5, _near(0.01 * k))
    assert nogo.lookup(GRASS) is None


def test_cache_across_runs_reads_earlier_entries_and_survives_a_torn_line(tmp_path: Path) -> None:
    path = tmp_path / "descriptors.jsonl"
    first = AnswerIndex(descriptor_scales(PivotConfig()), path=path, run="day1")
    for k in range(3):
        first.add(f"r{k}", "caution", 0.4, _near(0.01 * k))
    with path.open("a", encoding="utf-8") as fh:
        fh.write('{"region_id": "r9", "class": "cle')  # a run killed mid-write
    second = AnswerIndex(descriptor_scales(PivotConfig()), path=path, run="day2")
    hit = second.lookup(GRASS)
    assert hit is not None and hit.reused_from[0].startswith("day1:")
    assert len(second.entries) == 3


def test_cells_answered_without_being_shown_are_new_evidence_within_relook_m() -> None:
    from pivot_nav.navigation.revision import fresh_lethal, revise_costmap

    cm = _map()
    shown = _box(cm, 2.0, 6.0)
    rec = _answered(cm, shown, cls="clear", tau=0.2)
    inherited = _box(cm, 6.0, 9.0)
    level = _level()
    level._inherit(_Scene(cm), rec, inherited, why="test")
    assert rec.inherited_lethal_xy is not None and len(rec.inherited_lethal_xy) >= int(inherited.sum())
    # Far from the robot (at x = 0) the inherited cells count as seen and are lifted ...
    far = (0.0, 0.0, 6.0)
    assert not fresh_lethal(cm, rec, relook=far).any()
    assert not revise_costmap(cm, [rec], reexamine=True, relook=far)[0].lethal[inherited].any()
    # ... within 6 m of the robot (now at x = 4) they are new evidence: lethal until asked about.
    near = (4.0, 0.0, 6.0)
    fresh = fresh_lethal(cm, rec, relook=near)
    xs = cm.cell_to_world(*np.nonzero(fresh))[:, 0]
    assert fresh.any() and (xs >= 6.0).all() and (xs <= 10.0).all()
    assert revise_costmap(cm, [rec], reexamine=True, relook=near)[0].lethal[fresh].all()
    # The cells its own query was shown are never re-asked for being near.
    assert not (fresh & shown).any()


class _Scene:
    def __init__(self, cm: Costmap) -> None:
        self.geometric, self.t, self.pose = cm, 0.0, (0.0, 0.0, 0.0)


def test_reuse_reach_follows_propagation_unless_set() -> None:
    """semantic.reuse.max_distance defaults to navigation.propagate.max_distance (one rule for
    both); set, it is its own."""
    assert _level().index is not None and _level().index.max_distance == 1.0
    level = _level("navigation.propagate.max_distance=0.6")
    assert level.index is not None and level.index.max_distance == 0.6
    level = _level("navigation.propagate.max_distance=0.6", "semantic.reuse.max_distance=1.4")
    assert level.index is not None and level.index.max_distance == 1.4
