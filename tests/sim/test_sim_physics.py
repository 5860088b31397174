"""Simulator physics: LiDAR geometry, porous vegetation, intensity, robot response, collisions."""

from __future__ import annotations

import numpy as np
import pytest

from pivot_nav.config import PivotConfig
from pivot_nav.sim.env import SimEnvironment
from pivot_nav.sim.lidar import Lidar
from pivot_nav.sim.materials import MATERIALS, NO_MATERIAL
from pivot_nav.sim.recorder import MemoryRecorder
from pivot_nav.sim.scenario import make_test_scenario
from pivot_nav.sim.world import WorldBuilder, WorldObject

H = 0.95


def _flat(material: str = "asphalt") -> WorldBuilder:
    return WorldBuilder((-30.0, -30.0, 30.0, 30.0), resolution=0.1, ground_material=material)


def _scan(world, pose=(0.0, 0.0, H, 0.0, 0.0, 0.0), seed: int = 0, **kw):
    lidar = Lidar(**kw)
    cloud = lidar.scan(world, pose, np.random.default_rng(seed))
    return lidar, cloud


def test_wall_at_10m_returns_10m_within_noise() -> None:
    b = _flat()
    b.add(WorldObject.segment("wall", "building-wall", (10.15, -6.0), (10.15, 6.0), 0.3, top=4.0))
    _lidar, cloud = _scan(b.build(), range_noise=0.015)
    xyz = cloud.xyz.reshape(64, 1024, 3)
    mat = cloud.fields["material"].reshape(64, 1024)
    wall = MATERIALS.id("building-wall")
    fwd = xyz[:, 508:516][mat[:, 508:516] == wall]
    assert fwd.shape[0] > 100
    # Horizontal distance to the face at x = 10 m: range noise (1.5 cm) only.
    assert np.median(fwd[:, 0]) == pytest.approx(10.0, abs=0.01)
    assert np.abs(fwd[:, 0] - 10.0).max() < 0.08
    # Highest beam reaching the wall at +22.5 deg: 10 tan(22.5) + 0.95 = 5.09 m > 4 m top, so some miss.
    assert fwd[:, 2].max() < 4.0 - H + 0.05


def test_ground_appears_at_the_right_height_for_each_ring() -> None:
    lidar, cloud = _scan(_flat().build(), range_noise=0.0)
    xyz = cloud.xyz.reshape(64, 1024, 3)
    checked = 0
    for ring, el in enumerate(lidar.elevation):
        expect = H / np.tan(-el) if el < 0 else np.inf
        if not 0.6 < expect < 25.0:
            continue
        pts = xyz[ring]
        assert np.isfinite(pts[:, 0]).all()
        np.testing.assert_allclose(pts[:, 2], -H, atol=1e-3)
        np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), expect, rtol=1e-3, atol=2e-3)
        checked += 1
    assert checked >= 25
    # Upward beams see nothing in an empty world.
    assert np.isnan(xyz[lidar.elevation > 0.01]).all()


def test_tall_grass_is_partly_penetrated_and_looks_occupied_but_is_traversable() -> None:
    sc = make_test_scenario("tall-grass", 0)
    grass = sc.obstacles[0]
    x0 = float(grass.polygon[:, 0].min())
    x1 = float(grass.polygon[:, 0].max())
    env = SimEnvironment(sc, PivotConfig(), seed=0)
    env.teleport((x0 - 6.0, 0.0, 0.0), count_distance=False)
    cloud = env.scan(record=False)
    pts = cloud.transformed(np.eye(3), env.sensor_pose(true=True)[:3]).xyz
    mat = cloud.fields["material"]
    tg = MATERIALS.id("tall-grass")
    ok = np.isfinite(pts[:, 0]) & (np.abs(pts[:, 1]) < 4.0)
    inside = ok & (pts[:, 0] > x0 + 0.3) & (pts[:, 0] < x1) & (mat == tg)
    behind = ok & (pts[:, 0] > x1 + 0.2)
    # Rays stop inside the patch (not only on its face) and some pass through it.
    assert inside.sum() > 300
    assert behind.sum() > 5
    band = inside & (pts[:, 2] > 0.3) & (pts[:, 2] < 1.2)
    assert band.sum() > 200
    # Ground truth: traversable; and the robot really drives through it.
    assert grass.traversable
    assert sc.is_traversable_region(grass.polygon)
    for _ in range(320):
        r = env.step(1.0, 0.0, 0.05)
        assert not r.collided
    assert env.true_pose[0] > x1


