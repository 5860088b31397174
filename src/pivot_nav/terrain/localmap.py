"""The rolling local map: recent scans fused over odometry, with a ray-traced solid factor.

One scan leaves most of a 40 m grid unknown and the ring round the robot that the LiDAR cannot
see blind. :class:`LocalMap` is fed one scan and its sensor pose (odom) at a time and keeps:

- **keyframes**: a scan becomes one when the sensor has moved ``geometry.keyframe_m`` or turned
  ``keyframe_deg`` since the last; its odom-frame points are stored voxel-downsampled
  (``keyframe_voxel``). At most ``accumulate_scans`` are kept, none older than
  ``accumulate_s``; a robot standing still takes no new keyframe, so it keeps what it saw on
  the way in.
- **the near field**: points of an expiring keyframe that lie within ``near_m`` of the sensor
  are kept (voxel-downsampled) while they stay that close. The LiDAR sees no ground there, so
  this is what lets a low obstacle in the blind ring stay an obstacle (the navigator's former
  near-field memory of lethal cells, as a case of this map).
- **ray counters** per voxel, in a robot-centred grid aligned to the resolution's lattice that
  scrolls with the sensor: each cell's clearance band is cut into voxels as high as the cell is
  wide, and each voxel counts the returns that end in it (hits) and the rays that cross it
  (pass-throughs), both decayed by ``1 - 1/accumulate_scans`` per scan. A cell's
  ``solid_factor`` is the hit-weighted mean of its voxels' ``hits / (hits + passes)``: a ray
  that passes over a low obstacle crosses the empty voxels above it and says nothing about it
  (a 2.5-D column would count it against the obstacle).

Each update bins the newest scan (full density) with the remembered points and runs the very
kernels of :func:`~pivot_nav.terrain.geometry.assess_geometry` on the union (ground opening,
band split, plane fits, cost fusion), so the cost rules are the same. Then rays clear: a
remembered point in a band slice of its cell (``resolution / 2`` high) that a ray of the newest
scan crossed, with no return of that scan in the slice, is dropped, and so is every band point
of a cell whose lowest slice a ray crossed with no return of the scan anywhere in its band (the
ray ran under what was remembered there), so an obstacle that moved away is not lethal any
more. A ray passing over a low obstacle clears nothing below it. Memory is bounded: a fixed
grid, at most ``accumulate_scans`` keyframes of voxelised points, a near field of a few metres.

``accumulate_s = 0`` switches accumulation off: each update is exactly the single-scan map of
``assess_geometry`` (same grid, same layers, cell for cell) plus the new layers from that scan's
rays alone.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud import PointCloud
from pivot_nav.config.geometry import GeometryConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.terrain.geometry import Grid, fit_cell_planes, fuse_cell_layers, pose_matrix, voxel_downsample

__all__ = ["LocalMap", "single_scan_map"]

# Time step assumed between scans that carry no stamp and come without a time (a 10 Hz LiDAR).
_NOMINAL_DT_S = 0.1
# A scan this much older than the previous one means the clock jumped back: the map starts afresh.
_BACKWARDS_S = 1.0
# Counters decayed below this are zero (no ray reached the cell within the memory).
_COUNT_FLOOR = 1e-3


@dataclass
class _Keyframe:
    pts: NDArray[np.float32]
    t_s: float


class LocalMap:
    """A rolling, robot-centred local map in odom, fed scan by scan (see the module doc).

    Args:
        cfg: grid, ground, cost and accumulation parameters (``geometry``).
        robot: platform whose height tops the clearance band (default: a Warthog).
        near_m: the near field kept beyond the window (m, ``navigation.near_memory_m``); 0: none.

    Calling the map (``local_map(scan, sensor_pose)``) is :meth:`update` with the scan's own
    stamp as the time: the navigator's costmapper.
    """

    def __init__(self, cfg: GeometryConfig, *, robot: RobotConfig | None = None, near_m: float = 2.5) -> None:
        self.cfg = cfg
        self.robot_height = float((robot or RobotConfig()).height)
        self.near_m = float(near_m)
        self.accumulates = cfg.accumulate_s > 0
        # The straightforward update (one union re-binned by bin_scan), kept to test against.
        self._reference = False
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget everything (the next scan starts a fresh map)."""
        self._keyframes: list[_Keyframe] = []
        self._near = np.zeros((0, 3), np.float32)
        self._grid: Grid | None = None
        self._moved = False
        self._hits = np.zeros(0, np.float32)
        self._passes = np.zeros(0, np.float32)
        self._seen_t = np.zeros(0)
        self._nslices = 1
        self._t: float | None = None
        self._kf_pose: tuple[float, float, float] | None = None
        self.updates = 0

    @property
    def remembered_points(self) -> int:
        """Points held in keyframes and the near field (the map's memory, besides its grids)."""
        return int(sum(k.pts.shape[0] for k in self._keyframes) + self._near.shape[0])

    @property
    def keyframes(self) -> int:
        """Keyframes held."""
        return len(self._keyframes)

    def __call__(self, scan: PointCloud, sensor_pose: Any) -> Costmap:
        """:meth:`update` with the scan's stamp as its time (the navigator's costmapper)."""
        return self.update(scan, sensor_pose)

    # ------------------------------------------------------------------ update
    def update(self, cloud: PointCloud, pose: Any, t_s: float | None = None) -> Costmap:
        """Fuse one scan and return the costmap of the map as it now stands.

        Args:
            cloud: the scan in its sensor frame (organised clouds may hold NaN no-returns).
            pose: pose of the sensor in odom (as :func:`~pivot_nav.terrain.assess_geometry`).
            t_s: the scan's time (s); default its stamp, else 0.1 s after the previous scan.

        Returns:
            A :class:`Costmap` in odom (``geometry.size_x`` x ``size_y`` around the sensor) with
            the layers and cost rules of ``assess_geometry`` plus ``solid_factor``,
            ``observations`` and ``age_s``; ``meta`` holds what ``assess_geometry``'s does plus
            ``keyframes``, ``points_remembered``, ``points_cleared``, ``rays``, ``ray_bundles``
            (the bundles walked near the sensor), ``ray_cells`` (the cells the walks entered:
            what the ray stage's time scales with), the stages ``rays`` and ``clear`` (which follow
            ``classify``), and ``stages_cpu_ms`` / ``cpu_ms``: the stages and the whole update in
            CPU time of the calling thread (steadier than wall time on a busy machine).

        Raises:
            TerrainError: the pose is malformed or not finite.
        """
        from pivot_nav.terrain import kernels, raykernels

        cfg = self.cfg
        clock = _clock
        t0 = clock()
        matrix = pose_matrix(pose)
        sensor = np.ascontiguousarray(matrix[:3, 3])
        t = self._time(cloud, t_s)
        if self._t is not None and t < self._t - _BACKWARDS_S:
            self.reset()  # time jumped back (a replayed bag, a reset clock): the map's ages are void
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        grid = self._lattice(sensor) if self.accumulates else Grid.centred(sensor[:2], cfg)
        self._scroll(grid)
        xyz, n_self = _self_crop(cloud, cfg)
        args = (grid.origin_x, grid.origin_y, grid.resolution, grid.height, grid.width)
        # Rays: every return in range (one beyond the grid is traced to its edge); the points
        # binned: those inside the grid.
        rays, live, n_nonfinite = raykernels.prefilter(
            xyz, matrix, sensor, cfg.min_range, cfg.max_range, *args
        )
        if cfg.voxel_size > 0.0:
            # As assess_geometry: downsample the whole scan, then the range and grid filter.
            odom_pts, n_nonfinite = kernels.transform_finite(xyz, matrix)
            live = raykernels.prefilter(
                voxel_downsample(odom_pts, cfg.voxel_size), _IDENTITY, sensor, cfg.min_range,
                cfg.max_range, *args,
            )[1]  # fmt: skip
        elif self._reference:
            inside = raykernels.in_grid(rays, *args)
            live = rays if inside.all() else np.ascontiguousarray(rays[inside])
        self._expire(t, sensor)
        if self._reference:
            old = self._remembered()
            if old.shape[0] and self._moved:
                inside = raykernels.in_grid(old, *args)
                if not inside.all():
                    self._drop(inside)
                    old = raykernels.select_rows(old, inside, 0)
            union = np.concatenate([live, old]) if old.shape[0] else live
            t1 = clock()
            pts, slot, slot_of, cells, zmin, _ = kernels.bin_scan(
                union, _IDENTITY, sensor, 0.0, np.inf, *args
            )  # every point is inside the grid and in range already: pts rows are union rows
        else:
            # One concatenation; the remembered points are a view of its tail. Where the grid has
            # scrolled, the tail is cropped to it in place (each keyframe and the near field then
            # a view of their rows).
            parts = self._parts()
            union = np.concatenate([live, *parts]) if parts else live
            if parts and self._moved:
                union = self._crop_union(union, live.shape[0], parts, args)
            t1 = clock()
            # Every point is in odom, in range and inside the grid already: bin without a copy
            # (a remembered point found outside all the same is cropped and the union binned again).
            slot, slot_of, cells, zmin, inside_all = raykernels.bin_points(union, *args)
            if not inside_all:
                union = self._crop_union(union, live.shape[0], self._parts(), args)
                slot, slot_of, cells, zmin, _ = raykernels.bin_points(union, *args)
            pts = union
            old = union[live.shape[0] :]
        t2 = clock()
        ground = kernels.grey_opening(zmin.reshape(grid.shape), max(1, cfg.ground_window)).reshape(-1)
        t3 = clock()
        band_lo, band_hi = float(cfg.min_obstacle_height), self.robot_height + cfg.overhang_margin
        bin_h = 0.5 * grid.resolution
        decay = 1.0 - 1.0 / cfg.accumulate_scans if self.accumulates else 0.0
        # The slices rays crossed matter only where a remembered point may be cleared.
        # The voxel tops the pass-throughs are judged against: the union's band points.
        if self._reference:
            need_bits = raykernels.band_cells(old, ground, *args, band_lo, band_hi)
            vtop = raykernels.band_voxels(
                pts, slot, cells, pts.shape[0], ground, band_lo, band_hi, grid.resolution
            )[1]
        else:
            # The classification of the points, before the clearing (which finishes it).
            mom, band, over, top, need_bits, vtop = raykernels.classify_voxels(
                pts, slot, cells, live.shape[0], ground, sensor, band_lo, band_hi, grid.resolution
            )
        t4 = clock()
        self._hits *= np.float32(decay)
        self._passes *= np.float32(decay)
        # One ray per voxel of returns (ray_voxel), weighted by the returns it stands for.
        ray_pts, ray_w = raykernels.voxel_centroids(rays, cfg.ray_voxel)
        with _ray_threads(cfg.ray_threads) as threads:
            pass_bits, hit_bits, seen, n_bundles, n_walked = raykernels.trace_rays_threaded(
                ray_pts,
                sensor,
                ground,
                *args,
                band_lo,
                band_hi,
                bin_h,
                grid.resolution,
                vtop,
                self._hits,
                self._passes,
                ray_w,
                need_bits,
                cfg.ray_bundle_m,
                cfg.ray_voxel,  # the bundles' voxel: none where ray_voxel is 0
                threads,
            )
        t5 = clock()
        n_cleared = 0
        if old.shape[0]:
            if self._reference:
                keep_old = raykernels.clear_mask(
                    old, ground, pass_bits, hit_bits, *args, band_lo, band_hi, bin_h
                )
            else:
                keep_old = raykernels.clear_mask_binned(
                    pts, slot, cells, live.shape[0], ground, pass_bits, hit_bits, band_lo, band_hi, bin_h,
                    band, top,
                )  # fmt: skip
            n_cleared = int(old.shape[0] - keep_old.sum())
            if n_cleared:
                pts, slot = raykernels.compact(pts, slot, keep_old, live.shape[0])
                if self._reference:
                    self._drop(keep_old)
                else:
                    self._rebase(pts[live.shape[0] :], keep_old)
        if self._reference:  # classified after the clearing, inside its stage
            mom, band, over, top = kernels.classify_points(pts, slot, cells, ground, sensor, band_lo, band_hi)
        t6 = clock()
        planes = fit_cell_planes(mom, cells, slot_of, grid, sensor, cfg)
        t7 = clock()
        n_ground = np.ascontiguousarray(mom[:, 0])
        cost, lethal, unknown, density, height, slope_l, rough_l, step_l = fuse_cell_layers(
            n_ground, band, top, cells, ground, planes, grid, sensor, cfg
        )
        t8 = clock()
        if self._reference:
            live_cells = cells[slot[: live.shape[0]]] if live.shape[0] else np.zeros(0, np.int64)
            self._seen_t[seen] = t
            self._seen_t[live_cells] = t
        else:
            raykernels.mark_seen(cells, slot, live.shape[0], seen, self._seen_t, t)
        if self._reference:
            solid, obs, age = self._ray_layers_reference(t)
        else:
            solid, obs, age = raykernels.ray_layers(
                self._hits, self._passes, self._nslices, self._seen_t, t, _COUNT_FLOOR
            )
        shape = grid.shape
        costmap = Costmap(
            cost=cost,
            lethal=lethal,
            unknown=unknown,
            origin=(grid.origin_x, grid.origin_y),
            resolution=grid.resolution,
            slope=slope_l,
            roughness=rough_l,
            density=density,
            height=height,
            step=step_l,
            solid_factor=solid.reshape(shape),
            observations=obs.reshape(shape),
            age_s=age.reshape(shape),
            frame_id="odom",
        )
        # The keyframe's voxels are the ray voxels inside the grid when both use one voxel edge
        # that tiles the cells and the scan is not downsampled first: no second voxelisation.
        same = (
            cfg.voxel_size == 0.0
            and cfg.ray_voxel == cfg.keyframe_voxel > 0.0
            and abs(grid.resolution / cfg.ray_voxel - round(grid.resolution / cfg.ray_voxel)) < 1e-9
        )
        self._keep(live, t, matrix, ray_pts if same else None)
        self.updates += 1
        dropped = (
            max(cloud.dropped_nonfinite, n_nonfinite)
            if cloud.is_organised
            else cloud.dropped_nonfinite + n_nonfinite
        )
        t9 = clock()
        costmap.meta.update(
            points_in=len(cloud),
            points_used=int(live.shape[0]),
            points_remembered=int(old.shape[0] - n_cleared),
            points_cleared=n_cleared,
            keyframes=len(self._keyframes),
            rays=int(rays.shape[0]),
            rays_traced=int(ray_pts.shape[0]),
            ray_bundles=int(n_bundles),
            ray_cells=int(n_walked),
            ray_threads=threads,
            dt_s=dt,
            dropped_nonfinite=int(dropped),
            dropped_self=n_self,
            points_ground=int(n_ground.sum()),
            points_band=int(band.sum()),
            points_overhang=int(over.sum()),
            cells_observed=int(cells.shape[0]),
            stages_ms=_stages((t0, t1, t2, t3, t4, t5, t6, t7, t8, t9), 0),
            stages_cpu_ms=_stages((t0, t1, t2, t3, t4, t5, t6, t7, t8, t9), 1),
            elapsed_ms=1e3 * (clock()[0] - t0[0]),
            cpu_ms=1e3 * (clock()[1] - t0[1]),
        )
        return costmap

    # ------------------------------------------------------------------ internals
    def _time(self, cloud: PointCloud, t_s: float | None) -> float:
        if t_s is not None:
            return float(t_s)
        if cloud.stamp_ns:
            return float(cloud.stamp_ns) * 1e-9
        return 0.0 if self._t is None else self._t + _NOMINAL_DT_S

    def _lattice(self, sensor: NDArray[np.float64]) -> Grid:
        """The grid around the sensor with its origin on the resolution's lattice (so it scrolls
        by whole cells)."""
        g = Grid.centred(sensor[:2], self.cfg)
        r = g.resolution
        return Grid(round(g.origin_x / r) * r, round(g.origin_y / r) * r, r, g.height, g.width)

    def _scroll(self, grid: Grid) -> None:
        """Move the per-cell state onto ``grid`` (whole cells; what falls off is forgotten)."""
        old = self._grid
        self._grid = grid
        self._moved = old is None or old != grid
        ncell = grid.height * grid.width
        if old is None or old.shape != grid.shape or not self.accumulates:
            self._nslices = self._solid_slices(grid.resolution)
            self._hits = np.zeros(ncell * self._nslices, np.float32)
            self._passes = np.zeros(ncell * self._nslices, np.float32)
            self._seen_t = np.full(ncell, np.nan)
            return
        dj = round((grid.origin_x - old.origin_x) / grid.resolution)
        di = round((grid.origin_y - old.origin_y) / grid.resolution)
        if di == 0 and dj == 0:
            return
        shape = grid.shape
        voxels = (*shape, self._nslices)
        self._hits = _shift(self._hits.reshape(voxels), di, dj, 0.0).reshape(-1)
        self._passes = _shift(self._passes.reshape(voxels), di, dj, 0.0).reshape(-1)
        self._seen_t = _shift(self._seen_t.reshape(shape), di, dj, np.nan).reshape(-1)

    def _solid_slices(self, resolution: float) -> int:
        """Voxels per cell of the solid-factor counters: the clearance band cut into slices as
        high as a cell is wide (cubic voxels)."""
        from pivot_nav.terrain import raykernels

        band_lo, band_hi = float(self.cfg.min_obstacle_height), self.robot_height + self.cfg.overhang_margin
        return int(raykernels.band_slices(band_lo, band_hi, resolution))

    def _ray_layers_reference(
        self, t: float
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.float32]]:
        """:func:`~pivot_nav.terrain.raykernels.ray_layers` in numpy (the reference update's)."""
        hits = self._hits.reshape(-1, self._nslices).astype(np.float64)
        tot = hits + self._passes.reshape(-1, self._nslices)
        obs = tot.sum(axis=1)
        low = obs < _COUNT_FLOOR
        self._hits.reshape(-1, self._nslices)[low] = 0.0
        self._passes.reshape(-1, self._nslices)[low] = 0.0
        sh = hits.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            num = np.where(hits > 0, hits * hits / tot, 0.0).sum(axis=1)
            solid = np.where(low, np.nan, np.where(sh > 0, num / sh, 0.0))
        obs[low] = 0.0
        return solid.astype(np.float32), obs.astype(np.float32), (t - self._seen_t).astype(np.float32)

    def _expire(self, t: float, sensor: NDArray[np.float64]) -> None:
        """Drop keyframes past the window; keep their near-field points; drop far near-field ones."""
        from pivot_nav.terrain import raykernels

        if not self.accumulates:
            return
        cfg = self.cfg
        gone = [k.pts for k in self._keyframes if t - k.t_s > cfg.accumulate_s]
        keep = [k for k in self._keyframes if t - k.t_s <= cfg.accumulate_s]
        # The newest scan may become the newest keyframe: room for accumulate_scans - 1 old ones.
        excess = len(keep) - (cfg.accumulate_scans - 1)
        if excess > 0:
            gone.extend(k.pts for k in keep[:excess])
            keep = keep[excess:]
        self._keyframes = keep
        r2 = self.near_m**2

        def close(p: NDArray[np.float32]) -> NDArray[np.float32]:
            d2 = (p[:, 0] - sensor[0]) ** 2 + (p[:, 1] - sensor[1]) ** 2
            return np.ascontiguousarray(p[d2 <= r2])

        near = close(self._near) if self._near.shape[0] else self._near
        if self.near_m > 0 and gone:
            near = np.concatenate([near, *(close(p) for p in gone)])
            near, _ = raykernels.voxel_centroids(
                near, max(self.cfg.keyframe_voxel, 0.5 * self.cfg.resolution)
            )
        self._near = near

    def _parts(self) -> list[NDArray[np.float32]]:
        """The remembered point sets, in :meth:`_remembered`'s order (empty ones left out)."""
        parts = [k.pts for k in self._keyframes if k.pts.shape[0]]
        if self._near.shape[0]:
            parts.append(self._near)
        return parts

    def _remembered(self) -> NDArray[np.float32]:
        parts = [k.pts for k in self._keyframes]
        if self._near.shape[0]:
            parts.append(self._near)
        if not parts:
            return np.zeros((0, 3), np.float32)
        return parts[0] if len(parts) == 1 else np.concatenate(parts)

    def _crop_union(
        self,
        union: NDArray[np.float32],
        start: int,
        parts: list[NDArray[np.float32]],
        args: tuple[float, float, float, int, int],
    ) -> NDArray[np.float32]:
        """``union`` without its rows after ``start`` (``parts``, :meth:`_parts`' point sets, in
        order) that fall outside the grid, compacted in place; the keyframes and the near field
        become views of their rows."""
        from pivot_nav.terrain import raykernels

        ends = np.cumsum([start, *(p.shape[0] for p in parts)])
        m, kept = raykernels.crop_rows(union, ends, *args)
        union = union[:m]
        self._repoint(union[start:], kept)
        return union

    def _drop(self, keep: NDArray[np.bool_]) -> None:
        """Apply the keep mask of :meth:`_remembered`'s points to the keyframes and the near field."""
        from pivot_nav.terrain import raykernels

        at = 0
        for kf in self._keyframes:
            n = kf.pts.shape[0]
            kf.pts = raykernels.select_rows(kf.pts, keep, at)
            at += n
        if self._near.shape[0]:
            self._near = raykernels.select_rows(self._near, keep, at)

    def _rebase(self, kept: NDArray[np.float32], keep: NDArray[np.bool_]) -> None:
        """What :meth:`_drop` does with ``keep`` (over :meth:`_parts`' points), without copying:
        each keyframe and the near field become views of their rows of ``kept``, the remembered
        points that survived the clearing, in the same order (the compacted union's tail)."""
        counts = []
        at = 0
        for part in self._parts():
            n = part.shape[0]
            counts.append(int(np.count_nonzero(keep[at : at + n])))
            at += n
        self._repoint(kept, np.array(counts, dtype=np.int64))

    def _repoint(self, tail: NDArray[np.float32], counts: NDArray[np.int64]) -> None:
        """Make :meth:`_parts`' point sets views of ``tail``: ``counts[p]`` rows each, in order."""
        at = 0
        p = 0
        for kf in self._keyframes:
            if kf.pts.shape[0]:
                m = int(counts[p])
                kf.pts = tail[at : at + m]
                at += m
                p += 1
        if self._near.shape[0]:
            self._near = tail[at : at + int(counts[p])]

    def _keep(
        self,
        live: NDArray[np.float32],
        t: float,
        matrix: NDArray[np.float64],
        voxels: NDArray[np.float32] | None = None,
    ) -> None:
        """Make the newest scan a keyframe when the sensor has moved or turned enough; ``voxels``:
        the scan's voxel centroids at ``keyframe_voxel`` (any extent), where already made."""
        from pivot_nav.terrain import raykernels

        if not self.accumulates:
            return
        x, y = float(matrix[0, 3]), float(matrix[1, 3])
        yaw = math.atan2(float(matrix[1, 0]), float(matrix[0, 0]))
        last = self._kf_pose
        if last is not None and self._keyframes:
            turned = abs(math.remainder(yaw - last[2], 2 * math.pi))
            if math.hypot(x - last[0], y - last[1]) < self.cfg.keyframe_m and turned < math.radians(
                self.cfg.keyframe_deg
            ):
                return
        if voxels is not None and self._grid is not None:
            g = self._grid
            inside = raykernels.in_grid(voxels, g.origin_x, g.origin_y, g.resolution, g.height, g.width)
            pts = raykernels.select_rows(voxels, inside, 0)
        elif self.cfg.keyframe_voxel > 0:
            pts = raykernels.voxel_centroids(live, self.cfg.keyframe_voxel)[0]
        else:
            pts = live
        self._keyframes.append(_Keyframe(np.ascontiguousarray(pts), t))
        self._kf_pose = (x, y, yaw)
        while len(self._keyframes) > self.cfg.accumulate_scans:
            self._keyframes.pop(0)


