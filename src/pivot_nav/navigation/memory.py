"""The semantic memory: assessed regions kept in the odometry frame while they are in view.

A region already assessed (or being assessed) is not asked again: a new blocking region that
overlaps a remembered one by ``reuse_overlap`` of its cells is matched to it, and what is newly
seen of it extends it. A region out of every new costmap is forgotten (its answer was for what
the robot saw then); a region whose answer is still in flight is kept until the answer is in.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from pivot_nav.costmap import Costmap
from pivot_nav.navigation.records import AssessClass, AssessmentRecord
from pivot_nav.navigation.roi import cells_of, mask_of

__all__ = ["SemanticMemory"]


class SemanticMemory:
    """Remembered assessments (answered and pending), in the odometry frame.

    Args:
        reuse_overlap: fraction of a new region inside a remembered one that matches it.
    """

    def __init__(self, *, reuse_overlap: float) -> None:
        self.reuse_overlap = float(reuse_overlap)
        self.records: list[AssessmentRecord] = []

    def __iter__(self) -> Iterator[AssessmentRecord]:
        return iter(self.records)

    def __len__(self) -> int:
        return len(self.records)

    def __bool__(self) -> bool:
        return bool(self.records)

    def add(self, rec: AssessmentRecord) -> None:
        """Remember a new region (pending or answered)."""
        self.records.append(rec)

    def remove(self, region_id: str) -> None:
        """Forget the region named ``region_id``."""
        self.records = [r for r in self.records if r.region_id != region_id]

    def get(self, region_id: str) -> AssessmentRecord | None:
        """The region named ``region_id`` (None when forgotten)."""
        return next((r for r in self.records if r.region_id == region_id), None)

    def match(self, costmap: Costmap, region_mask: NDArray[np.bool_]) -> AssessmentRecord | None:
        """The region holding the largest share of ``region_mask`` (None below ``reuse_overlap``)."""
        n = max(int(region_mask.sum()), 1)
        best, best_frac = None, 0.0
        for rec in self.records:
            frac = float((region_mask & mask_of(costmap, rec.cells_xy)).sum()) / n
            if frac > best_frac:
                best, best_frac = rec, frac
        return best if best is not None and best_frac >= self.reuse_overlap else None

    def covered(self, costmap: Costmap) -> NDArray[np.bool_]:
        """Cells of ``costmap`` inside any remembered region (answered or pending)."""
        out = np.zeros(costmap.shape, dtype=bool)
        for rec in self.records:
            out |= mask_of(costmap, rec.cells_xy)
        return out

    def stoppers(self) -> list[AssessmentRecord]:
        """Regions remembered as no-go, or whose assessment failed (never clear)."""
        return [r for r in self.records if r.failed or r.cls == AssessClass.NO_GO]

    def stoppers_in(self, costmap: Costmap, mask: NDArray[np.bool_]) -> list[AssessmentRecord]:
        """:meth:`stoppers` holding a cell of ``mask``."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != costmap.shape or not mask.any():
            return []
        return [r for r in self.stoppers() if (mask_of(costmap, r.cells_xy) & mask).any()]

    @staticmethod
    def extend(rec: AssessmentRecord, new_xy: NDArray[np.float64]) -> None:
        """Add newly seen cells (odom centres) to a region; they take its class."""
        if new_xy.size:
            rec.cells_xy = np.unique(np.concatenate([rec.cells_xy, new_xy]), axis=0)

    def forget_out_of_view(self, costmap: Costmap) -> None:
        """Drop answered regions with no cell on ``costmap`` ("not asked again while in view")."""
        self.records = [r for r in self.records if r.pending or cells_of(costmap, r.cells_xy)[0].size]

    def answered(self) -> list[AssessmentRecord]:
        """The regions whose answers are in."""
        return [r for r in self.records if not r.pending]