def test_geometric_costmap_marks_tall_grass_high_cost() -> None:
    from pivot_nav import terrain

    cfg = PivotConfig()
    sc = make_test_scenario("tall-grass", 0)
    grass = sc.obstacles[0]
    x0 = float(grass.polygon[:, 0].min())
    env = SimEnvironment(sc, cfg, seed=1)
    env.teleport((x0 - 5.0, 0.0, 0.0), count_distance=False)
    cmap = terrain.assess_geometry(env.scan(record=False), env.sensor_pose(), cfg.geometry, robot=cfg.robot)
    front = np.array([[x0 + 0.2, -2.0], [x0 + 2.0, -2.0], [x0 + 2.0, 2.0], [x0 + 0.2, 2.0]])
    mask = cmap.polygon_mask(front)
    high = cmap.lethal[mask] | (cmap.cost[mask] >= 0.7)
    # The false positive PIVOT fixes: most of the patch front is lethal / high cost.
    assert high.mean() > 0.5
    assert sc.is_traversable_region(front)


def test_vegetation_is_brighter_than_asphalt() -> None:
    b = _flat("asphalt")
    b.add(WorldObject.box("grass", "tall-grass", (0.0, 8.0), (6.0, 4.0), top=1.0))
    _, cloud = _scan(b.build())
    mat = cloud.fields["material"]
    veg = cloud.intensity[mat == MATERIALS.id("tall-grass")]
    asp = cloud.intensity[mat == MATERIALS.id("asphalt")]
    assert veg.size > 100 and asp.size > 1000
    assert np.median(veg) > 3.0 * np.median(asp)
    assert (cloud.fields["material"][~cloud.valid_mask()] == NO_MATERIAL).all()


def _drive(kind: str, seconds: float = 8.0, v: float = 1.0) -> dict[str, np.ndarray]:
    sc = make_test_scenario(kind, 3)
    rec = MemoryRecorder()
    env = SimEnvironment(sc, PivotConfig(), seed=3, recorder=rec)
    env.teleport((2.0, 0.0, 0.0), count_distance=False)
    t_settled = env.time_ns + 2_000_000_000
    while env.time_ns < t_settled + seconds * 1e9:
        env.step(v, 0.0, 0.05)
    a = rec.arrays()
    t_ok = a["battery_t"] > t_settled
    imu_ok = a["imu_t"] > t_settled
    odom_ok = a["odom_t"] > t_settled
    cmd_ok = a["cmd_t"] > t_settled
    acc = a["accel"][imu_ok]
    return {
        "power": np.mean(a["voltage"][t_ok] * a["current"][t_ok]),
        "vibration": float(np.sum(np.var(acc, axis=0))),
        "slip": abs(float(np.mean(a["cmd_v"][cmd_ok]) - np.mean(a["odom_v"][odom_ok]))),
    }


def test_power_vibration_and_slip_follow_the_terrain() -> None:
    asphalt, mud, gravel = _drive("asphalt"), _drive("mud"), _drive("gravel")
    assert mud["power"] > asphalt["power"] + 100.0
    assert gravel["vibration"] > 5.0 * asphalt["vibration"]
    assert mud["slip"] > asphalt["slip"] + 0.15
    assert asphalt["slip"] < 0.05


def test_power_on_tall_grass_exceeds_asphalt() -> None:
    cfg = PivotConfig()
    rec_a, rec_g = MemoryRecorder(), MemoryRecorder()
    for kind, rec in (("asphalt", rec_a), ("tall-grass", rec_g)):
        sc = make_test_scenario(kind, 0)
        env = SimEnvironment(sc, cfg, seed=0, recorder=rec)
        env.teleport((20.2, 0.0, 0.0), count_distance=False)
        t_end = env.time_s + 3.0
        while env.time_s < t_end:
            env.step(1.0, 0.0, 0.05)
        assert env.robot.surface is not None
        assert env.world.materials.name(env.robot.surface.material) == (
            "asphalt" if kind == "asphalt" else "tall-grass"
        )
    pa, pg = (np.mean(np.prod(np.asarray(r.battery_vi)[10:], axis=1)) for r in (rec_a, rec_g))
    assert pg > pa + 150.0


def test_collision_with_a_wall_stops_the_robot() -> None:
    sc = make_test_scenario("wall", 0)
    env = SimEnvironment(sc, PivotConfig(), seed=0)
    hit = False
    for _ in range(600):
        hit |= env.step(1.0, 0.0, 0.05).collided
    assert hit and env.collisions > 0
    # Wall face at s = 20 m; the front of the 1.52 m robot stops at it.
    assert env.true_pose[0] + 0.76 == pytest.approx(20.0, abs=0.12)
    assert env.velocity[0] == 0.0
    assert not sc.is_traversable_region(sc.obstacles[0].polygon)


