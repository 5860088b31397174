"""Bad input: every reader error is a typed CloudError naming the file and the problem."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from pivot_nav.cloud import (
    CloudError,
    CloudFieldError,
    CloudTopicError,
    EmptyCloudFileError,
    OusterUnavailableError,
    PointCloud,
    TruncatedCloudError,
    UnsupportedCloudFormatError,
    read_cloud,
    write_pcd,
    write_ply,
)
from pivot_nav.cloud.ros import encode_pointcloud2
from pivot_nav.errors import BagError, PivotError
from pivot_nav.io import BagWriter


def _cloud(n: int = 20) -> PointCloud:
    rng = np.random.default_rng(7)
    return PointCloud(
        xyz=rng.normal(size=(n, 3)).astype(np.float32), intensity=np.arange(n, dtype=np.float32)
    )


@pytest.mark.parametrize(
    "name", ["a.pcd", "a.ply", "a.npy", "a.npz", "a.bin", "a.bag", "a.pcap", "a.osf", "a.xyz"]
)
def test_empty_file(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(b"")
    with pytest.raises(EmptyCloudFileError, match=rf"{name}: file is empty") as info:
        read_cloud(path)
    assert isinstance(info.value, CloudError) and isinstance(info.value, PivotError)


def test_missing_file_and_unsupported_extension(tmp_path: Path) -> None:
    with pytest.raises(CloudError, match=r"nope\.pcd: no such file"):
        read_cloud(tmp_path / "nope.pcd")
    path = tmp_path / "points.xyz"
    path.write_text("1 2 3\n")
    with pytest.raises(
        UnsupportedCloudFormatError, match=r"points.xyz: unsupported.*'\.xyz'.*\.bin.*\.npz.*\.pcd.*\.ply"
    ):
        read_cloud(path)
    (tmp_path / "dir").mkdir()
    with pytest.raises(UnsupportedCloudFormatError, match=r"not a ROS 2 bag"):
        read_cloud(tmp_path / "dir")


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_truncated_pcd(tmp_path: Path, encoding: str) -> None:
    path = write_pcd(tmp_path / "t.pcd", _cloud(), encoding=encoding)  # type: ignore[arg-type]
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) - 40])
    with pytest.raises(
        TruncatedCloudError, match=rf"t.pcd: PCD {encoding} data .*truncated|t.pcd: PCD ascii data has"
    ):
        read_cloud(path)


def test_corrupt_compressed_pcd(tmp_path: Path) -> None:
    path = write_pcd(tmp_path / "c.pcd", _cloud(), encoding="binary_compressed")
    raw = bytearray(path.read_bytes())
    start = raw.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n") + 8
    raw[start] = 0xFF  # first instruction becomes a back-reference before the start
    path.write_bytes(bytes(raw))
    with pytest.raises(CloudError, match=r"c\.pcd: LZF stream is corrupt"):
        read_cloud(path)


def test_unknown_pcd_type_and_missing_xyz(tmp_path: Path) -> None:
    bad = tmp_path / "type.pcd"
    bad.write_text(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 3\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n"
    )
    with pytest.raises(
        CloudFieldError, match=r"type.pcd: PCD field 'z' has unknown type 'F' of size 3; accepted: I1"
    ):
        read_cloud(bad)
    bad.write_text(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n"
    )
    with pytest.raises(CloudFieldError, match=r"unknown type 'Q'"):
        read_cloud(bad)
    noz = tmp_path / "noz.pcd"
    noz.write_text(
        "VERSION 0.7\nFIELDS x y intensity\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n"
    )
    with pytest.raises(
        CloudFieldError,
        match=r"noz.pcd: point fields \['z'\] are missing; the file has \['x', 'y', 'intensity'\]",
    ):
        read_cloud(noz)
    pts = tmp_path / "pts.pcd"
    pts.write_text(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 3\nDATA ascii\n1 2 3\n"
    )
    with pytest.raises(CloudError, match=r"POINTS 3 != WIDTH 2"):
        read_cloud(pts)


@pytest.mark.parametrize("binary", [False, True])
def test_truncated_ply_and_missing_xyz(tmp_path: Path, binary: bool) -> None:
    path = write_ply(tmp_path / "t.ply", _cloud(), binary=binary)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) - 60])
    with pytest.raises(TruncatedCloudError, match=r"t\.ply: PLY .* (truncated|of 20 vertex lines)"):
        read_cloud(path)
    noz = tmp_path / "noz.ply"
    noz.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n"
    )
    with pytest.raises(CloudFieldError, match=r"noz.ply: point fields \['z'\] are missing"):
        read_cloud(noz)
    typ = tmp_path / "typ.ply"
    typ.write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty half y\nend_header\n1 2\n"
    )
    with pytest.raises(CloudFieldError, match=r"typ\.ply: PLY property 'y' has unknown type 'half'"):
        read_cloud(typ)


def test_bad_bin_and_npy(tmp_path: Path) -> None:
    path = tmp_path / "k.bin"
    path.write_bytes(np.zeros(10, np.float32).tobytes())
    with pytest.raises(TruncatedCloudError, match=r"k\.bin: 40 bytes is not a whole number of 16-byte"):
        read_cloud(path)
    with pytest.raises(CloudError, match=r"k.bin: shape \(3, 4\) does not match the file's 2 points"):
        read_cloud(path, columns=5, shape=(3, 4))
    np.save(tmp_path / "p.npy", np.zeros((5, 3), np.float32))
    raw = (tmp_path / "p.npy").read_bytes()
    (tmp_path / "p.npy").write_bytes(raw[:-12])
    with pytest.raises(TruncatedCloudError, match=r"p\.npy: cannot load"):
        read_cloud(tmp_path / "p.npy")
    np.save(tmp_path / "w.npy", np.zeros((5, 7)))
    with pytest.raises(CloudFieldError, match=r"w.npy: array of shape \(5, 7\).*accepted: numeric \(N, 3\)"):
        read_cloud(tmp_path / "w.npy")
    np.savez(tmp_path / "s.npz", a=np.zeros(3, dtype=[("x", "f4"), ("y", "f4")]), b=np.zeros((2, 3)))
    with pytest.raises(CloudError, match=r"s.npz: npz holds several arrays \['a', 'b'\]"):
        read_cloud(tmp_path / "s.npz")
    with pytest.raises(CloudFieldError, match=r"s.npz\[a\]: point fields \['z'\] are missing"):
        read_cloud(tmp_path / "s.npz", key="a")
    with pytest.raises(
        CloudError, match=r"option\(s\) \['topic'\] do not apply to npy files; accepted: \['key'"
    ):
        read_cloud(tmp_path / "s.npz", topic="/points")


def test_bag_errors(tmp_path: Path) -> None:
    path = tmp_path / "b"
    with BagWriter(path, storage="mcap") as w:
        w.write("/imu", "std_msgs/msg/String", 1, w.typestore.types["std_msgs/msg/String"](data="x"))
    with pytest.raises(
        CloudTopicError,
        match=r"no topic of type .*PointCloud2.*available topics: /imu \[std_msgs/msg/String, 1\]",
    ) as info:
        read_cloud(path)
    assert isinstance(info.value, BagError)  # also a BagError for callers that catch those
    # A PointCloud2 without z.
    nz = tmp_path / "nz"
    with BagWriter(nz, storage="sqlite3") as w:
        msg = encode_pointcloud2(_cloud(4), w.typestore)
        msg.fields = [f for f in msg.fields if f.name != "z"]
        w.write("/points", "sensor_msgs/msg/PointCloud2", 1, msg)
    with pytest.raises(CloudError, match=r"nz:/points: PointCloud2 lacks fields \['z'\]"):
        read_cloud(nz)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V2.0\nnot really a bag")
    with pytest.raises(CloudError, match=r"junk\.bag"):
        read_cloud(junk)


def test_ouster_missing_names_the_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pcap = tmp_path / "scan.pcap"
    pcap.write_bytes(b"\xd4\xc3\xb2\xa1" + bytes(20))
    monkeypatch.setitem(sys.modules, "ouster.sdk", None)  # import fails as if not installed
    with pytest.raises(OusterUnavailableError, match=r"needs ouster-sdk.*make ouster.*rosbags==0\.9\.23"):
        read_cloud(pcap)
