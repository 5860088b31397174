"""The semantic level: which regions to ask about, when, and what a known region seen again means.

On NoPath each blocking region becomes a query's ROI unless a remembered region matches it;
while driving, a region that would cut the corridor within ``query_ahead_m`` is asked about
early (at most ``max_inflight`` in flight). A remembered region that grew as the robot came
closer is asked again, once (the cells its answer was not shown are never cleared by it);
looking ahead, cells that block beside or behind a region still in flight are asked about at
once, once per such region, rather than after its answer. Lethal cells that appear inside a
region answered clear or caution, not lethal when it was asked, are asked about as new
evidence (``navigation.reexamine_cleared``; the old answer does not lift them).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.navigation.descriptor import (
    AnswerIndex,
    RegionDescriptor,
    descriptor_distance,
    descriptor_scales,
    region_descriptor,
    solid_cells,
    solid_evidence,
)
from pivot_nav.navigation.memory import SemanticMemory
from pivot_nav.navigation.queries import QueryDesk
from pivot_nav.navigation.records import AssessClass, AssessmentRecord, EventKind, NavStep, Pose2
from pivot_nav.navigation.revision import fresh_lethal, groups_of_at_least, near_mask, revise_costmap
from pivot_nav.navigation.roi import Blocked, RoiGeometry, has_blocking, mask_of, robot_frame_cloud

if TYPE_CHECKING:
    from pivot_nav.config import PivotConfig
    from pivot_nav.navigation.nominal import PlannerLike

__all__ = ["Scene", "SemanticLevel"]

LogFn = Callable[..., None]


class Scene:
    """The inputs of one tick that a query needs: the scan, the poses, the geometric map, the time."""

    def __init__(
        self, scan: PointCloud, pose: Pose2, sensor_pose: Any, p: float, geometric: Costmap, t: float
    ) -> None:
        self.scan, self.pose, self.sensor_pose, self.p, self.geometric, self.t = (
            scan, pose, sensor_pose, p, geometric, t,
        )  # fmt: skip
        self._cloud: PointCloud | None = None

    def cloud(self, lidar_height: float) -> PointCloud:
        """The scan in the robot frame (computed once per tick)."""
        if self._cloud is None:
            self._cloud = robot_frame_cloud(self.scan, self.sensor_pose, self.pose, lidar_height=lidar_height)
        return self._cloud


class SemanticLevel:
    """Regions, queries and the memory of one navigator.

    Args:
        desk: the queries in flight.
        memory: the remembered regions.
        geometry: the ROI rules.
        cfg: the configuration.
        log: the navigator's event logger ``log(t, kind, **data)``.
    """

    def __init__(
        self, desk: QueryDesk, memory: SemanticMemory, geometry: RoiGeometry, cfg: PivotConfig, log: LogFn
    ) -> None:
        self.desk, self.memory, self.geometry, self.cfg, self.nav = (
            desk,
            memory,
            geometry,
            cfg,
            cfg.navigation,
        )
        self._log = log
        self._ids = itertools.count(1)
        self.event_queries = 0
        self.corridor_asked = False
        self._asked_beside: set[str] = set()
        self.prop = cfg.navigation.propagate
        self.scales = descriptor_scales(cfg)
        reuse = cfg.semantic.reuse
        self.index: AnswerIndex | None = None
        if reuse.enabled:
            reach = self.prop.max_distance if reuse.max_distance is None else reuse.max_distance
            self.index = AnswerIndex(
                self.scales, k=reuse.k, max_distance=reach,
                solid_margin=self.prop.solid_margin, height_margin_m=self.prop.height_margin_m,
                path=_index_path(cfg) if reuse.across_runs else None, run=f"run-{time.time_ns()}",
            )  # fmt: skip
        self.propagated = 0
        self.reused = 0
        relook_m = self.prop.relook_m
        self.relook_m = float(cfg.calibration.lookahead_m if relook_m is None else relook_m)
        self.relook: tuple[float, float, float] | None = None
        #: (solid_margin, height_margin_m): no answer lifts cells of solid evidence against it.
        self.solid_guard = (self.prop.solid_margin, self.prop.height_margin_m)

    def at(self, pose: Pose2) -> None:
        """The robot is at ``pose`` this tick: cells answered without being shown lie within
        ``relook_m`` of it or not (:func:`~pivot_nav.navigation.revision.fresh_lethal`)."""
        self.relook = (float(pose[0]), float(pose[1]), self.relook_m)

    def end_event(self) -> None:
        """A planning failure is over (a plan was found, or a human took over): the next one gets
        its own query cap and its own look along the corridor."""
        self.event_queries = 0
        self.corridor_asked = False

    def last_look(self, scene: Scene, step: NavStep) -> tuple[list[AssessmentRecord], bool]:
        """The corridor's lethal regions (within the window) as :meth:`blocking` takes them, past
        the event's query cap, once per planning failure (empty after that); returns (records
        involved, whether the revised map changed: cells inherited an answer).

        The cap bounds the queries about what the search reports; this last look along the
        corridor, before a human is called, is what stands between the robot and a takeover (a
        query costs seconds, a takeover minutes).
        """
        if self.corridor_asked:
            return [], False
        cut = self.geometry.corridor_blocking(scene.p, scene.geometric)
        if cut is None:
            return [], False
        self.corridor_asked = True
        return self.blocking(scene, cut, step, capped=False)

    def blocking(
        self, scene: Scene, result: Blocked, step: NavStep, *, capped: bool = True
    ) -> tuple[list[AssessmentRecord], bool]:
        """The regions of a NoPath, asked about when new (``capped``: within the event's query
        cap, ``navigation.max_queries_per_event``); returns (records involved, map changed)."""
        involved: list[AssessmentRecord] = []
        changed = False
        for poly, mask in self._regions(scene, result):
            rec = self.memory.match(scene.geometric, mask)
            if rec is None:
                settled = self.settle(scene, poly, mask, step, purpose="stop")
                if settled is not None:
                    involved.append(settled)
                    changed = True
                    continue
                if capped and self.event_queries >= self.nav.max_queries_per_event:
                    continue
                rec = self.ask(scene, poly, mask, step, purpose="stop")
            else:
                grew, again = self.grow(rec, scene, poly, mask, step, purpose="stop")
                if not grew and again is None:
                    grew, again = self._recheck(scene, poly, mask, rec, step)
                changed |= grew
                rec = again or rec  # a re-asked region is waited for
            involved.append(rec)
        return involved, changed

    def _recheck(
        self,
        scene: Scene,
        poly: NDArray[np.float64],
        mask: NDArray[np.bool_],
        matched: AssessmentRecord,
        step: NavStep,
    ) -> tuple[bool, AssessmentRecord | None]:
        """A region matched to ``matched`` that still blocks with nothing new about it: the other
        answered regions it overlaps are looked at for new evidence, and blocking cells that no
        answer lifts (at the seams of overlapping regions) are asked about."""
        g = scene.geometric
        for other in list(self.memory):
            if other is matched or not self._answered_traversable(other):
                continue
            own = mask & mask_of(g, other.cells_xy)
            if own.any():
                grew, again = self.grow(other, scene, poly, own, step, purpose="stop")
                if grew or again is not None:
                    return grew, again
        if matched.pending or matched.failed or matched.cls == AssessClass.NO_GO:
            return False, None
        if self.event_queries >= self.nav.max_queries_per_event:
            return False, None
        revised, _ = revise_costmap(
            g, self.memory.records, clear_cost_scale=self.nav.clear_cost_scale,
            caution_cost=self.nav.caution_cost, reexamine=self.nav.reexamine_cleared,
            reexamine_min_cells=self.nav.reexamine_min_cells, relook=self.relook,
            solid_guard=self.solid_guard,
        )  # fmt: skip
        stuck = groups_of_at_least(mask & revised.lethal & g.lethal, self.nav.reexamine_min_cells)
        if not stuck.any():
            return False, None
        return False, self.ask(scene, poly, mask, step, purpose="stop", reasked=True,
                               why=f"blocking cells no answer lifts, in {matched.region_id}")  # fmt: skip

    def take_in(self, t_s: float) -> list[AssessmentRecord]:
        """Take in the answers that arrived by ``t_s`` (and log abandoned ones as ignored)."""
        for rid, waited in self.desk.late(t_s):
            self._log(t_s, EventKind.LATE_ANSWER, region_id=rid, waited_s=waited, why="a human took over")
        done = self.desk.poll(t_s)
        for rec in done:
            self._log(t_s, EventKind.QUERY, **rec.to_dict())
            if self.index is not None and not rec.failed and isinstance(rec.descriptor, RegionDescriptor):
                self.index.add(rec.region_id, rec.cls, rec.tau, rec.descriptor)
        return done

    def look_ahead(self, planner: PlannerLike, scene: Scene, costmap: Costmap, step: NavStep) -> None:
        """Ask now about a region that would cut the corridor within ``query_ahead_m`` (the time
        spent counts as planning in ``step``)."""
        t0 = time.perf_counter()
        self._look_ahead(planner, scene, costmap, step)
        step.timings_ms["plan"] += (time.perf_counter() - t0) * 1e3

    def _look_ahead(self, planner: PlannerLike, scene: Scene, costmap: Costmap, step: NavStep) -> None:
        if len(self.desk.inflight) >= self.nav.max_inflight:
            return
        cut = planner.corridor_cut(scene.pose, costmap, ahead_m=self.nav.query_ahead_m)
        if cut is None or not has_blocking(cut):
            return
        for poly, mask in self._regions(scene, cut):
            if len(self.desk.inflight) >= self.nav.max_inflight:
                break
            rec = self.memory.match(scene.geometric, mask)
            if rec is None:
                if self.settle(scene, poly, mask, step, purpose="ahead") is None:
                    self.ask(scene, poly, mask, step, purpose="ahead")
            else:
                self.grow(rec, scene, poly, mask, step, purpose="ahead")

    def ask(
        self,
        scene: Scene,
        poly: NDArray[np.float64],
        mask: NDArray[np.bool_],
        step: NavStep,
        *,
        purpose: str,
        reasked: bool = False,
        reexamines: str | None = None,
        why: str = "a new region",
    ) -> AssessmentRecord:
        """Submit a query about one region; it is remembered as pending until the answer is in.

        The region's cells that are lethal on this map are kept with it (``lethal_then_xy``):
        what its answer saw as obstacles, against which a later scan's are new evidence.
        """
        g = scene.geometric
        grown = self.geometry.grown(g, mask)
        li, lj = np.nonzero(grown & g.lethal)
        cells_xy = self.geometry.dilated_xy(g, mask)
        rec = AssessmentRecord(
            region_id=f"r{next(self._ids)}", cls=AssessClass.PENDING.value, tau=1.0,
            cells_xy=cells_xy, resolution=g.resolution,
            polygon=np.asarray(poly, dtype=np.float64), t_s=scene.t, robot_pose=scene.pose,
            purpose=purpose, reasked=reasked, lethal_then_xy=g.cell_to_world(li, lj),
            reexamines=reexamines, descriptor=region_descriptor(g, grown), asked_xy=cells_xy, why=why,
        )  # fmt: skip
        step.timings_ms["views"] += self.desk.submit(rec, scene.cloud(self.cfg.robot.lidar_height), scene.t)
        self.memory.add(rec)
        self.event_queries += purpose == "stop"
        step.submitted.append(rec.region_id)
        self._log(scene.t, EventKind.SUBMIT, region_id=rec.region_id, purpose=purpose, reasked=reasked,
                  reexamines=reexamines, polygon=rec.polygon.tolist(),
                  robot_pose=list(scene.pose))  # fmt: skip
        return rec

    def grow(
        self,
        rec: AssessmentRecord,
        scene: Scene,
        poly: NDArray[np.float64],
        mask: NDArray[np.bool_],
        step: NavStep,
        *,
        purpose: str,
    ) -> tuple[bool, AssessmentRecord | None]:
        """A known region seen again with cells it did not have.

        An answer covers what the VLM was shown: newly seen cells inside the queried ROI (and its
        margin) take the region's class; a no-go region takes every new cell (the conservative
        side). Cells beyond what was shown are never cleared by inheritance: the region as it is
        now is asked about again (each region once; the new query is a region of its own), when
        the planner needs it or, looking ahead, once they reach ``reask_growth`` of the region;
        after that, cells the planner needs that no remembered region covers are asked about
        as a region of their own.
        Looking ahead, new cells of a region whose answer is still in flight are asked about at
        once when the planner needs them (once per such region).

        Returns (whether the revised map changed, the pending record of a new query if one was sent).
        """
        g = scene.geometric
        known = mask_of(g, rec.cells_xy)
        new = mask & ~known
        rec.reused += 1
        self._log(scene.t, EventKind.REUSE, region_id=rec.region_id, cls=rec.cls, tau=rec.tau)
        fresh = self.fresh_evidence(g, rec, mask)
        taken = False
        if fresh is not None:
            # Judged over what the answer would lift: the cells and the ROI margin round them.
            why = self._solid(g, rec, self.geometry.grown(g, fresh))
            if why is None and self._near_robot(g, fresh):
                why = f"lethal cells within {self.relook_m:.0f} m that no query was shown"
            if why is None and not self._alike(g, rec, fresh):
                why = "new lethal cells unlike what the answer was about"
            if why is not None or not self.prop.enabled:
                # Lethal cells its answer did not see, and solid: they stay lethal, and the
                # region as it is now is asked about (one query covers the new cells and what
                # blocks around them).
                return False, self.ask(scene, poly, mask, step, purpose=purpose, reasked=True,
                                       reexamines=rec.region_id, why=why or "new lethal cells")  # fmt: skip
            # More of what the answer saw (no solid evidence): the answer covers them too.
            self._inherit(scene, rec, fresh, why="re-examined: no solid evidence", inside=True)
            taken = True
        if not new.any():
            return taken, None
        if rec.pending:
            if purpose != "stop" or self.nav.query_ahead_m <= 0 or rec.region_id in self._asked_beside:
                return False, None
            if self.prop.enabled and self._alike(g, rec, new):
                return False, None  # they look like it: its answer, when in, carries over
            # Looking ahead, cells that block beside or behind a region still in flight are
            # asked about at once (once per region in flight), not after its answer.
            self._asked_beside.add(rec.region_id)
            return False, self.ask(scene, poly, new, step, purpose=purpose, reasked=True,
                                   why=f"cells beside {rec.region_id}, still in flight")  # fmt: skip
        if rec.cls == AssessClass.NO_GO:
            self.memory.extend(rec, self.geometry.dilated_xy(g, new))
            return False, None
        shown = self.geometry.shown(g, rec.polygon)
        inside, beyond = new & shown, new & ~shown
        changed = bool(inside.any()) or taken
        if inside.any():
            self.memory.extend(rec, self.geometry.dilated_xy(g, inside))
        if not beyond.any():
            return changed, None
        if self.inherits(g, rec, beyond):
            self._inherit(scene, rec, beyond, why="more of the same terrain")
            return True, None
        if self.reuse(scene, poly, beyond, purpose=purpose) is not None:
            return True, None
        if rec.asked_again:
            # Asked about once more already, and its new query is a region of its own. When the
            # planner is blocked by cells beyond what any answer covers, those are asked about
            # (within the queries allowed per event): no answer means no "traversable".
            if purpose != "stop" or self.event_queries >= self.nav.max_queries_per_event:
                return changed, None
            uncovered = beyond & ~self.memory.covered(g)
            if not uncovered.any():
                return changed, None
            return changed, self.ask(scene, poly, uncovered, step, purpose=purpose, reasked=True,
                                     why=f"cells no answer covers, beyond {rec.region_id}")  # fmt: skip
        grown = beyond.sum() >= self.nav.reask_growth * max(int((known & mask).sum()), 1)
        if purpose != "stop" and not grown:
            return changed, None  # not in the way yet and still small: ask when it matters
        rec.asked_again = True
        return changed, self.ask(scene, poly, mask | known, step, purpose=purpose, reasked=True,
                                 why=f"{rec.region_id} grew beyond what it was shown")  # fmt: skip

    def settle(
        self, scene: Scene, poly: NDArray[np.float64], mask: NDArray[np.bool_], step: NavStep, *, purpose: str
    ) -> AssessmentRecord | None:
        """A new region's answer without asking, or None (ask): inherited from an answered region
        it touches and looks like (propagation), else reused from the descriptor cache."""
        g = scene.geometric
        best: tuple[float, AssessmentRecord] | None = None
        if self.prop.enabled:
            touch = np.asarray(ndimage.binary_dilation(mask, structure=np.ones((3, 3), bool)), dtype=bool)
            desc = region_descriptor(g, mask)  # one descriptor of the region for every candidate
            for rec in self.memory:
                if not self._answered_traversable(rec) or not (touch & mask_of(g, rec.cells_xy)).any():
                    continue
                if self.inherits(g, rec, mask, desc=desc):
                    d = descriptor_distance(desc, rec.descriptor, self.scales)
                    if best is None or d < best[0]:
                        best = (d, rec)
        if best is not None:
            self._inherit(scene, best[1], mask, why="more of the same terrain, next to it")
            return best[1]
        return self.reuse(scene, poly, mask, purpose=purpose)

    def reuse(
        self, scene: Scene, poly: NDArray[np.float64], mask: NDArray[np.bool_], *, purpose: str
    ) -> AssessmentRecord | None:
        """The region ``mask`` as a region of its own answered from the descriptor cache (None: a
        cache miss, or solid evidence among its cells: ask)."""
        if self.index is None:
            return None
        g = scene.geometric
        grown_mask = self.geometry.grown(g, mask)  # what the reused answer would lift
        blocking = grown_mask & g.lethal if (grown_mask & g.lethal).any() else grown_mask
        desc = region_descriptor(g, self.geometry.grown(g, mask))
        hit = self.index.lookup(desc)
        if hit is None:
            return None
        if solid_cells(g, blocking, desc, solid_margin=self.prop.solid_margin,
                       height_margin_m=self.prop.height_margin_m,
                       min_cells=self.nav.reexamine_min_cells).any():  # fmt: skip
            return None  # a solid object among the cells: their neighbours never saw it
        grown = self.geometry.grown(g, mask)
        li, lj = np.nonzero(grown & g.lethal)
        cells_xy = self.geometry.dilated_xy(g, mask)
        rec = AssessmentRecord(
            region_id=f"r{next(self._ids)}", cls=hit.cls, tau=hit.tau, cells_xy=cells_xy,
            resolution=g.resolution, polygon=np.asarray(poly, dtype=np.float64), t_s=scene.t,
            answered_s=scene.t, robot_pose=scene.pose, purpose=purpose,
            lethal_then_xy=np.zeros((0, 2)), inherited_lethal_xy=g.cell_to_world(li, lj),
            descriptor=desc, asked_xy=cells_xy,
            reused_from=hit.reused_from, model="descriptor cache",
            reasoning=f"reused from {', '.join(hit.reused_from)} (descriptor distances "
            f"{', '.join(f'{d:.2f}' for d in hit.distances)})",
        )  # fmt: skip
        self.memory.add(rec)
        self.reused += 1
        self._log(scene.t, EventKind.CACHE_HIT, **rec.to_dict(), distances=hit.distances)
        return rec

    def inherits(
        self,
        g: Costmap,
        rec: AssessmentRecord,
        cells: NDArray[np.bool_],
        *,
        desc: RegionDescriptor | None = None,
    ) -> bool:
        """Whether the cells ``cells`` (new, blocking, next to the clear or caution region ``rec``)
        inherit its answer: propagation on, every cell within ``propagate.max_m`` of the cells its
        query was shown, their descriptor within ``propagate.max_distance`` of its, and no solid
        evidence among them."""
        if not self.prop.enabled or not self._answered_traversable(rec) or not cells.any():
            return False
        if rec.asked_xy is None or not isinstance(rec.descriptor, RegionDescriptor):
            return False
        i, j = np.nonzero(cells)
        xy = g.cell_to_world(i, j)
        asked = np.asarray(rec.asked_xy, dtype=np.float64).reshape(-1, 2)
        if asked.shape[0] == 0:
            return False
        from scipy.spatial import cKDTree

        far, _ = cKDTree(asked).query(xy, k=1)
        if float(np.max(far)) > self.prop.max_m:
            return False
        return self._alike(g, rec, cells, desc=desc)

    def _alike(
        self,
        g: Costmap,
        rec: AssessmentRecord,
        cells: NDArray[np.bool_],
        *,
        desc: RegionDescriptor | None = None,
    ) -> bool:
        """Whether ``cells`` look like ``rec``'s region: descriptor within
        ``propagate.max_distance`` and no solid evidence against it, judged over what its answer
        would lift (the cells and the ROI margin round them: a wall beside a hedge lies within)."""
        if not isinstance(rec.descriptor, RegionDescriptor) or not cells.any():
            return False
        desc = region_descriptor(g, cells) if desc is None else desc  # ``desc``: of ``cells``
        if descriptor_distance(desc, rec.descriptor, self.scales) > self.prop.max_distance:
            return False
        return self._solid(g, rec, self.geometry.grown(g, cells)) is None

    def _solid(self, g: Costmap, rec: AssessmentRecord, cells: NDArray[np.bool_]) -> str | None:
        """Why ``cells`` hold solid evidence against ``rec``'s answer (None: none)."""
        if not isinstance(rec.descriptor, RegionDescriptor):
            return None if not self.nav.reexamine_cleared else "no descriptor of what the answer saw"
        solid = solid_cells(g, cells, rec.descriptor, solid_margin=self.prop.solid_margin,
                            height_margin_m=self.prop.height_margin_m,
                            min_cells=self.nav.reexamine_min_cells)  # fmt: skip
        if solid.any():
            return (
                f"{int(solid.sum())} cells of solid evidence (solid factor or height above {rec.region_id}'s)"
            )
        # The cells taken together (a small rock is a cell or two of solid returns among them).
        together = region_descriptor(g, cells)
        return solid_evidence(together, rec.descriptor, solid_margin=self.prop.solid_margin,
                              height_margin_m=self.prop.height_margin_m)  # fmt: skip

    def _near_robot(self, g: Costmap, cells: NDArray[np.bool_]) -> bool:
        """Whether any of ``cells`` lies within ``relook_m`` of the robot."""
        if self.relook is None or not cells.any():
            return False
        x, y, r = self.relook
        xy = g.cell_to_world(*np.nonzero(cells))
        return bool((np.hypot(xy[:, 0] - x, xy[:, 1] - y) <= r).any())

    @staticmethod
    def _answered_traversable(rec: AssessmentRecord) -> bool:
        return not rec.pending and not rec.failed and rec.cls in (AssessClass.CLEAR, AssessClass.CAUTION)

    def _inherit(
        self, scene: Scene, rec: AssessmentRecord, cells: NDArray[np.bool_], *, why: str, inside: bool = False
    ) -> None:
        """``cells`` take ``rec``'s answer: they join its region, and its lethal cells count as seen."""
        g = scene.geometric
        i, j = np.nonzero(cells)
        xy = g.cell_to_world(i, j)
        if not inside:
            self.memory.extend(rec, self.geometry.dilated_xy(g, cells))
        li, lj = np.nonzero(self.geometry.grown(g, cells) & g.lethal)
        lethal = g.cell_to_world(li, lj)
        # Lifted while far; new evidence once the robot is within relook_m (fresh_lethal).
        held = rec.inherited_lethal_xy
        rec.inherited_lethal_xy = lethal if held is None else np.concatenate([held, lethal])
        rec.inherited_xy = xy if rec.inherited_xy is None else np.concatenate([rec.inherited_xy, xy])
        rec.propagated += 1
        self.propagated += 1
        self._log(scene.t, EventKind.PROPAGATE, region_id=rec.region_id, cls=rec.cls, tau=rec.tau,
                  cells=int(cells.sum()), why=why, robot_pose=list(scene.pose),
                  descriptor=region_descriptor(g, cells).to_dict(),
                  centroid=xy.mean(axis=0).tolist())  # fmt: skip

    def fresh_evidence(
        self, g: Costmap, rec: AssessmentRecord, mask: NDArray[np.bool_]
    ) -> NDArray[np.bool_] | None:
        """Cells of ``mask`` that are new evidence inside the clear or caution region ``rec``
        (``navigation.reexamine_cleared``): lethal now, not lethal when it was asked, and not seen
        lethal by any other query since (a re-examination already asked); None when there are
        fewer than ``navigation.reexamine_min_cells``."""
        if not self.nav.reexamine_cleared:
            return None
        n_min = self.nav.reexamine_min_cells
        fresh = fresh_lethal(g, rec, min_cells=n_min, relook=self.relook) & mask
        if not fresh.any():
            return None
        for other in self.memory:
            if other is not rec and other.lethal_then_xy is not None and other.t_s >= rec.t_s:
                fresh &= ~near_mask(g, other.lethal_then_xy)
        fresh = groups_of_at_least(fresh, n_min)
        return fresh if fresh.any() else None

    def _regions(self, scene: Scene, result: Blocked) -> list[tuple[NDArray[np.float64], NDArray[np.bool_]]]:
        blocking = np.asarray(result.blocking_mask, dtype=bool)
        out = []
        for poly in self.geometry.rois(scene.p, scene.geometric, result):
            out.append((poly, self.geometry.region_cells(scene.geometric, poly, blocking)))
        return out


def _index_path(cfg: PivotConfig) -> Any:
    """``descriptors.jsonl`` of the semantic cache directory (the user cache when unset)."""
    from pathlib import Path

    from pivot_nav.semantic.cache import default_cache_dir

    root = Path(cfg.semantic.cache_dir) if cfg.semantic.cache_dir else default_cache_dir()
    return root / "descriptors.jsonl"
