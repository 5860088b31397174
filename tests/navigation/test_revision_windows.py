"""The revision rules computed on windows (the region's bounding box) give the cells the
whole-grid definitions give: random maps, regions, snapshots and robot positions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from pivot_nav.costmap import Costmap
from pivot_nav.navigation import AssessmentRecord
from pivot_nav.navigation.descriptor import RegionDescriptor, solid_cells
from pivot_nav.navigation.revision import fresh_lethal, groups_of_at_least, near_mask
from pivot_nav.navigation.roi import mask_of

EIGHT = np.ones((3, 3), bool)


def _groups_whole(mask: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or not mask.any():
        return mask
    labels, count = ndimage.label(mask, structure=EIGHT)
    keep = np.bincount(labels.ravel(), minlength=count + 1) >= n
    keep[0] = False
    return keep[labels]


def _near_whole(cm: Costmap, xy: np.ndarray) -> np.ndarray:
    return ndimage.binary_dilation(mask_of(cm, xy), structure=EIGHT)


def _fresh_whole(cm: Costmap, rec: AssessmentRecord, n: int, relook: tuple[float, float, float] | None):
    seen = _near_whole(cm, rec.lethal_then_xy)
    inh = rec.inherited_lethal_xy
    if inh is not None and inh.shape[0]:
        if relook is not None:
            inh = inh[np.hypot(inh[:, 0] - relook[0], inh[:, 1] - relook[1]) > relook[2]]
        seen |= _near_whole(cm, inh)
    return _groups_whole(mask_of(cm, rec.cells_xy) & cm.lethal & ~seen, n)


def _world(rng: np.random.Generator) -> Costmap:
    cm = Costmap.empty(size_x=12.0, size_y=8.0, resolution=0.2, center=(6.0, 0.0), cost=0.2)
    blobs = ndimage.binary_dilation(rng.random(cm.shape) < 0.03, structure=EIGHT, iterations=1)
    cm.lethal[:] = blobs & (rng.random(cm.shape) < 0.8)
    height = np.where(rng.random(cm.shape) < 0.1, np.nan, rng.uniform(0.0, 1.2, cm.shape))
    solid = np.where(rng.random(cm.shape) < 0.3, np.nan, rng.uniform(0.0, 0.8, cm.shape))
    cm.height, cm.solid_factor = height.astype(np.float32), solid.astype(np.float32)
    cm.observations = rng.uniform(0.0, 12.0, cm.shape).astype(np.float32)
    return cm


def _points(cm: Costmap, mask: np.ndarray, rng: np.random.Generator, jitter: float) -> np.ndarray:
    i, j = np.nonzero(mask)
    return cm.cell_to_world(i, j) + rng.uniform(-jitter, jitter, (i.size, 2))


@pytest.mark.parametrize("seed", range(40))
def test_fresh_lethal_and_groups_on_windows_equal_the_whole_grid(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cm = _world(rng)
    h, w = cm.shape
    i0, j0 = rng.integers(0, h - 5), rng.integers(0, w - 5)
    region = np.zeros(cm.shape, bool)
    region[i0 : i0 + rng.integers(3, 20), j0 : j0 + rng.integers(3, 30)] = True
    # The snapshot: some of today's lethal cells (one cell over, as two maps do), some elsewhere.
    then = region & cm.lethal & (rng.random(cm.shape) < 0.5)
    inherited = region & cm.lethal & (rng.random(cm.shape) < 0.3)
    rec = AssessmentRecord(
        region_id="r1", cls=["clear", "caution"][seed % 2], tau=0.3,
        cells_xy=_points(cm, region, rng, 0.05), resolution=0.2,
        polygon=np.zeros((4, 2)), lethal_then_xy=_points(cm, then, rng, 0.15),
        inherited_lethal_xy=_points(cm, inherited, rng, 0.05) if seed % 3 else None,
    )  # fmt: skip
    relook = None if seed % 4 == 0 else (float(rng.uniform(0, 12)), float(rng.uniform(-4, 4)), 3.0)
    n = int(rng.integers(1, 5))
    got = fresh_lethal(cm, rec, min_cells=n, relook=relook)
    want = _fresh_whole(cm, rec, n, relook)
    assert got.shape == cm.shape and np.array_equal(got, want)
    assert np.array_equal(near_mask(cm, rec.lethal_then_xy), _near_whole(cm, rec.lethal_then_xy))
    mask = cm.lethal & (rng.random(cm.shape) < 0.7)
    assert np.array_equal(groups_of_at_least(mask, n), _groups_whole(mask, n))
    solid_p90 = float(rng.uniform(0.0, 0.4)) if seed % 5 else float("nan")
    d = RegionDescriptor(np.array([0.4, float(rng.uniform(0.2, 0.8)), 0.05, 0.1, solid_p90]), cells=10)
    whole = np.zeros(cm.shape, bool)
    ref = d["solid_p90"] if np.isfinite(d["solid_p90"]) else 0.0
    rayed = cm.observations >= 3 if cm.observations.shape == cm.shape else np.ones(cm.shape, bool)
    whole |= region & rayed & (np.nan_to_num(cm.solid_factor, nan=-1.0) > ref + 0.25)
    whole |= region & (np.nan_to_num(cm.height, nan=-1.0) > d["height_p90"] + 0.25)
    got_solid = solid_cells(cm, region, d, solid_margin=0.25, height_margin_m=0.25, min_cells=n)
    assert np.array_equal(got_solid, _groups_whole(whole, n))


def test_a_region_without_lethal_cells_has_no_fresh_evidence() -> None:
    cm = Costmap.empty(size_x=4.0, size_y=4.0, resolution=0.2, center=(2.0, 0.0), cost=0.2)
    rec = AssessmentRecord(
        region_id="r1", cls="clear", tau=0.3, cells_xy=np.array([[1.0, 0.1], [1.2, 0.1]]),
        resolution=0.2, polygon=np.zeros((4, 2)), lethal_then_xy=np.zeros((0, 2)),
    )  # fmt: skip
    assert not fresh_lethal(cm, rec).any()
    cm.lethal[cm.world_to_cell(np.array([[1.0, 0.1]]))] = True
    assert int(fresh_lethal(cm, rec).sum()) == 1