def _surface_reference(robot, world):
    """The footprint average written out with the world's own lookups (numpy, point by point)."""
    mats, st = world.materials, robot.state
    cells = world.posed_cells(robot._surface_pts, st.x, st.y, st.yaw)
    obj, ground = world.object_material_in(*cells), world.ground_material_in(*cells)
    use_obj = (obj != NO_MATERIAL) & mats.traversable[np.where(obj != NO_MATERIAL, obj, 0)]
    m = np.where(use_obj, obj, ground)
    drag = np.where(use_obj, mats.drag[np.where(use_obj, obj, 0)], 0.0)
    keys = ("rolling_resistance", "roughness", "slip", "friction")
    return (
        int(np.argmax(np.bincount(m))),
        [float(np.mean(getattr(mats, k)[m])) for k in keys],
        float(np.mean(drag)),
    )


def test_footprint_kernels_match_the_world_lookups_on_a_woods_trail() -> None:
    from pivot_nav.sim.robot import Robot, RobotState
    from pivot_nav.sim.scenario import make_route

    cfg = PivotConfig()
    sc = make_route(5, segment="woods", cfg=cfg)
    world = sc.world
    robot = Robot(cfg.robot, cfg.sim.response)
    rng = np.random.default_rng(7)
    path = np.asarray(sc.taught_path, dtype=float)[:, :2]
    kinds, hits, relief = set(), 0, 0.0
    for k in range(400):
        x, y = path[rng.integers(len(path))] + rng.normal(0.0, 1.5, 2)
        if k % 50 == 0:
            x, y = world.origin[0] - 0.4, world.origin[1] + 3.0  # partly off the raster
        robot.state = RobotState(x=float(x), y=float(y), yaw=float(rng.uniform(-np.pi, np.pi)))
        surf = robot.surface_at(world)
        material, props, drag = _surface_reference(robot, world)
        kinds.add(material)
        assert surf.material == material
        np.testing.assert_allclose(
            [surf.rolling_resistance, surf.roughness, surf.slip, surf.friction], props, rtol=1e-12, atol=1e-15
        )
        assert surf.drag == pytest.approx(drag, rel=1e-12, abs=1e-15)
        st = robot.state
        cells = world.posed_cells(robot._contact_pts, st.x, st.y, st.yaw)
        band = {"clearance": cfg.sim.response.collision_height, "height": cfg.robot.height}
        ref = bool(world.blocking_in(*cells, **band).any())
        assert robot.collides(world, st.x, st.y, st.yaw) == ref
        hits += ref
        heights = world.posed_ground_heights(robot._slope_pts, st.x, st.y, st.yaw)
        ref_z = world.ground_height_in(*world.posed_cells(robot._slope_pts, st.x, st.y, st.yaw))
        np.testing.assert_array_equal(heights, ref_z)
        relief += float(np.ptp(ref_z))
    assert len(kinds) >= 3 and 0 < hits < 400  # several materials under the wheels, some contact
    assert relief > 1.0  # the ground under the four settle points is not flat everywhere


def test_sub_steps_in_one_kernel_call_equal_one_call_each() -> None:
    """The simulator advances a control period's sub-steps in one kernel call; the state, the
    outputs and the random draws are those of one step at a time (through brush, into a door)."""
    from pivot_nav.sim._physics import N_PRM, OUT_FIELDS
    from pivot_nav.sim.robot import Robot, RobotState

    cfg = PivotConfig()
    for kind in ("brush", "door"):
        sc = make_test_scenario(kind, 0, cfg=cfg)
        x, y, yaw = sc.pose_at(18.5)
        one, many = (Robot(cfg.robot, cfg.sim.response, RobotState(x=x, y=y, yaw=yaw)) for _ in range(2))
        assert one._prm.shape == (N_PRM,)
        rng_one, rng_many = np.random.default_rng(5), np.random.default_rng(5)
        hits = 0
        for v, w in [(1.0, 0.0)] * 6 + [(0.8, 0.4), (0.0, 0.0), (-0.5, -0.2)]:
            rows = []
            for _ in range(5):
                hits += one.step(sc.world, v, w, 0.05, rng_one)
                rows.append((one.state.x, one.state.y, one.state.yaw, one.slip, one.power_w, one.collided))
            out = many.advance(sc.world, v, w, 0.05, 5, rng_many)
            many.load(out[-1])
            col = {name: out[:, i] for i, name in enumerate(OUT_FIELDS)}
            names = ("x", "y", "yaw", "slip", "power_w")
            got = list(zip(*(col[k] for k in names), col["collided"] != 0, strict=True))
            assert got == rows
            assert vars(many.state) == vars(one.state) and many.surface == one.surface
        assert (hits > 0) == (kind == "door")
