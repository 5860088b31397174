"""Geometric terrain assessment on synthetic scans with known answers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pivot_nav.cloud import PointCloud
from pivot_nav.config import GeometryConfig, RobotConfig
from pivot_nav.costmap import Costmap
from pivot_nav.terrain import TerrainError, assess_geometry, estimate_ground
from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan

CFG = GeometryConfig()


def _assess(scene: SyntheticScene, seed: int = 1, **scan_kw: float) -> Costmap:
    cloud = synthetic_scan(scene, rng=np.random.default_rng(seed), **scan_kw)
    return assess_geometry(cloud, scene.sensor_pose, CFG)


def _annulus(m: Costmap, r0: float, r1: float) -> np.ndarray:
    X, Y = m.cell_centers()
    r = np.hypot(X, Y)
    return (r >= r0) & (r < r1) & ~m.unknown


def _rect(m: Costmap, x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return m.polygon_mask(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))


def test_flat_plane_is_cheap_and_never_lethal() -> None:
    m = _assess(SyntheticScene())
    known = ~m.unknown
    assert m.shape == (200, 200) and m.resolution == pytest.approx(0.2)
    assert m.origin == pytest.approx((-20.0, -20.0))
    assert known.sum() > 5000
    assert m.cost[known].max() < 0.1
    assert not m.lethal.any()
    assert np.nanmedian(np.degrees(m.slope)) < 0.5
    assert np.nanmedian(m.height[known]) == pytest.approx(0.0, abs=0.03)
    # The ground directly below a 1 m high sensor with a 22.5 deg lower field of view is unseen.
    assert m.lookup(np.array([[0.5, 0.0]]))["unknown"][0]


@pytest.mark.parametrize("slope_deg", [5.0, 10.0, 20.0])
def test_ramp_slope_within_one_degree(slope_deg: float) -> None:
    m = _assess(SyntheticScene(slope_deg=slope_deg, heading=0.3), range_noise=0.02)
    sel = _annulus(m, 3.0, 15.0) & np.isfinite(m.slope)
    err = np.abs(np.degrees(m.slope[sel]) - slope_deg)
    assert sel.sum() > 1000
    assert np.median(err) < 0.3
    assert np.percentile(err, 99) < 1.0
    assert not m.lethal.any()
    # Cost grows with slope: the normalised slope term plus a little step between cells.
    slope_term = CFG.slope_weight * slope_deg / CFG.max_slope_deg
    assert slope_term <= np.median(m.cost[sel]) <= slope_term + 0.1


def test_roughness_grows_with_surface_noise() -> None:
    medians = []
    for sigma in (0.0, 0.01, 0.02, 0.04):
        m = _assess(SyntheticScene(), surface_noise=sigma)
        medians.append(float(np.nanmedian(m.roughness[_annulus(m, 3.0, 12.0)])))
    assert all(b > a for a, b in itertools.pairwise(medians))
    # Residual std about the plane recovers the surface noise (clipped a little at 0.04 m).
    assert medians[2] == pytest.approx(0.02, abs=0.004)
    assert medians[3] == pytest.approx(0.04, abs=0.008)


def test_box_is_lethal_and_inflated_by_the_footprint() -> None:
    box = SceneBox(center=(5.0, 0.0), size=(1.0, 1.0, 0.6))
    m = _assess(SyntheticScene(boxes=(box,)))
    footprint = _rect(m, 4.5, 5.5, -0.5, 0.5)
    seen = footprint & ~m.unknown
    assert seen.sum() >= 12
    assert m.lethal[seen].mean() >= 0.9
    # Front edge (x 4.5..4.7) holds the box face: every cell lethal.
    assert m.lethal[_rect(m, 4.5, 4.7, -0.5, 0.5)].all()
    assert np.nanmax(m.height[seen]) == pytest.approx(0.6, abs=0.05)
    # Nothing lethal away from the box.
    far = ~_rect(m, 4.3, 5.7, -0.7, 0.7)
    assert not m.lethal[far].any()
    robot = RobotConfig()
    inflated = m.inflate(robot.inscribed_radius)
    ring = _rect(inflated, 4.0, 4.4, -0.3, 0.3)  # in front of the box, within 0.69 m
    assert inflated.lethal[ring].all() and inflated.inscribed[ring].all()
    assert not m.lethal[ring].any()
    assert not inflated.lethal[_rect(inflated, 3.0, 3.6, -0.3, 0.3)].any()


def test_branch_three_metres_up_is_not_lethal() -> None:
    branch = SceneBox(center=(6.0, 0.0), size=(0.2, 4.0, 0.2), base=3.0)
    m = _assess(SyntheticScene(boxes=(branch,)))
    under = _rect(m, 5.9, 6.1, -2.0, 2.0)
    assert not m.lethal.any()
    assert (~m.unknown[under]).all()
    assert m.cost[under].max() < 0.1
    assert m.meta["points_overhang"] > 200


@pytest.mark.parametrize("distance", [3.0, 4.0, 5.0])
def test_low_log_across_the_path_is_lethal_along_its_length(distance: float) -> None:
    # A log 32 cm high (7 cm above the 25 cm clearance band), 25 cm thick, 4 m long, seen
    # head-on: the lower part of its face is in the ground band and lifts its own plane fit.
    log = SceneBox(center=(distance, 0.0), size=(0.25, 4.0, 0.32))
    m = _assess(SyntheticScene(boxes=(log,), sensor_height=1.1), rings=64, columns=1024, range_noise=0.01)
    rows = [
        m.lethal[_rect(m, distance - 0.3, distance + 0.3, y - 0.1, y + 0.1)].any()
        for y in np.arange(-1.0, 1.01, 0.2)
    ]
    assert all(rows), rows  # no gap the robot could be planned through
    X, _ = m.cell_centers()
    assert (np.abs(X[m.lethal] - distance) <= 0.3).all()  # and nothing lethal elsewhere


def test_porous_vegetation_is_occupied() -> None:
    grass = SceneBox(center=(6.0, 0.0), size=(2.0, 2.0, 1.0), porosity=1.0)
    m = _assess(SyntheticScene(boxes=(grass,)))
    inside = _rect(m, 5.0, 7.0, -1.0, 1.0) & ~m.unknown
    assert inside.sum() >= 80
    assert m.lethal[inside].mean() >= 0.85
    assert m.cost[inside & m.lethal].min() == 1.0
    assert not m.lethal[~_rect(m, 4.8, 7.2, -1.2, 1.2)].any()


def test_tall_obstacle_points_stay_out_of_the_ground_planes() -> None:
    # A 1.5 m post on a 10 deg ramp: its points above the ground band never enter a plane
    # fit, so cells beyond the 3x3 plane support of the post keep the ramp's slope.
    post = SceneBox(center=(6.1, 0.1), size=(0.2, 0.2, 1.5))
    m = _assess(SyntheticScene(slope_deg=10.0, boxes=(post,)))
    i, j = (int(v[0]) for v in m.world_to_cell(np.array([[6.1, 0.1]])))
    assert m.lethal[i, j]
    ring = np.zeros(m.shape, bool)
    ring[i - 3 : i + 4, j - 3 : j + 4] = True
    ring[i - 1 : i + 2, j - 1 : j + 2] = False
    s = np.degrees(m.slope[ring & np.isfinite(m.slope)])
    assert s.size >= 15
    assert np.median(np.abs(s - 10.0)) < 0.5


def test_pose_moves_the_grid_and_meta_counts_points() -> None:
    scene = SyntheticScene()
    cloud = synthetic_scan(scene, rng=np.random.default_rng(3))
    n_nan = int((~cloud.valid_mask()).sum())
    pose = (10.0, -4.0, 1.0, 0.0, 0.0, 0.5)
    m = assess_geometry(cloud, pose, CFG)
    assert m.origin == pytest.approx((10.0 - 20.0, -4.0 - 20.0))
    assert m.meta["points_in"] == len(cloud) == 128 * 1024
    assert m.meta["dropped_nonfinite"] == n_nan > 0
    assert m.meta["points_used"] == (
        m.meta["points_ground"] + m.meta["points_band"] + m.meta["points_overhang"]
    )
    assert m.meta["elapsed_ms"] > 0
    stages = m.meta["stages_ms"]
    assert list(stages) == ["setup", "bin", "ground", "classify", "planes", "fuse", "costmap"]
    assert all(v >= 0 for v in stages.values()) and sum(stages.values()) <= m.meta["elapsed_ms"]
    # Observed cells: every known cell, plus cells holding only overhang points.
    assert m.meta["cells_observed"] >= int((~m.unknown).sum()) > 5000
    ref = assess_geometry(cloud, scene.sensor_pose, CFG)
    # Same flat world seen from another pose: same statistics.
    assert (~m.unknown).sum() == pytest.approx((~ref.unknown).sum(), rel=0.02)
    assert not m.lethal.any()
    # A 4x4 matrix and a planar pose give the same map as the 6-vector.
    mat = np.eye(4)
    mat[:3, 3] = (0.0, 0.0, 1.0)
    same = assess_geometry(cloud, mat, CFG)
    assert np.array_equal(same.lethal, ref.lethal) and np.allclose(same.cost, ref.cost)


def test_voxel_downsampling_keeps_the_answer() -> None:
    scene = SyntheticScene(slope_deg=10.0)
    cloud = synthetic_scan(scene, rng=np.random.default_rng(4))
    m = assess_geometry(cloud, scene.sensor_pose, GeometryConfig(voxel_size=0.1))
    assert m.meta["points_used"] < 0.8 * assess_geometry(cloud, scene.sensor_pose, CFG).meta["points_used"]
    sel = _annulus(m, 3.0, 12.0) & np.isfinite(m.slope)
    assert np.median(np.degrees(m.slope[sel])) == pytest.approx(10.0, abs=0.5)


def test_range_limits_and_empty_cloud() -> None:
    pts = np.array([[0.3, 0.0, -0.5], [5.0, 0.0, -1.0], [70.0, 0.0, -1.0]], np.float32)
    m = assess_geometry(PointCloud(xyz=pts), None, CFG)
    assert m.meta["points_used"] == 1
    assert m.unknown.sum() == m.cost.size - 1
    empty = assess_geometry(PointCloud(xyz=np.zeros((0, 3), np.float32)), None, CFG)
    assert empty.unknown.all() and not empty.lethal.any()
    assert np.all(empty.cost == CFG.unknown_cost)


@pytest.mark.parametrize("pose", [(1.0, 2.0), np.full((4, 4), 2.0), (0, 0, np.nan)])
def test_bad_pose_raises_typed_error(pose: object) -> None:
    cloud = PointCloud(xyz=np.zeros((1, 3), np.float32))
    with pytest.raises(TerrainError, match="pose"):
        assess_geometry(cloud, pose, CFG)


def test_ground_opening_removes_narrow_objects_and_keeps_slopes() -> None:
    xx = np.mgrid[0:30, 0:30][1].astype(float)
    ramp = 0.05 * xx
    bumped = ramp.copy()
    bumped[10:13, 10:13] += 1.0  # 3 cells wide, narrower than the window
    bumped[20, 20] = np.inf  # empty cell
    g = estimate_ground(bumped, 7)
    interior = np.s_[3:-3, 3:-3]
    assert np.allclose(g[interior][np.isfinite(g[interior])], ramp[interior][np.isfinite(g[interior])])
    assert g[11, 11] == pytest.approx(ramp[11, 11])


def test_config_rejects_even_windows() -> None:
    with pytest.raises(ValueError, match="odd"):
        GeometryConfig(ground_window=6)


@pytest.mark.parametrize("window", [1, 3, 7])
def test_ground_opening_matches_scipy_grey_opening(window: int) -> None:
    from scipy import ndimage

    rng = np.random.default_rng(5)
    zmin = rng.normal(0.0, 1.0, (40, 57))
    zmin[rng.random(zmin.shape) < 0.4] = np.inf  # empty cells
    zmin[5:20, 20:40] = np.inf  # an unseen patch wider than the window
    eroded = ndimage.minimum_filter(zmin, size=window, mode="constant", cval=np.inf)
    eroded[~np.isfinite(zmin)] = -np.inf
    want = ndimage.maximum_filter(eroded, size=window, mode="constant", cval=-np.inf)
    want[np.isinf(want)] = np.nan
    got = estimate_ground(zmin, window)
    assert got.dtype == np.float64
    assert np.array_equal(got, want, equal_nan=True)
    assert np.isnan(got).sum() == np.isnan(want).sum() > 0


def test_climbable_curb_is_not_lethal_but_a_steep_ramp_is() -> None:
    # A 0.14 m curb across the way: the plane fitted over its edge is steep, but the surface
    # rises less than max_step around it, so it is a step the robot can climb.
    curb = SceneBox(center=(6.0, 0.0), size=(0.2, 8.0, 0.14))
    m = _assess(SyntheticScene(boxes=(curb,)), range_noise=0.01)
    near = _rect(m, 5.4, 6.6, -3.0, 3.0) & ~m.unknown
    assert near.sum() > 20
    assert not m.lethal[near].any()
    assert np.nanmax(np.degrees(m.slope[near])) > CFG.max_slope_deg  # the fit alone says steep
    # A sustained 35 degree ramp rises far more than max_step within the support: lethal.
    ramp = _assess(SyntheticScene(slope_deg=35.0), range_noise=0.01)
    sel = _annulus(ramp, 3.0, 8.0) & np.isfinite(ramp.slope)
    assert sel.sum() > 200
    assert ramp.lethal[sel].mean() > 0.9


def test_self_crop_drops_the_robots_own_returns_in_the_sensor_frame() -> None:
    # A post 2.5 m ahead of the sensor, as a robot's own arm or payload would be.
    mast = SceneBox(center=(2.5, 0.0), size=(0.4, 0.4, 0.6))
    scene = SyntheticScene(boxes=(mast,))
    cloud = synthetic_scan(scene, rng=np.random.default_rng(1))
    # One NaN return, inside the box: non-finite, not self.
    xyz = np.vstack([cloud.xyz, np.array([[2.5, 0.0, np.nan]], np.float32)])
    cloud = PointCloud(xyz=xyz)
    plain = assess_geometry(cloud, scene.sensor_pose, CFG)
    box = (2.2, 2.8, -0.3, 0.3, -5.0, 5.0)  # sensor frame: x forward, y left, z up
    cropped = assess_geometry(cloud, scene.sensor_pose, CFG.model_copy(update={"self_crop": box}))
    under = _rect(plain, 2.3, 2.7, -0.2, 0.2)
    assert plain.lethal[under].mean() > 0.9 and plain.meta["dropped_self"] == 0
    assert not cropped.lethal[under].any() and cropped.unknown[under].all()
    p = cloud.xyz
    expected = int(((p[:, 0] > 2.2) & (p[:, 0] < 2.8) & (np.abs(p[:, 1]) < 0.3) & np.isfinite(p[:, 2])).sum())
    assert cropped.meta["dropped_self"] == expected > 50
    assert cropped.meta["dropped_nonfinite"] == plain.meta["dropped_nonfinite"] >= 1
    assert cropped.meta["points_used"] == plain.meta["points_used"] - expected
    # Away from the box nothing changes.
    far = ~_rect(plain, 1.5, 3.5, -1.0, 1.0)
    assert np.array_equal(plain.cost[far], cropped.cost[far])


@pytest.mark.parametrize("box", [(1.0, 0.5, -1, 1, -1, 1), (0, 1, 1, 1, -1, 1), (0, 1, -1, 1, 2, 1)])
def test_config_rejects_a_self_crop_box_out_of_order(box: tuple[float, ...]) -> None:
    with pytest.raises(ValueError, match="self_crop"):
        GeometryConfig(self_crop=box)


def _covariances(rng: np.random.Generator) -> list[np.ndarray]:
    """Covariances of ground patches (flat to 1 m rough, tilted up to about 35 deg), blobs,
    and the degenerate kinds: a line, a point, a disc (double smallest eigenvalue)."""
    out = []
    for noise in (1e-4, 1e-3, 1e-2, 1e-1, 0.3):
        for _ in range(400):
            xy = rng.uniform(-0.3, 0.3, (30, 2))
            z = xy @ rng.normal(0.0, 0.4, 2) + rng.normal(0.0, noise, 30)
            out.append(np.cov(np.c_[xy, z].T, bias=True))
    out.append(np.zeros((3, 3)))
    out.append(np.outer([1.0, 2.0, 0.5], [1.0, 2.0, 0.5]))  # a line: rank one
    out.append(np.diag([1.0, 1.0, 1.0]))  # a blob: one triple eigenvalue
    out.append(np.diag([0.01, 0.01, 2.0]))  # a pole: the smallest eigenvalue double
    return out


def test_smallest_eigenpair_matches_lapack_and_the_closed_form() -> None:
    from pivot_nav.terrain import kernels

    rng = np.random.default_rng(7)
    for a in _covariances(rng):
        lam, nx, ny, nz = kernels._smallest_eigen(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])
        w, v = np.linalg.eigh(a)
        n = np.array([nx, ny, nz])
        scale = max(w[2], 1e-300)
        assert abs(lam - w[0]) <= 1e-12 * scale
        assert abs(np.linalg.norm(n) - 1.0) < 1e-12 and nz >= 0.0
        if w[1] - w[0] > 1e-6 * scale:
            # A simple smallest eigenvalue: the normal is LAPACK's, to rounding.
            assert np.linalg.norm(np.cross(n, v[:, 0])) < 1e-10
            t = kernels._smallest_eigen_trig(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2])
            assert np.linalg.norm(np.cross(n, np.array(t[2:]))) < 1e-10
        elif scale > 1e-300:
            # A double one: any unit vector of its eigenspace.
            assert np.linalg.norm(a @ n - w[0] * n) <= 1e-9 * scale
