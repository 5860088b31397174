"""The semantic costmap (paper III-D): remembered assessments applied to each geometric costmap,
and the footprint test that says whether a plan is still safe on a new one."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.costmap import Costmap
from pivot_nav.navigation.records import SEVERITY, AssessClass, AssessmentRecord
from pivot_nav.navigation.roi import cells_of, disk, mask_of
from pivot_nav.transforms import pose_to_matrix

__all__ = [
    "FootprintCheck",
    "NearFieldMemory",
    "caution_ahead",
    "fresh_lethal",
    "groups_of_at_least",
    "near_mask",
    "plan_prefix",
    "revise_costmap",
    "semantic_costmap",
]


def near_mask(costmap: Costmap, xy: NDArray[np.float64] | None) -> NDArray[np.bool_]:
    """Cells of ``costmap`` within one cell of the points ``xy`` (two robot-centred maps do not
    share cell boundaries: the same obstacle falls one cell over)."""
    h, w = costmap.shape
    return _near_window(costmap, np.zeros((0, 2)) if xy is None else xy, (0, h, 0, w))


def fresh_lethal(
    geometric: Costmap,
    rec: AssessmentRecord,
    *,
    min_cells: int = 1,
    relook: tuple[float, float, float] | None = None,
) -> NDArray[np.bool_]:
    """Lethal cells of ``geometric`` inside a clear or caution region that were not lethal (within
    one cell) on the map its query was asked from: evidence its answer did not see. Only groups
    of at least ``min_cells`` touching cells count (an object, not a stray cell); empty for other
    classes and for a record without that snapshot.

    Lethal cells the answer covers without having been shown them (``inherited_lethal_xy``:
    propagated or reused) count as seen while farther than ``relook = (x, y, radius)`` from the
    robot and as new evidence within it; without ``relook`` they count as seen."""
    out = np.zeros(geometric.shape, dtype=bool)
    if rec.cls not in (AssessClass.CLEAR, AssessClass.CAUTION) or rec.lethal_then_xy is None or rec.failed:
        return out
    i, j = cells_of(geometric, rec.cells_xy)
    hit = geometric.lethal[i, j]
    if not hit.any():
        return out
    # Only the window round the region's lethal cells can change the answer (the map is
    # called for every remembered region on every tick: a whole-grid pass each is the cost).
    i, j = i[hit], j[hit]
    win = (int(i.min()), int(i.max()) + 1, int(j.min()), int(j.max()) + 1)
    seen = _near_window(geometric, rec.lethal_then_xy, win)
    inherited = rec.inherited_lethal_xy
    if inherited is not None and inherited.shape[0]:
        if relook is not None:
            x, y, r = relook
            inherited = inherited[np.hypot(inherited[:, 0] - x, inherited[:, 1] - y) > r]
        seen |= _near_window(geometric, inherited, win)
    keep = ~seen[i - win[0], j - win[2]]
    out[i[keep], j[keep]] = True
    return groups_of_at_least(out, min_cells)


def _near_window(
    costmap: Costmap, xy: NDArray[np.float64], win: tuple[int, int, int, int]
) -> NDArray[np.bool_]:
    """:func:`near_mask` of ``xy`` on the window ``(i0, i1, j0, j1)`` of ``costmap``'s grid only."""
    i0, i1, j0, j1 = win
    h, w = i1 - i0, j1 - j0
    if xy.shape[0] == 0:
        return np.zeros((h, w), dtype=bool)
    i, j = cells_of(costmap, xy)
    # The points' cells on the window and a one-cell border round it, then the 3 x 3 dilation.
    pad = np.zeros((h + 2, w + 2), dtype=bool)
    near = (i >= i0 - 1) & (i <= i1) & (j >= j0 - 1) & (j <= j1)
    pad[i[near] - i0 + 1, j[near] - j0 + 1] = True
    out = np.zeros((h, w), dtype=bool)
    for di in range(3):
        for dj in range(3):
            out |= pad[di : di + h, dj : dj + w]
    return out


