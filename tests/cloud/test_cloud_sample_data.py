"""Every point-cloud file of the public sample recordings reads, with known counts and layouts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pivot_nav.cloud import CloudError, CloudTopicError, read_cloud

pytestmark = pytest.mark.sample_data

RELLIS_PLY = "rellis3d/frame000104-1581624663_170.ply"
RELLIS_VALID = 131_072 - 53_364  # no-return points are zeros in both RELLIS files


def test_rellis_bin_unorganised_and_organised(sample_data: Path) -> None:
    flat = read_cloud(sample_data / "rellis3d/000104.bin")
    assert flat.shape is None and len(flat) == RELLIS_VALID and flat.dropped_nonfinite == 53_364
    assert np.isfinite(flat.xyz).all()
    org = read_cloud(sample_data / "rellis3d/000104.bin", shape=(64, 2048), layout="ring-fastest")
    assert org.shape == (64, 2048) and int(org.valid_mask().sum()) == RELLIS_VALID
    assert org.ring is not None and org.ring.reshape(64, 2048)[:, 0].tolist() == list(range(64))
    ply = read_cloud(sample_data / RELLIS_PLY)  # organised from its ring field (ring index fastest)
    assert ply.shape == (64, 2048) and ply.dropped_nonfinite == 53_364
    np.testing.assert_array_equal(ply.xyz, org.xyz)  # same scan, same organised layout
    assert ply.intensity is not None and org.intensity is not None
    v = org.valid_mask()
    np.testing.assert_allclose(ply.intensity[v] / 65535.0, org.intensity[v], rtol=1e-6)
    assert set(ply.fields) == {"intensity", "t", "reflectivity", "ring", "noise", "range"}
    r = np.linalg.norm(ply.xyz[v], axis=1) - ply.fields["range"][v] / 1000.0
    assert np.abs(r).max() < 0.05


@pytest.mark.parametrize(
    ("robot", "nan_points", "fields"),
    [("marv", 39_172, {"intensity", "t", "reflectivity", "ambient"}), ("tradr", 36_392, {"intensity", "t"})],
)
def test_monoforce_npz(sample_data: Path, robot: str, nan_points: int, fields: set[str]) -> None:
    (path,) = (sample_data / "monoforce" / robot / "clouds").glob("*.npz")
    c = read_cloud(path)
    assert c.shape == (128, 1024) and len(c) == 131_072  # 128 x 1024 row-major, detected from t
    assert c.dropped_nonfinite == nan_points and int(c.valid_mask().sum()) == 131_072 - nan_points
    assert set(c.fields) == fields
    t = c.fields["t"].reshape(128, 1024)
    assert (t == t[0]).all() and t[0, 0] == 0
    u = read_cloud(path, organised=False)
    assert u.shape is None and len(u) == 131_072 - nan_points


@pytest.mark.parametrize(("name", "n"), [("000000.bin", 124_668), ("000001.bin", 124_605)])
def test_kitti_bin(sample_data: Path, name: str, n: int) -> None:
    c = read_cloud(sample_data / "kitti" / name)
    assert len(c) == n and c.dropped_nonfinite == 0 and c.shape is None
    assert c.intensity is not None and c.intensity.min() >= 0.0 and c.intensity.max() <= 1.0
    assert abs(float(np.median(c.xyz[:, 2])) + 1.2) < 0.5  # HDL-64 about 1.7 m above a flat street


def test_pcl_pcd_files(sample_data: Path) -> None:
    car = read_cloud(sample_data / "pcd/car6.pcd")  # binary_compressed, written by PCL
    assert len(car) == 10_031 and car.shape is None
    np.testing.assert_allclose(car.xyz[0], [-36.64, -61.93, -6.34], atol=1e-4)
    np.testing.assert_allclose(car.xyz.mean(axis=0), [-37.393, -64.562, -6.296], atol=1e-3)
    lamp = read_cloud(sample_data / "pcd/lamppost.pcd")  # ascii
    assert len(lamp) == 1_771
    np.testing.assert_allclose(lamp.xyz[0], [-10.0, 0.0, 0.0])
    np.testing.assert_allclose(lamp.xyz[1], [-10.015625, 0.0, 0.04299927], atol=1e-6)


def test_husky_bag_has_no_point_cloud(sample_data: Path) -> None:
    with pytest.raises(
        CloudTopicError, match=r"no topic of type .*PointCloud2.*/imu/data \[sensor_msgs/msg/Imu, 11865\]"
    ):
        read_cloud(sample_data / "husky-bag/test1.bag")


@pytest.fixture
def ouster_sdk() -> None:
    from pivot_nav.cloud.ouster import import_ouster

    try:
        import_ouster()
    except CloudError as exc:
        pytest.skip(f"ouster-sdk not importable (optional; `make ouster`): {exc}")


OUSTER = [
    ("OS-0-32-U1_v2.2.0_1024x10.pcap", 0, (32, 1024), 21_631, True),
    ("OS-1-128_v2.3.0_1024x10_lb_n3.pcap", 0, (128, 1024), 107_647, False),
    ("OS-1-128_v2.3.0_1024x10_lb_n3.pcap", 2, (128, 1024), 107_532, False),
    ("OS-2-128-U1_v2.3.0_1024x10.pcap", 0, (128, 1024), 119_682, True),
    ("single_scan_016.osf", 0, (128, 1024), 101_762, True),
]


@pytest.mark.parametrize(("name", "index", "shape", "valid", "signal"), OUSTER)
def test_ouster_recordings(
    sample_data: Path,
    ouster_sdk: None,
    name: str,
    index: int,
    shape: tuple[int, int],
    valid: int,
    signal: bool,
) -> None:
    c = read_cloud(sample_data / "ouster" / name, index=index)
    assert c.shape == shape and int(c.valid_mask().sum()) == valid
    assert c.dropped_nonfinite == shape[0] * shape[1] - valid and c.frame_id == "os_sensor"
    assert ("signal" in c.fields) is signal and "reflectivity" in c.fields
    assert c.ring is not None and c.ring.reshape(shape)[:, 0].tolist() == list(range(shape[0]))
    v = c.valid_mask()
    r = np.linalg.norm(c.xyz[v], axis=1) - c.fields["range"][v] / 1000.0  # metres vs millimetres
    assert np.abs(r).max() < 0.05  # beam-origin offsets only
    assert (c.fields["range"][~v] == 0).all()


def test_ouster_scan_selection(sample_data: Path, ouster_sdk: None) -> None:
    pcap = sample_data / "ouster/OS-1-128_v2.3.0_1024x10_lb_n3.pcap"
    meta = sample_data / "ouster/OS-1-128_v2.3.0_1024x10.json"
    assert int(read_cloud(pcap, index=1, meta=meta).valid_mask().sum()) == 107_357
    with pytest.raises(CloudTopicError, match="scan index 3 is out of range; the recording holds 3 scans"):
        read_cloud(pcap, index=3)