def single_scan_map(
    cloud: PointCloud, pose: Any, cfg: GeometryConfig, *, robot: RobotConfig | None = None
) -> Costmap:
    """The costmap of one scan with the ray layers: ``assess_geometry``'s map, cell for cell,
    plus ``solid_factor``, ``observations`` and ``age_s`` from that scan's rays."""
    one = cfg.model_copy(update={"accumulate_s": 0.0})
    return LocalMap(one, robot=robot, near_m=0.0).update(cloud, pose, t_s=0.0)


_IDENTITY = np.eye(4)
_STAGES = ("setup", "bin", "ground", "classify", "rays", "clear", "planes", "fuse", "costmap")


# One local map at a time walks its rays on several threads: numba's workqueue threading layer
# (where neither OpenMP nor TBB loads) must not be entered from two threads at once. Another map
# updating meanwhile walks on one thread, which gives the same map.
_PARALLEL = threading.Lock()


@contextlib.contextmanager
def _ray_threads(wanted: int) -> Iterator[int]:
    """The threads this update's ray walks run on, for the ``with`` block: ``wanted`` (0:
    numba's count), capped at numba's count, and 1 while another map's walks run on several.
    More than 1 holds ``_PARALLEL`` until the block ends."""
    n = 1
    if wanted != 1:
        import numba

        n = int(numba.get_num_threads())
        n = n if wanted == 0 else min(int(wanted), n)
    if n <= 1 or not _PARALLEL.acquire(blocking=False):
        yield 1
        return
    try:
        yield n
    finally:
        _PARALLEL.release()