def groups_of_at_least(mask: NDArray[np.bool_], n: int) -> NDArray[np.bool_]:
    """The cells of ``mask`` in 8-connected groups of at least ``n`` cells."""
    if n <= 1 or not mask.any():
        return mask
    # Labelled within the bounding box of the cells (the same groups: nothing outside it).
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    i0, i1, j0, j1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    labels, count = ndimage.label(mask[i0:i1, j0:j1], structure=np.ones((3, 3), bool))
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    keep = sizes >= n
    keep[0] = False
    out = np.zeros(mask.shape, dtype=bool)
    out[i0:i1, j0:j1] = keep[labels]
    return out


def revise_costmap(
    geometric: Costmap,
    records: Sequence[AssessmentRecord],
    *,
    clear_cost_scale: float = 1.0,
    caution_cost: float = 0.85,
    reexamine: bool = False,
    reexamine_min_cells: int = 1,
    relook: tuple[float, float, float] | None = None,
    solid_guard: tuple[float, float] | None = None,
) -> tuple[Costmap, NDArray[np.bool_]]:
    """Apply remembered assessments to a geometric costmap (semantic costmap of III-D).

    Inside each region: clear -> lethal off, cost ``clear_cost_scale * tau`` (never above the
    geometric cost of a non-lethal cell); caution -> lethal off, cost ``max(tau, caution_cost)``
    (never below the geometric cost); no-go -> the geometric lethal cells stay lethal even where
    a milder overlapping assessment would lift them; pending (answer in flight) -> unchanged.
    Unknown cells stay unknown. With ``solid_guard = (solid_margin, height_margin_m)`` a clear
    or caution answer never lifts lethal cells that are solid evidence against its descriptor
    (:func:`~pivot_nav.navigation.descriptor.solid_cells`). With ``reexamine``, a clear or
    caution region leaves alone the
    lethal cells its answer did not see (:func:`fresh_lethal`, with ``relook``): they stay lethal
    unless another answer, one that saw them, lifts them.

    Returns:
        (revised costmap, caution mask of the grid).
    """
    out = geometric.copy()
    caution = np.zeros(geometric.shape, dtype=bool)
    nogo = np.zeros(geometric.shape, dtype=bool)
    touched = False
    for rec in sorted(records, key=lambda r: SEVERITY.get(r.cls, 2)):
        if rec.pending:
            continue
        mask = mask_of(geometric, rec.cells_xy)
        if not mask.any():
            continue
        touched = True
        if reexamine and rec.cls in ("clear", "caution"):
            mask = mask & ~fresh_lethal(geometric, rec, min_cells=reexamine_min_cells, relook=relook)
        if solid_guard is not None and rec.cls in ("clear", "caution") and rec.descriptor is not None:
            # Never lift what shows solid evidence against what the answer was about (a wall
            # within the ROI margin of a hedge answered caution).
            from pivot_nav.navigation.descriptor import solid_cells

            margin, height_m = solid_guard
            mask = mask & ~solid_cells(
                geometric, mask & geometric.lethal, rec.descriptor, solid_margin=margin,
                height_margin_m=height_m, min_cells=reexamine_min_cells,
            )  # fmt: skip
        if rec.cls in ("clear", "caution"):
            clear = rec.cls == "clear"
            c = np.float32(
                np.clip(clear_cost_scale * rec.tau if clear else max(rec.tau, caution_cost), 0.0, 1.0)
            )
            lethal_cells = mask & geometric.lethal
            soft = mask & ~geometric.lethal
            out.cost[lethal_cells] = c
            out.cost[soft] = np.minimum(out.cost[soft], c) if clear else np.maximum(out.cost[soft], c)
            out.lethal[mask] = False
            out.inscribed[mask] = False
            caution[mask] = not clear
        else:
            nogo |= mask
    if nogo.any():
        back = nogo & geometric.lethal
        out.lethal[back] = True
        out.cost[back] = np.float32(1.0)
        caution[nogo] = False
    if touched:
        out.meta["semantic_regions"] = len(records)
    return out, caution


