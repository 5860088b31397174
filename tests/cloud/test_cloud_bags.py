"""PointCloud2 in real ROS 1 / ROS 2 bags written with rosbags, any field layout."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from pivot_nav.cloud import CloudTopicError, PointCloud, read_cloud
from pivot_nav.cloud.ros import encode_pointcloud2
from pivot_nav.io import BagWriter

PC2 = "sensor_msgs/msg/PointCloud2"


def _cloud(rng: np.random.Generator, n: int, offset: float) -> PointCloud:
    return PointCloud(
        xyz=(rng.normal(size=(n, 3)) + offset).astype(np.float32),
        intensity=rng.uniform(0, 255, n).astype(np.float32),
        fields={"material": rng.integers(0, 5, n).astype(np.uint8)},
    )


def _write(path: Path, storage: str, clouds: list[PointCloud]) -> Path:
    with BagWriter(path, storage=storage) as w:  # type: ignore[arg-type]
        for k, c in enumerate(clouds):
            t = 1_000_000_000 + k * 100_000_000
            w.write("/points", PC2, t, encode_pointcloud2(c, w.typestore, stamp_ns=t, frame_id="os_sensor"))
        w.write(
            "/other", "std_msgs/msg/String", 1_000_000_000, w.typestore.types["std_msgs/msg/String"](data="x")
        )
    return path


@pytest.mark.parametrize("storage", ["sqlite3", "mcap", "ros1"])
def test_bag_round_trip_and_selection(tmp_path: Path, rng: np.random.Generator, storage: str) -> None:
    clouds = [_cloud(rng, 30 + k, 10.0 * k) for k in range(3)]
    path = _write(tmp_path / ("b.bag" if storage == "ros1" else "b"), storage, clouds)
    first = read_cloud(path)  # the only PointCloud2 topic, message 0
    np.testing.assert_array_equal(first.xyz, clouds[0].xyz)
    np.testing.assert_array_equal(first.intensity, clouds[0].intensity)
    np.testing.assert_array_equal(first.fields["material"], clouds[0].fields["material"])
    assert first.frame_id == "os_sensor" and first.stamp_ns == 1_000_000_000
    assert read_cloud(path, frame_id="base_link").frame_id == "base_link"
    assert len(read_cloud(path, topic="/points", index=2)) == 32
    assert len(read_cloud(path, index=-2)) == 31
    assert len(read_cloud(path, time=1.19)) == 32  # nearest bag time: 1.2 s
    assert len(read_cloud(path, time=1_090_000_000)) == 31
    with pytest.raises(CloudTopicError, match="holds 3 messages"):
        read_cloud(path, index=3)
    with pytest.raises(
        CloudTopicError, match=r"'/lidar' not found.*/other \[std_msgs/msg/String, 1\].*/points"
    ):
        read_cloud(path, topic="/lidar")
    with pytest.raises(CloudTopicError, match="has type std_msgs/msg/String"):
        read_cloud(path, topic="/other")


def test_mcap_file_inside_bag_directory(tmp_path: Path, rng: np.random.Generator) -> None:
    path = _write(tmp_path / "d", "mcap", [_cloud(rng, 12, 0.0)])
    (mcap,) = path.glob("*.mcap")
    assert len(read_cloud(mcap)) == 12


def _ouster_ros_msg(typestore: Any, h: int, w: int, rng: np.random.Generator) -> tuple[Any, np.ndarray]:
    # ouster-ros driver layout: 48-byte points with padding after z and after ambient.
    dtype = np.dtype(
        {
            "names": ["x", "y", "z", "intensity", "t", "reflectivity", "ring", "ambient", "range"],
            "formats": ["<f4", "<f4", "<f4", "<f4", "<u4", "<u2", "<u2", "<u2", "<u4"],
            "offsets": [0, 4, 8, 16, 20, 24, 26, 28, 32],
            "itemsize": 48,
        }
    )
    pts = np.zeros(h * w, dtype=dtype)
    pts["x"], pts["y"], pts["z"] = (rng.uniform(1, 20, h * w) for _ in range(3))
    pts["intensity"] = rng.uniform(0, 3000, h * w)
    pts["t"] = np.tile(np.arange(w, dtype=np.uint32) * 48_828, h)
    pts["reflectivity"] = rng.integers(0, 255, h * w)
    pts["ring"] = np.repeat(np.arange(h), w)
    pts["ambient"] = rng.integers(0, 1000, h * w)
    pts["range"] = rng.integers(1000, 20000, h * w)
    for k in (3, 17):  # no-returns: the driver writes zeros
        pts[["x", "y", "z"]][k] = (0.0, 0.0, 0.0)
        pts["range"][k] = 0
    field_t = typestore.types["sensor_msgs/msg/PointField"]
    pf = {"<f4": 7, "<u4": 6, "<u2": 4}
    fields = [
        field_t(name=n, offset=int(dtype.fields[n][1]), datatype=pf[dtype.fields[n][0].str], count=1)
        for n in dtype.names or ()
    ]
    row_step = w * 48 + 16  # padded rows are allowed too
    data = np.zeros((h, row_step), dtype=np.uint8)
    data[:, : w * 48] = pts.view(np.uint8).reshape(h, w * 48)
    from pivot_nav.cloud.ros import make_header

    msg = typestore.types[PC2](
        header=make_header(typestore, 5_000_000_000, "os_sensor"),
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=48,
        row_step=row_step,
        data=data.reshape(-1),
        is_dense=False,
    )
    return msg, pts


@pytest.mark.parametrize("storage", ["mcap", "ros1"])
def test_ouster_ros_layout(tmp_path: Path, rng: np.random.Generator, storage: str) -> None:
    h, w = 8, 16
    path = tmp_path / ("o.bag" if storage == "ros1" else "o")
    with BagWriter(path, storage=storage) as bw:  # type: ignore[arg-type]
        msg, pts = _ouster_ros_msg(bw.typestore, h, w, rng)
        bw.write("/ouster/points", PC2, 5_000_000_000, msg)
    c = read_cloud(path, topic="/ouster/points")
    assert c.shape == (h, w) and c.dropped_nonfinite == 2
    assert np.isnan(c.xyz[[3, 17]]).all() and int(c.valid_mask().sum()) == h * w - 2
    np.testing.assert_array_equal(c.xyz[5], [pts["x"][5], pts["y"][5], pts["z"][5]])
    np.testing.assert_array_equal(c.intensity, pts["intensity"])
    assert c.ring is not None and c.ring.reshape(h, w)[:, 0].tolist() == list(range(h))
    for name in ("t", "reflectivity", "ambient", "range"):
        assert c.fields[name].dtype == pts[name].dtype
        np.testing.assert_array_equal(c.fields[name], pts[name])
    assert c.stamp_ns == 5_000_000_000