def _clock() -> tuple[float, float]:
    """Wall time and the calling thread's CPU time (s): the kernels are serial and run in it
    (but for the ray walks on ``ray_threads`` > 1, whose other threads it leaves out)."""
    return time.perf_counter(), time.thread_time()


def _stages(marks: tuple[tuple[float, float], ...], which: int) -> dict[str, float]:
    """Milliseconds between consecutive marks (``which`` 0: wall, 1: CPU), by stage name."""
    pairs = zip(_STAGES, marks[:-1], marks[1:], strict=True)
    return {name: 1e3 * (b[which] - a[which]) for name, a, b in pairs}


def _self_crop(cloud: PointCloud, cfg: GeometryConfig) -> tuple[NDArray[np.float32], int]:
    """The cloud's points without those inside ``cfg.self_crop`` (sensor frame) and their count."""
    xyz = np.ascontiguousarray(cloud.xyz, dtype=np.float32)
    if cfg.self_crop is None:
        return xyz, 0
    x0, x1, y0, y1, z0, z1 = cfg.self_crop
    inside = (
        (xyz[:, 0] > x0) & (xyz[:, 0] < x1) & (xyz[:, 1] > y0) & (xyz[:, 1] < y1)
        & (xyz[:, 2] > z0) & (xyz[:, 2] < z1)
    )  # fmt: skip
    n = int(inside.sum())
    return (np.ascontiguousarray(xyz[~inside]), n) if n else (xyz, 0)


def _shift(a: NDArray[Any], di: int, dj: int, fill: float) -> NDArray[Any]:
    """``out[i, j] = a[i + di, j + dj]`` (``fill`` where that falls outside ``a``)."""
    h, w = a.shape[:2]
    out = np.full_like(a, fill)
    if abs(di) >= h or abs(dj) >= w:
        return out
    src_i = slice(max(di, 0), h + min(di, 0))
    dst_i = slice(max(-di, 0), h + min(-di, 0))
    src_j = slice(max(dj, 0), w + min(dj, 0))
    dst_j = slice(max(-dj, 0), w + min(-dj, 0))
    out[dst_i, dst_j] = a[src_i, src_j]
    return out