def semantic_costmap(
    geometric: Costmap,
    records: Sequence[AssessmentRecord],
    *,
    look_ahead: bool,
    clear_cost_scale: float = 1.0,
    caution_cost: float = 0.85,
    reexamine: bool = False,
    reexamine_min_cells: int = 1,
    relook: tuple[float, float, float] | None = None,
    solid_guard: tuple[float, float] | None = None,
) -> tuple[Costmap, NDArray[np.bool_] | None, NDArray[np.bool_] | None]:
    """The costmap the navigator plans on: :func:`revise_costmap` of the remembered regions.

    Looking ahead (``look_ahead``: ``navigation.query_ahead_m > 0``), a region whose answer is in
    flight is planned through at caution cost; the navigator holds ``hold_distance_m`` before
    it until the answer is in (the pending mask: its lethal cells that no traversable answer
    covers, i.e. only what the answer is needed for; a region asked again as it grew is
    driven through as its first answer said up to where that answer's ROI ended; with
    ``reexamine``, not over lethal cells that answer did not see). Without look-ahead a pending
    region changes nothing.

    Returns:
        (revised costmap, or ``geometric`` itself when nothing is remembered; caution mask of
        the caution answers, None when empty; pending mask, None when nothing is pending or
        without look-ahead).
    """
    if not records:
        return geometric, None, None
    pending_mask = None
    if look_ahead and any(r.pending for r in records):
        pending = np.zeros(geometric.shape, dtype=bool)
        for r in records:
            if r.pending:
                pending |= mask_of(geometric, r.cells_xy)
        # Only what the answer is needed for: lethal cells no traversable answer covers yet
        # (a region asked again keeps its first answer for what the VLM was shown then).
        answered = np.zeros(geometric.shape, dtype=bool)
        for r in records:
            if not r.pending and not r.failed and r.cls != AssessClass.NO_GO:
                seen = mask_of(geometric, r.cells_xy)
                if reexamine:
                    seen &= ~fresh_lethal(geometric, r, min_cells=reexamine_min_cells, relook=relook)
                answered |= seen
        pending_mask = pending & geometric.lethal & ~answered
        caution = AssessClass.CAUTION.value
        records = [replace(r, cls=caution, tau=caution_cost) if r.pending else r for r in records]
    out, caution_mask = revise_costmap(
        geometric, records, clear_cost_scale=clear_cost_scale, caution_cost=caution_cost,
        reexamine=reexamine, reexamine_min_cells=reexamine_min_cells, relook=relook,
        solid_guard=solid_guard,
    )  # fmt: skip
    return out, (caution_mask if caution_mask.any() else None), pending_mask


class FootprintCheck:
    """Whether points come within the planner's footprint inflation of a lethal cell.

    Args:
        inflation_m: the planner's inflation radius (m).
        unknown_is_lethal: unknown cells (and points off the map) count as lethal, as for the planner.
    """

    def __init__(self, inflation_m: float, *, unknown_is_lethal: bool = False) -> None:
        self.inflation_m = float(inflation_m)
        self.unknown_is_lethal = bool(unknown_is_lethal)
        self._offsets: dict[float, tuple[NDArray[np.int64], NDArray[np.int64]]] = {}

    def blocked(self, costmap: Costmap, xy: NDArray[np.float64]) -> bool:
        """Any point of ``xy`` within the inflation of a lethal (or lethal-unknown) cell."""
        lethal = costmap.lethal | costmap.unknown if self.unknown_is_lethal else costmap.lethal
        return self.touches(costmap, xy, lethal, off_map=self.unknown_is_lethal)

    def touches(
        self, costmap: Costmap, xy: NDArray[np.float64], mask: NDArray[np.bool_], *, off_map: bool = False
    ) -> bool:
        """Any point of ``xy`` within the inflation of a cell of ``mask`` (``off_map``: points off
        the grid count as touching)."""
        res = float(costmap.resolution)
        if res not in self._offsets:
            d = disk(self.inflation_m / res)
            r = d.shape[0] // 2
            di, dj = np.nonzero(d)
            self._offsets[res] = (di - r, dj - r)
        di, dj = self._offsets[res]
        i, j = costmap.world_to_cell(xy)
        inside = costmap.in_bounds(i, j)
        if not inside.all() and off_map:
            return True  # outside the map counts as unknown, as for the planner
        ii = i[inside][:, None] + di[None, :]
        jj = j[inside][:, None] + dj[None, :]
        h, w = costmap.shape
        ok = (ii >= 0) & (ii < h) & (jj >= 0) & (jj < w)
        return bool(mask[ii[ok], jj[ok]].any())


