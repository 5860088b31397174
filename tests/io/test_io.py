"""Bag writing/reading through rosbags, topic selection errors, run directories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pivot_nav.cloud import PointCloud
from pivot_nav.cloud.ros import decode_pointcloud2, encode_pointcloud2
from pivot_nav.config import PivotConfig, load_config
from pivot_nav.errors import BagError
from pivot_nav.io import BagWriter, RunDir, find_topic, list_topics, open_bag
from pivot_nav.transforms import from_frame2d, pose_to_matrix, rotation_rpy, to_frame2d, wrap_angle


def _cloud(rng: np.random.Generator) -> PointCloud:
    xyz = rng.normal(size=(12, 3)).astype(np.float32)
    xyz[4] = np.nan
    return PointCloud.from_columns(
        xyz, intensity=np.arange(12), shape=(3, 4), fields={"material": np.arange(12, dtype=np.uint8)}
    )


@pytest.mark.parametrize("storage", ["mcap", "sqlite3", "ros1"])
def test_pointcloud2_round_trip_through_a_bag(tmp_path: Path, storage: str, rng: np.random.Generator) -> None:
    cloud = _cloud(rng)
    path = tmp_path / ("b.bag" if storage == "ros1" else "b")
    with BagWriter(path, storage=storage) as w:  # type: ignore[arg-type]
        for k in range(3):
            msg = encode_pointcloud2(cloud, w.typestore, stamp_ns=(k + 1) * 100_000_000, frame_id="os_sensor")
            w.write("/points", "sensor_msgs/msg/PointCloud2", (k + 1) * 100_000_000, msg)
    with open_bag(path) as reader:
        topics = list_topics(reader)
        assert [(t.topic, t.msgtype, t.count) for t in topics] == [
            ("/points", "sensor_msgs/msg/PointCloud2", 3)
        ]
        conns = find_topic(reader, ["sensor_msgs/msg/PointCloud2"])
        decoded = [
            decode_pointcloud2(reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages(conns)
        ]
    assert len(decoded) == 3
    got = decoded[1]
    assert got.shape == (3, 4) and got.frame_id == "os_sensor" and got.stamp_ns == 200_000_000
    np.testing.assert_array_equal(np.isnan(got.xyz), np.isnan(cloud.xyz))
    np.testing.assert_allclose(np.nan_to_num(got.xyz), np.nan_to_num(cloud.xyz))
    np.testing.assert_array_equal(got.fields["material"], np.arange(12))


def test_find_topic_errors_list_the_topics(tmp_path: Path) -> None:
    path = tmp_path / "b"
    with BagWriter(path) as w:
        ts = w.typestore
        s = ts.types["std_msgs/msg/String"](data="x")
        w.write("/a", "std_msgs/msg/String", 1, s)
        w.write("/b", "std_msgs/msg/String", 2, s)
    with open_bag(path) as reader:
        with pytest.raises(BagError, match=r"topic '/imu' not found.*/a \[std_msgs/msg/String, 1\]"):
            find_topic(reader, ["sensor_msgs/msg/Imu"], "/imu", what="IMU")
        with pytest.raises(BagError, match="has type std_msgs/msg/String"):
            find_topic(reader, ["sensor_msgs/msg/Imu"], "/a", what="IMU")
        with pytest.raises(BagError, match="no topic of type"):
            find_topic(reader, ["sensor_msgs/msg/Imu"], what="IMU")
        with pytest.raises(BagError, match="several topics"):
            find_topic(reader, ["std_msgs/msg/String"])
        assert [c.topic for c in find_topic(reader, ["std_msgs/msg/String"], "/b")] == ["/b"]


def test_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"), open_bag(tmp_path / "missing"):
        pass
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"garbage")
    with pytest.raises(BagError, match="cannot open bag"), open_bag(junk):
        pass
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match="already exists"):
        BagWriter(tmp_path / "exists")


def test_run_dir_writes_config_and_latest(tmp_path: Path) -> None:
    cfg = PivotConfig()
    run = RunDir.create(tmp_path / "runs", name="costmap", config=cfg, command="pivot costmap x")
    assert run.path.parent == tmp_path / "runs"
    assert load_config(run.path / "config.yaml") == cfg
    assert (tmp_path / "runs" / "latest").resolve() == run.path.resolve()
    second = RunDir.create(tmp_path / "runs", name="costmap")
    assert second.path != run.path
    assert (tmp_path / "runs" / "latest").resolve() == second.path.resolve()


def test_transforms() -> None:
    r = rotation_rpy(0.1, -0.2, 0.3)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    m = pose_to_matrix([1.0, 2.0, 0.0, 0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(m @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 0.0, 1.0], atol=1e-12)
    pose = (3.0, -1.0, 0.7)
    pts = np.array([[0.0, 0.0], [5.0, 2.0]])
    np.testing.assert_allclose(from_frame2d(to_frame2d(pts, pose), pose), pts, atol=1e-12)
    np.testing.assert_allclose(
        to_frame2d([[3.0 + np.cos(0.7), -1.0 + np.sin(0.7)]], pose), [[1.0, 0.0]], atol=1e-12
    )
    assert wrap_angle(3 * np.pi) == pytest.approx(-np.pi)


def test_mcap_chunks_are_compressed_and_read_back(tmp_path: Path) -> None:
    cloud = PointCloud.from_columns(np.zeros((4096, 3), np.float32) + 1.0, intensity=np.ones(4096))
    sizes = {}
    for compress in (True, False):
        path = tmp_path / f"bag-{compress}"
        with BagWriter(path, compress=compress) as w:
            for k in range(20):
                msg = encode_pointcloud2(cloud, w.typestore, stamp_ns=k + 1)
                w.write("/points", "sensor_msgs/msg/PointCloud2", k + 1, msg)
        sizes[compress] = sum(f.stat().st_size for f in path.iterdir())
        with open_bag(path) as reader:
            (conn,) = find_topic(reader, ["sensor_msgs/msg/PointCloud2"])
            got = [
                decode_pointcloud2(reader.deserialize(raw, conn.msgtype))
                for _, _, raw in reader.messages([conn])
            ]
        assert len(got) == 20
        np.testing.assert_array_equal(got[-1].xyz, cloud.xyz)
    assert sizes[False] > 20 * 4096 * 16
    assert sizes[True] < sizes[False] / 10
