"""PointCloud invariants: shapes, organised layout, non-finite handling."""

from __future__ import annotations

import numpy as np
import pytest

from pivot_nav.cloud import PointCloud
from pivot_nav.errors import CloudError


def test_unorganised_drops_and_counts_nonfinite() -> None:
    xyz = np.array([[1, 2, 3], [np.nan, 0, 0], [4, 5, np.inf], [7, 8, 9]], dtype=np.float64)
    cloud = PointCloud.from_columns(xyz, intensity=[1.0, 2.0, 3.0, np.nan])
    assert len(cloud) == 2
    assert cloud.dropped_nonfinite == 2
    assert cloud.xyz.dtype == np.float32
    np.testing.assert_array_equal(cloud.intensity, [1.0, 0.0])


def test_organised_keeps_nan_rows_in_place() -> None:
    xyz = np.arange(24, dtype=np.float32).reshape(8, 3)
    xyz[5, 1] = np.inf
    cloud = PointCloud.from_columns(xyz, shape=(2, 4))
    assert cloud.is_organised and cloud.shape == (2, 4)
    assert len(cloud) == 8
    assert np.isnan(cloud.xyz[5]).all()
    assert cloud.dropped_nonfinite == 1
    flat = cloud.finite()
    assert len(flat) == 7 and flat.shape is None
    assert flat.dropped_nonfinite == 1  # the same no-return is counted once, not per step


def test_shape_checks() -> None:
    with pytest.raises(CloudError, match=r"\(N, 3\)"):
        PointCloud(xyz=np.zeros((4, 2), np.float32))
    with pytest.raises(CloudError, match="organised shape"):
        PointCloud(xyz=np.zeros((5, 3), np.float32), shape=(2, 2))
    with pytest.raises(CloudError, match="intensity"):
        PointCloud(xyz=np.zeros((5, 3), np.float32), intensity=np.zeros(4, np.float32))
    with pytest.raises(CloudError, match="'material'"):
        PointCloud(xyz=np.zeros((5, 3), np.float32), fields={"material": np.zeros(3)})


def test_transform_and_select() -> None:
    cloud = PointCloud.from_array(np.array([[1.0, 0.0, 0.0, 5.0], [0.0, 2.0, 0.0, 6.0]]))
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # +90 deg yaw
    moved = cloud.transformed(rot, [10.0, 0.0, 1.0], frame_id="odom")
    np.testing.assert_allclose(moved.xyz, [[10.0, 1.0, 1.0], [8.0, 0.0, 1.0]], atol=1e-6)
    assert moved.frame_id == "odom"
    sub = moved.select(np.array([False, True]))
    np.testing.assert_allclose(sub.intensity, [6.0])