def plan_prefix(
    plan_xy: NDArray[np.float64], within_m: float, *, from_xy: Sequence[float] | None = None
) -> NDArray[np.float64]:
    """The points of a plan within ``within_m`` along it, from its start or, with ``from_xy``
    (the robot), from the plan point nearest to it: a plan kept over several ticks starts
    behind the robot, and what lies ahead is measured from where the robot is."""
    xy = np.asarray(plan_xy, dtype=np.float64).reshape(-1, 2)
    if xy.shape[0] == 0:
        return xy
    if from_xy is not None:
        k = int(np.argmin(np.hypot(xy[:, 0] - from_xy[0], xy[:, 1] - from_xy[1])))
        xy = np.concatenate([np.asarray(from_xy, dtype=np.float64)[None, :2], xy[k:]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    return xy[s <= within_m]


def caution_ahead(
    costmap: Costmap,
    caution: NDArray[np.bool_],
    plan_xy: NDArray[np.float64],
    *,
    within_m: float,
    from_xy: Sequence[float] | None = None,
) -> bool:
    """Whether the plan enters a caution cell within ``within_m`` ahead (of ``from_xy``, see
    :func:`plan_prefix`)."""
    ahead = plan_prefix(plan_xy, within_m, from_xy=from_xy)
    if ahead.shape[0] == 0:
        return False
    i, j = cells_of(costmap, ahead)
    return bool(i.size and caution[i, j].any())


class NearFieldMemory:
    """Lethal cells close to the sensor, kept from earlier scans (both levels' geometric map).

    A spinning LiDAR sees no ground within a few metres of itself (on a Warthog its lowest ring
    meets the ground about 2.3 m away). A low obstacle that has come that close (a fallen branch
    a few centimetres above the clearance band) is then seen by its top only, with no ground
    around it to compare with, and reads as raised ground: the single-scan map loses it just
    before the robot reaches it. A cell that was lethal in the previous map stays lethal while
    it is within ``radius_m`` of the sensor; farther out every scan decides afresh.

    Args:
        radius_m: the near field (m); 0 turns the memory off.
        keep_m: lethal cells this much beyond the near field are remembered for the next scan.
    """

    def __init__(self, radius_m: float, *, keep_m: float = 4.0) -> None:
        self.radius_m, self.keep_m = float(radius_m), float(keep_m)
        self._xy = np.zeros((0, 2))

    def reset(self) -> None:
        """Forget every cell (after a takeover: the robot was moved)."""
        self._xy = np.zeros((0, 2))

    def merge(self, costmap: Costmap, sensor_pose: object) -> Costmap:
        """``costmap`` with the remembered lethal cells of the near field added (a copy if any)."""
        if self.radius_m <= 0:
            return costmap
        arr = np.asarray(sensor_pose, dtype=np.float64)
        sensor = (arr if arr.shape == (4, 4) else pose_to_matrix(arr))[:2, 3]
        out = costmap
        if self._xy.shape[0]:
            near = self._xy[np.hypot(*(self._xy - sensor).T) <= self.radius_m]
            i, j = costmap.world_to_cell(near)
            ok = costmap.in_bounds(i, j)
            i, j = i[ok], j[ok]
            new = ~costmap.lethal[i, j]
            if new.any():
                out = costmap.copy()
                out.lethal[i[new], j[new]] = True
                out.cost[i[new], j[new]] = 1.0
                out.unknown[i[new], j[new]] = False
                out.meta["near_field_kept"] = int(new.sum())
        li, lj = np.nonzero(out.lethal)
        xy = out.cell_to_world(li, lj)
        self._xy = xy[np.hypot(*(xy - sensor).T) <= self.radius_m + self.keep_m]
        return out
