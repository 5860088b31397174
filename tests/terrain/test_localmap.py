"""The rolling local map: single-scan equivalence, ray layers, fusion on simulated drives,
near-field memory, ray clearing, bounded memory, and real scans (RELLIS-3D, monoforce, KITTI)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from pivot_nav.cloud import PointCloud
from pivot_nav.config import GeometryConfig, PivotConfig
from pivot_nav.terrain import LocalMap, assess_geometry, single_scan_map
from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan


def _scene() -> tuple[PointCloud, tuple[float, ...]]:
    rng = np.random.default_rng(3)
    boxes = (
        SceneBox(center=(6.0, 0.0), size=(0.8, 0.8, 0.9), porosity=0.0),
        SceneBox(center=(-5.0, 4.0), size=(1.5, 1.5, 0.8), porosity=1.0),
    )
    scene = SyntheticScene(slope_deg=3.0, heading=0.2, boxes=boxes)
    return synthetic_scan(scene, rng=rng), scene.sensor_pose


def test_single_scan_map_is_assess_geometry_cell_for_cell_plus_ray_layers() -> None:
    cloud, pose = _scene()
    cfg = GeometryConfig()
    a = assess_geometry(cloud, pose, cfg)
    b = single_scan_map(cloud, pose, cfg)
    assert b.origin == a.origin and b.shape == a.shape
    for name in ("cost", "lethal", "unknown", "slope", "roughness", "density", "height", "step"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name), err_msg=name)
    sf = b.solid_factor
    rayed = np.isfinite(sf)
    assert 0.05 < rayed.mean() <= 1.0 and (~rayed).any()
    assert ((sf[rayed] >= 0) & (sf[rayed] <= 1)).all()
    assert (b.observations[rayed] > 0).all() and (b.observations[~rayed] == 0).all()
    # The solid box's cells stop rays; open ground around the robot lets them pass.
    i, j = b.world_to_cell(np.array([[6.0 - 0.35, 0.0]]))
    assert sf[i[0], j[0]] > 0.5
    i, j = b.world_to_cell(np.array([[3.0, 0.0]]))
    assert sf[i[0], j[0]] < 0.1
    # accumulate_s = 0: the map is a single-scan one however many scans it is fed.
    off = LocalMap(cfg.model_copy(update={"accumulate_s": 0.0}), near_m=0.0)
    off.update(cloud, (0.0, 5.0, 1.0, 0.0, 0.0, 0.0), t_s=0.0)
    again = off.update(cloud, pose, t_s=0.1)
    np.testing.assert_array_equal(again.cost, a.cost)
    assert off.remembered_points == 0


def test_costmap_keeps_ray_layers_through_save_and_copy(tmp_path: Path) -> None:
    cloud, pose = _scene()
    m = single_scan_map(cloud, pose, GeometryConfig())
    from pivot_nav.costmap import Costmap

    back = Costmap.load(m.save(tmp_path / "m.npz"))
    for name in ("solid_factor", "observations", "age_s"):
        np.testing.assert_array_equal(getattr(back, name), getattr(m, name))
        np.testing.assert_array_equal(getattr(m.copy(), name), getattr(m, name))
    s = m.summary()
    assert 0 < s["observed_fraction"] < 1 and 0 <= s["median_solid_factor"] <= 1


# ----------------------------------------------------------------------------- simulated drives
def _drive(kind: str, stops: np.ndarray, *, cfg: PivotConfig | None = None, world_after: int | None = None):
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.scenario.scenes import make_test_scenario

    cfg = cfg or PivotConfig()
    sc = make_test_scenario(kind, 1, length=30.0, feature_at=15.0)
    env = SimEnvironment(sc, cfg, seed=0)
    local = LocalMap(cfg.geometry, robot=cfg.robot, near_m=cfg.navigation.near_memory_m)
    maps, singles = [], []
    for k, s in enumerate(stops):
        if world_after is not None and k == world_after:
            env.world = env.world.without([o.name for o in env.world.objects])
        env.teleport_along_path(float(s))
        scan, sp = env.scan(record=False), env.sensor_pose()
        maps.append((local.update(scan, sp), sp))
        singles.append(single_scan_map(scan, sp, cfg.geometry, robot=cfg.robot))
    return sc, env, local, maps, singles


def _object_cells(costmap, world) -> np.ndarray:
    from pivot_nav.sim.world import NO_MATERIAL

    X, Y = costmap.cell_centers()
    mat = world.object_material_at(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(X.shape)
    return mat != NO_MATERIAL


def test_fusion_cuts_the_unknown_near_the_robot_by_over_40_percent() -> None:
    _sc, _env, _local, maps, singles = _drive("brush", np.arange(2.0, 8.1, 0.5))

    def unknown_near(m, sp) -> float:
        X, Y = m.cell_centers()
        return float(m.unknown[np.hypot(X - sp[0], Y - sp[1]) <= 15.0].mean())

    fused = np.mean([unknown_near(m, sp) for m, sp in maps[4:]])
    one = np.mean([unknown_near(s, sp) for s, (_m, sp) in zip(singles[4:], maps[4:], strict=True)])
    print(f"unknown within 15 m: fused {fused:.3f}, single scans {one:.3f} ({100 * (fused / one - 1):.0f} %)")
    assert fused < 0.6 * one


def test_low_obstacle_in_the_blind_ring_stays_lethal() -> None:
    # The fallen branch lies across the path at 15 m; the LiDAR (0.25 m ahead of base_link)
    # ends 1.5 m short of it, inside the ~2.3 m ring where it sees no ground.
    stops = np.concatenate([np.arange(8.0, 13.0, 0.5), [13.25]])
    _sc, env, _local, maps, singles = _drive("branch", stops)

    def lethal_near(m, sp) -> float:
        X, Y = m.cell_centers()
        near = _object_cells(m, env.world) & (np.hypot(X - sp[0], Y - sp[1]) <= 2.3)
        assert near.sum() >= 5
        return float(m.lethal[near].mean())

    m, sp = maps[-1]
    fused, one = lethal_near(m, sp), lethal_near(singles[-1], sp)
    print(f"branch cells within 2.3 m lethal: fused {fused:.2f}, single scan {one:.2f}")
    assert fused > 0.6 and fused > one + 0.2
    # And it still blocks: every cell row of the path's corridor across the branch holds a lethal cell.
    _X, Y = m.cell_centers()
    obj = _object_cells(m, env.world) & (np.abs(Y - sp[1]) <= 0.7)
    rows = np.unique(np.nonzero(obj)[0])
    assert all(m.lethal[r][obj[r]].any() for r in rows)


def test_an_obstacle_removed_from_the_world_is_cleared_by_rays() -> None:
    # The wall (3 m high) across the path at 15 m, seen from 9 to 6.5 m away, then gone.
    stops = np.arange(6.0, 14.1, 0.5)
    sc, _env, local, maps, _ = _drive("wall", stops, world_after=6)
    before = maps[5][0]
    li, lj = np.nonzero(before.lethal & _object_cells(before, sc.world))
    assert li.size >= 20  # the wall's face: seen and lethal
    xy = before.cell_to_world(li, lj)

    def still(m) -> float:
        i, j = m.world_to_cell(xy)
        return float(m.lethal[i, j].mean())

    soon, later = still(maps[8][0]), still(maps[-1][0])
    print(
        f"wall cells lethal before removal: {li.size}; still lethal 3 scans after: {soon:.2f}, "
        f"{len(maps) - 7} scans after: {later:.2f}"
    )
    assert soon < 0.5  # rays under what was remembered cleared most of it at once (measured 0.28)
    assert later == 0.0  # and the window let go of the rest (points at the sensor's height)
    assert sum(m.meta["points_cleared"] for m, _ in maps[6:]) > 1000
    assert local.keyframes <= local.cfg.accumulate_scans


def test_vegetation_has_a_lower_solid_factor_than_solid_stoppers() -> None:
    medians = {}
    for kind in ("tall-grass", "brush", "door", "branch", "wall", "rock-in-grass"):
        _sc, env, _l, maps, _s = _drive(kind, np.arange(6.0, 11.1, 1.0))
        m = maps[-1][0]
        cells = _object_cells(m, env.world) & (m.observations >= 3)
        if kind == "rock-in-grass":
            # the rock's cells alone: the world without its other objects (the grass)
            rock = env.world.without([o.name for o in env.world.objects if o.material != "rock"])
            cells &= _object_cells(m, rock)
            kind = "rock"
        sf = m.solid_factor[cells]
        assert sf.size >= 3, kind
        medians[kind] = float(np.median(sf))
        q = np.percentile(sf, [10, 25, 50, 75, 90])
        print(f"{kind}: {sf.size} cells, solid factor p10/25/50/75/90 " + " ".join(f"{v:.2f}" for v in q))
    # measured: tall grass 0.19, brush 0.18 against door 0.57, branch 0.83, wall 0.95, rock 0.80
    assert max(medians["tall-grass"], medians["brush"]) < min(
        medians["door"], medians["branch"], medians["wall"], medians["rock"]
    )
    assert max(medians["tall-grass"], medians["brush"]) < 0.35


def test_memory_stays_flat_over_a_long_drive() -> None:
    cfg = PivotConfig()
    cfg.sim.lidar_rings, cfg.sim.lidar_columns = 32, 512
    _sc, _env, local, maps, _ = _drive("mixed", np.arange(0.0, 28.0, 0.5), cfg=cfg)
    held = [m.meta["points_remembered"] for m, _ in maps]
    assert cfg.geometry.accumulate_scans - 1 <= local.keyframes <= cfg.geometry.accumulate_scans
    assert max(held[30:]) < 1.5 * max(held[12:30])
    assert all(m.shape == maps[0][0].shape for m, _ in maps)


# ----------------------------------------------------------------------------- real scans
def _auroc(pos: np.ndarray, neg: np.ndarray) -> float:
    from scipy.stats import mannwhitneyu

    return float(mannwhitneyu(pos, neg).statistic / (pos.size * neg.size))


@pytest.mark.sample_data
def test_rellis_solid_factor_separates_person_and_fence_from_grass_and_bush(sample_data: Path) -> None:
    base = sample_data / "rellis3d"
    pts = np.fromfile(base / "000104.bin", dtype=np.float32).reshape(-1, 4)
    labels = (np.fromfile(base / "000104.label", dtype=np.uint32) & 0xFFFF).astype(np.int64)
    names = {int(k): str(v) for k, v in yaml.safe_load((base / "rellis.yaml").read_text())["labels"].items()}
    ids = {v: k for k, v in names.items()}
    m = single_scan_map(PointCloud(xyz=pts[:, :3]), None, GeometryConfig())
    # Majority label per cell over the returns in the cell's clearance band.
    i, j = m.world_to_cell(pts[:, :2])
    ok = m.in_bounds(i, j) & (np.linalg.norm(pts[:, :3], axis=1) > 1.0)
    cell = (i * m.shape[1] + j)[ok]
    top_z = pts[ok, 2]
    lab = labels[ok]
    from pivot_nav.terrain import estimate_ground

    zmin = np.full(m.cost.size, np.inf)
    np.minimum.at(zmin, cell, top_z)
    ground = estimate_ground(zmin.reshape(m.shape), GeometryConfig().ground_window).ravel()
    h = top_z - ground[cell]
    band = (h > 0.25) & (h <= 0.83 + 0.2)
    cell, lab = cell[band], lab[band]
    n_cls = max(names) + 1
    counts = np.zeros((m.cost.size, n_cls))
    np.add.at(counts, (cell, lab), 1.0)
    total = counts.sum(axis=1)
    major = counts.argmax(axis=1)
    sf = m.solid_factor.ravel()
    use = (total >= 3) & np.isfinite(sf)
    pos = use & np.isin(major, [ids["person"], ids["fence"]])
    neg = use & np.isin(major, [ids["grass"], ids["bush"]])
    trees = use & (major == ids["tree"])
    print(f"cells: person+fence {pos.sum()}, grass+bush {neg.sum()}, trees {trees.sum()}")
    assert pos.sum() >= 10 and neg.sum() >= 100
    auroc = _auroc(sf[pos], sf[neg])
    tree_auroc = _auroc(sf[trees], sf[neg])
    print(
        f"AUROC person+fence vs grass+bush {auroc:.3f}; trees vs grass+bush {tree_auroc:.3f}; "
        f"medians pos {np.median(sf[pos]):.2f} neg {np.median(sf[neg]):.2f} trees {np.median(sf[trees]):.2f}"
    )
    # Measured 0.853 (trees 0.704): docs/localmap.md, the table of variants.
    assert auroc >= 0.85
    assert np.median(sf[pos]) > np.median(sf[neg])
    # The descriptor's solid-factor scale (and the solid-evidence margin) is the gap between the
    # median person and the median bush cell of this scan, by its stated rule.
    from pivot_nav.config.navigation import PropagateConfig
    from pivot_nav.navigation.descriptor import SOLID_SCALE

    gap = float(np.median(sf[use & (major == ids["person"])]) - np.median(sf[use & (major == ids["bush"])]))
    print(f"median person - median bush: {gap:.3f}")
    assert abs(gap - SOLID_SCALE) < 0.01
    assert PropagateConfig().solid_margin == SOLID_SCALE


@pytest.mark.sample_data
def test_monoforce_and_kitti_scans_give_the_ray_layers(sample_data: Path) -> None:
    base = sample_data / "monoforce" / "marv"
    arr = np.load(next((base / "clouds").glob("*.npz")))["cloud"]
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=-1).reshape(-1, 3)
    cloud = PointCloud.from_columns(xyz, shape=(128, 1024))
    tf = yaml.safe_load((base / "transformations.yaml").read_text())
    mat = {k: np.array([float(v) for v in tf[k]["data"]]).reshape(4, 4) for k in tf}
    pose = np.linalg.inv(mat["T_base_link__base_footprint"]) @ mat["T_base_link__os_sensor"]
    kitti = np.fromfile(sample_data / "kitti" / "000000.bin", dtype=np.float32).reshape(-1, 4)
    for c, p in ((cloud, pose), (PointCloud(xyz=kitti[:, :3]), (0.0, 0.0, 1.73, 0.0, 0.0, 0.0))):
        m = single_scan_map(c, p, GeometryConfig())
        rayed = np.isfinite(m.solid_factor)
        assert rayed.mean() > 0.02
        assert ((m.solid_factor[rayed] >= 0) & (m.solid_factor[rayed] <= 1)).all()
        assert np.isfinite(m.age_s[~m.unknown]).all()


def test_the_navigator_plans_on_the_local_map_and_forgets_it_after_a_takeover() -> None:
    from pivot_nav.navigation import Navigator
    from pivot_nav.planning import TaughtPath

    cfg = PivotConfig()
    cfg.navigation.semantic = False
    path = TaughtPath.from_points(np.array([[0.0, 0.0], [30.0, 0.0]]))
    nav = Navigator(path, cfg, semantic=False)
    assert isinstance(nav.costmapper, LocalMap) and nav.near.radius_m == 0.0
    cloud, pose = _scene()
    nav.costmapper(cloud, pose)
    assert nav.costmapper.updates == 1 and nav.costmapper.keyframes == 1
    nav.resume((0.0, 0.0, 0.0), 1.0)
    assert nav.costmapper.updates == 0 and nav.costmapper.remembered_points == 0
    cfg.geometry.accumulate_s = 0.0
    off = Navigator(path, cfg, semantic=False)
    assert not isinstance(off.costmapper, LocalMap) and off.near.radius_m == cfg.navigation.near_memory_m


def test_time_jumping_back_starts_the_map_afresh() -> None:
    cloud, pose = _scene()
    local = LocalMap(GeometryConfig())
    local.update(cloud, pose, t_s=100.0)
    local.update(cloud, (1.5, 0.0, 1.0, 0.0, 0.0, 0.0), t_s=100.5)
    assert local.keyframes == 2
    m = local.update(cloud, pose, t_s=3.0)  # a replayed bag or a reset clock
    assert local.keyframes == 1 and m.meta["points_remembered"] == 0
    assert np.nanmax(m.age_s) == 0.0


def test_the_fast_update_gives_the_maps_of_the_straightforward_one() -> None:
    """A 24-scan 64 x 1024 drive (a wall removed from the world on the way, so rays clear points):
    the update that bins the union without a copy and concatenates once gives every layer of
    every costmap, bit for bit, and the same points remembered and cleared, as the straightforward
    update that re-bins the union with ``bin_scan``."""
    import dataclasses

    from pivot_nav.costmap import Costmap
    from pivot_nav.sim.env import SimEnvironment
    from pivot_nav.sim.scenario.scenes import make_test_scenario

    cfg = PivotConfig()
    assert (cfg.sim.lidar_rings, cfg.sim.lidar_columns) == (64, 1024)
    env = SimEnvironment(make_test_scenario("wall", 1, length=30.0, feature_at=15.0), cfg, seed=0)
    fast = LocalMap(cfg.geometry, robot=cfg.robot, near_m=cfg.navigation.near_memory_m)
    ref = LocalMap(cfg.geometry, robot=cfg.robot, near_m=cfg.navigation.near_memory_m)
    ref._reference = True
    scalars = ("origin", "resolution", "frame_id", "meta")
    layers = [f.name for f in dataclasses.fields(Costmap) if f.name not in scalars]
    cleared = 0
    for k, s in enumerate(np.arange(2.0, 14.0, 0.5)):
        if k == 16:
            env.world = env.world.without([o.name for o in env.world.objects])
        env.teleport_along_path(float(s))
        scan, sp = env.scan(record=False), env.sensor_pose()
        a, b = fast.update(scan, sp, t_s=0.5 * k), ref.update(scan, sp, t_s=0.5 * k)
        assert a.origin == b.origin
        for name in layers:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"scan {k}: {name}")
        for key in ("points_used", "points_remembered", "points_cleared", "keyframes", "rays_traced"):
            assert a.meta[key] == b.meta[key], (k, key)
        cleared += a.meta["points_cleared"]
    assert fast.remembered_points == ref.remembered_points > 0
    assert cleared > 0 and fast.keyframes == ref.keyframes > 1


def test_the_voxel_counters_scroll_with_the_grid() -> None:
    from pivot_nav.terrain.geometry import Grid

    scene = SyntheticScene(boxes=(SceneBox(center=(4.0, 1.5), size=(1.0, 1.0, 1.0)),))
    cloud = synthetic_scan(scene, rng=np.random.default_rng(3), rings=16, columns=256)
    local = LocalMap(GeometryConfig(), near_m=0.0)
    local.update(cloud, scene.sensor_pose, t_s=0.0)
    g, ns = local._grid, local._nslices
    assert g is not None and ns == 4  # a Warthog's 0.25-1.03 m band in 0.2 m voxels
    before = local._hits.reshape(*g.shape, ns).copy()
    assert before.sum() > 0
    # The grid moves 3 cells along x and 2 along y: each voxel's counts stay with its place.
    r = g.resolution
    local._scroll(Grid(g.origin_x + 3 * r, g.origin_y + 2 * r, r, g.height, g.width))
    after = local._hits.reshape(*g.shape, ns)
    assert np.array_equal(after[:-2, :-3], before[2:, 3:])
    assert not after[-2:].any() and not after[:, -3:].any()


# ----------------------------------------------------------------------------- ray bundles
def test_ray_bundles_change_the_fused_map_by_little_and_a_single_scan_not_at_all() -> None:
    """Bundles (geometry.ray_bundle_m) stand in for the rays near the sensor only where every cell
    they cross has its own ground: on a fused drive they are used and move few cells; a single
    scan has no ground in its blind ring, so none is used and its map is the same bit for bit."""
    stops = np.arange(6.0, 10.1, 1.0)
    runs = {}
    for radius in (0.0, 3.0):
        cfg = PivotConfig()
        cfg.geometry.ray_bundle_m = radius
        runs[radius] = _drive("brush", stops, cfg=cfg)
    whole, bundled = runs[0.0][3], runs[3.0][3]
    assert all(m.meta["ray_bundles"] == 0 for m, _ in whole)
    used = [m.meta["ray_bundles"] for m, _ in bundled[2:]]
    assert min(used) > 500, used  # thousands of rays share a few thousand bundles
    pairs = zip(whole[2:], bundled[2:], strict=True)
    walked = [(a.meta["ray_cells"], b.meta["ray_cells"]) for (a, _), (b, _) in pairs]
    assert all(0 < b < a for a, b in walked), walked  # the cells walked: what the ray stage costs
    diffs, lethal, cells = [], 0, 0
    for (a, _), (b, _) in zip(whole[2:], bundled[2:], strict=True):
        both = np.isfinite(a.solid_factor) & np.isfinite(b.solid_factor)
        diffs.append(np.abs(a.solid_factor - b.solid_factor)[both])
        lethal += int((a.lethal != b.lethal).sum())
        cells += int((~a.unknown).sum())
    d = np.concatenate(diffs)
    p99 = np.percentile(d, 99)
    print(f"bundles per scan {used}; |d solid| p99 {p99:.4f} max {d.max():.3f}; lethal diff {lethal}/{cells}")
    assert p99 < 0.01 and (d > 0.05).mean() < 0.001
    assert lethal <= 0.001 * cells
    for a, b in zip(runs[0.0][4], runs[3.0][4], strict=True):  # the single scans
        assert b.meta["ray_bundles"] == 0
        assert a.meta["ray_cells"] == b.meta["ray_cells"] > 0
        np.testing.assert_array_equal(a.solid_factor, b.solid_factor)
        np.testing.assert_array_equal(a.observations, b.observations)


@pytest.mark.parametrize("far", [False, True])
def test_voxel_centroids_merge_each_voxel_in_order_of_first_appearance(far: bool) -> None:
    """The ray and keyframe voxels: every voxel's centroid and count, numbered as first met,
    with the packed hash table (a scan's extent) and the wide one (a box of voxels too big to
    pack: a point 100 km out at a 1 cm voxel)."""
    from pivot_nav.terrain import raykernels

    rng = np.random.default_rng(7)
    pts = rng.uniform(-20.0, 20.0, (5000, 3)).astype(np.float32)
    pts = np.concatenate([pts, pts[:2000] + np.float32(0.001)])  # shared voxels, mostly
    voxel = 0.01 if far else 0.5
    if far:
        pts[0, 0] = np.float32(1.0e5)
    out, weight = raykernels.voxel_centroids(pts, voxel)
    keys = np.floor(pts.astype(np.float64) * (1.0 / voxel)).astype(np.int64)
    _, first, inverse, counts = np.unique(
        keys, axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    order = np.argsort(first)  # voxels in order of first appearance
    sums = np.zeros((counts.shape[0], 3))
    np.add.at(sums, inverse.reshape(-1), pts.astype(np.float64))
    assert out.shape == (counts.shape[0], 3)
    assert 2000 < out.shape[0] < pts.shape[0]
    np.testing.assert_array_equal(weight, counts[order].astype(np.float32))
    np.testing.assert_allclose(out, (sums / counts[:, None])[order], rtol=0, atol=1e-4)


# ----------------------------------------------------------------------------- ray threads
def test_the_ray_walks_give_the_same_map_on_any_number_of_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """geometry.ray_threads: each thread sums its share of the rays' pass-throughs apart (whole
    numbers, so exactly) and the sums are added once, so a drive with bundles gives every layer
    of every map bit for bit on 1 and on 3 threads (numba's count raised to 3 here, so the
    walks split three ways even where the test worker runs one numba thread)."""
    import dataclasses

    import numba

    from pivot_nav.costmap import Costmap

    stops = np.arange(6.0, 9.1, 1.0)
    real = numba.get_num_threads
    monkeypatch.setattr(numba, "get_num_threads", lambda: max(3, real()))
    runs = {}
    for threads in (1, 3):
        cfg = PivotConfig()
        cfg.geometry.ray_threads = threads
        runs[threads] = _drive("brush", stops, cfg=cfg)[3]
    layers = [
        f.name
        for f in dataclasses.fields(Costmap)
        if f.name not in ("origin", "resolution", "frame_id", "meta")
    ]
    for (a, _), (b, _) in zip(runs[1], runs[3], strict=True):
        assert (a.meta["ray_threads"], b.meta["ray_threads"]) == (1, 3)
        assert (
            a.meta["ray_cells"] == b.meta["ray_cells"] > 0 and a.meta["ray_bundles"] == b.meta["ray_bundles"]
        )
        for name in layers:
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert np.nanmax(runs[3][-1][0].observations) > 1.0


def test_one_map_at_a_time_walks_on_several_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    import numba

    from pivot_nav.terrain import localmap

    monkeypatch.setattr(numba, "get_num_threads", lambda: 4)
    with localmap._ray_threads(1) as n:
        assert n == 1 and not localmap._PARALLEL.locked()
    with localmap._ray_threads(0) as n:
        assert n == 4 and localmap._PARALLEL.locked()  # numba's count, and the walks' lock held
        with localmap._ray_threads(2) as m:
            assert m == 1  # another map meanwhile: one thread, the same map
        assert localmap._PARALLEL.locked()
    assert not localmap._PARALLEL.locked()
    with localmap._ray_threads(8) as n:
        assert n == 4  # capped at numba's count
    with pytest.raises(RuntimeError), localmap._ray_threads(0):
        raise RuntimeError("an update that fails")
    assert not localmap._PARALLEL.locked()  # released all the same
