"""Geometric terrain assessment on real scans: RELLIS-3D (labelled) and a monoforce forest scan."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from pivot_nav.cloud import PointCloud
from pivot_nav.config import GeometryConfig
from pivot_nav.terrain import assess_geometry

pytestmark = pytest.mark.sample_data


def _rellis(root: Path) -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
    base = root / "rellis3d"
    pts = np.fromfile(base / "000104.bin", dtype=np.float32).reshape(-1, 4)
    labels = np.fromfile(base / "000104.label", dtype=np.uint32) & 0xFFFF
    names = yaml.safe_load((base / "rellis.yaml").read_text())["labels"]
    return pts, labels.astype(np.int64), {int(k): str(v) for k, v in names.items()}


def test_rellis_concrete_is_cheap_obstacles_are_lethal(sample_data: Path) -> None:
    pts, labels, names = _rellis(sample_data)
    ids = {v: k for k, v in names.items()}
    m = assess_geometry(PointCloud(xyz=pts[:, :3]), None, GeometryConfig())
    assert m.meta["points_in"] == 131072
    # Zero no-returns (53,364 of them) fall under min_range.
    assert 60000 < m.meta["points_used"] < 80000

    i, j = m.world_to_cell(pts[:, :2])
    keep = m.in_bounds(i, j) & (np.linalg.norm(pts[:, :3], axis=1) > 0)
    cell = (i * m.shape[1] + j)[keep]
    lab = labels[keep]
    n_cells = m.cost.size
    total = np.bincount(cell, minlength=n_cells)

    def count(*classes: str) -> np.ndarray:
        return np.bincount(cell, weights=np.isin(lab, [ids[c] for c in classes]), minlength=n_cells)

    lethal = m.lethal.ravel()
    cost = m.cost.ravel()
    known = ~m.unknown.ravel()

    concrete = (count("concrete") > 0.5 * total) & known
    assert concrete.sum() > 3000
    assert lethal[concrete].mean() < 0.04  # measured 0.016
    assert np.median(cost[concrete]) < 0.1  # measured 0.056
    assert np.percentile(cost[concrete], 90) < 0.15  # measured 0.080

    # Cells holding at least 3 tree / person / fence points: mostly lethal. The rest are
    # mainly cells under canopy, whose points are overhangs above the robot.
    obstacles = (count("tree", "person", "fence") >= 3) & known
    assert obstacles.sum() > 1000
    assert lethal[obstacles].mean() > 0.55  # measured 0.64
    person = (count("person") >= 3) & known
    assert person.sum() >= 5 and lethal[person].mean() > 0.7  # measured 0.89
    fence = (count("fence") >= 3) & known
    assert fence.sum() >= 10 and lethal[fence].mean() > 0.6  # measured 0.79
    # Concrete cells are at least 10x less often lethal than obstacle cells.
    assert lethal[obstacles].mean() > 10 * lethal[concrete].mean()


def _monoforce(root: Path) -> tuple[PointCloud, np.ndarray]:
    base = root / "monoforce" / "marv"
    arr = np.load(next((base / "clouds").glob("*.npz")))["cloud"]
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=-1).reshape(-1, 3)
    cloud = PointCloud.from_columns(xyz, intensity=arr["intensity"].reshape(-1), shape=(128, 1024))
    tf = yaml.safe_load((base / "transformations.yaml").read_text())

    def matrix(name: str) -> np.ndarray:
        return np.array([float(v) for v in tf[name]["data"]]).reshape(4, 4)

    # Sensor in the footprint frame (on the ground under the robot).
    pose = np.linalg.inv(matrix("T_base_link__base_footprint")) @ matrix("T_base_link__os_sensor")
    return cloud, pose


def test_monoforce_forest_scan_gives_a_sane_map(sample_data: Path) -> None:
    cloud, pose = _monoforce(sample_data)
    m = assess_geometry(cloud, pose, GeometryConfig())
    assert m.meta["points_in"] == 128 * 1024
    assert m.meta["dropped_nonfinite"] == int((~cloud.valid_mask()).sum()) == 39172
    assert m.meta["points_used"] > 60000
    s = m.summary()
    # Dense undergrowth around a small tracked robot: about half of the seen cells hold
    # stems in the Warthog's clearance band (measured 0.53); the free floor is cheap
    # (measured median 0.065) and the canopy is ignored as overhang.
    assert 0.01 < s["lethal_fraction"] < 0.2
    known = ~m.unknown
    assert known.sum() > 3000
    assert 0.35 < m.lethal[known].mean() < 0.7
    assert np.median(m.cost[known & ~m.lethal]) < 0.15
    assert m.meta["points_overhang"] > 1000
    # Ground around the robot: the sensor is ~0.48 m above its footprint, the ground near 0.
    X, Y = m.cell_centers()
    near = known & (np.hypot(X, Y) < 4.0) & ~m.lethal
    assert near.sum() > 50
    assert np.nanmedian(np.degrees(m.slope[near])) < 15.0


#: The RELLIS-3D Warthog's own body in scan 000104: unlabelled ("void") returns 0.6-1.8 m ahead
#: and to the right of the sensor, which min_range (a 1 m sphere) does not remove.
RELLIS_SELF_BOX = (0.5, 1.9, -1.95, 0.6, -0.75, 0.6)


def test_rellis_self_crop_removes_the_vehicles_own_returns(sample_data: Path) -> None:
    pts, labels, names = _rellis(sample_data)
    ids = {v: k for k, v in names.items()}
    x0, x1, y0, y1, z0, z1 = RELLIS_SELF_BOX
    p = pts[:, :3]
    inside = (
        (p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1) & (p[:, 2] > z0) & (p[:, 2] < z1)
    )
    # Only unlabelled points are in the box (the person 2.4 m away stays out of it).
    assert inside.sum() > 14000 and set(np.unique(labels[inside])) == {ids["void"]}

    plain = assess_geometry(PointCloud(xyz=p), None, GeometryConfig())
    cropped = assess_geometry(PointCloud(xyz=p), None, GeometryConfig(self_crop=RELLIS_SELF_BOX))
    assert plain.meta["dropped_self"] == 0
    assert cropped.meta["dropped_self"] == int(inside.sum())
    assert cropped.meta["points_in"] == plain.meta["points_in"] == 131072

    i, j = plain.world_to_cell(p[:, :2])
    keep = plain.in_bounds(i, j)
    person_cells = np.unique((i * plain.shape[1] + j)[keep & (labels == ids["person"])])
    ii, jj = np.indices(plain.shape)
    cx = (plain.origin[0] + (jj + 0.5) * plain.resolution).ravel()
    cy = (plain.origin[1] + (ii + 0.5) * plain.resolution).ravel()
    # Cells wholly under the box: the body made a lethal blob there (measured 33 cells); the
    # box removes all of it.
    half = 0.5 * plain.resolution
    under = (cx - half >= x0) & (cx + half <= x1) & (cy - half >= y0) & (cy + half <= y1)
    assert int(plain.lethal.ravel()[under].sum()) >= 20
    assert int(cropped.lethal.ravel()[under].sum()) == 0
    # The person beside the vehicle stays an obstacle, and the rest of the map is unchanged.
    assert cropped.lethal.ravel()[person_cells].sum() >= plain.lethal.ravel()[person_cells].sum() >= 8
    far = ~(np.hypot(cx, cy) < 4.0)
    assert np.array_equal(plain.lethal.ravel()[far], cropped.lethal.ravel()[far])
