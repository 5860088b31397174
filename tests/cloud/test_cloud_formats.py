"""Round trips through real files for every writable format, LZF, and format detection."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pivot_nav.cloud import (
    PointCloud,
    detect_format,
    read_cloud,
    write_pcd,
    write_ply,
)
from pivot_nav.cloud.lzf import lzf_compress, lzf_decompress


def _organised(rng: np.random.Generator, h: int = 4, w: int = 6) -> PointCloud:
    xyz = rng.normal(size=(h * w, 3)).astype(np.float32) * 10
    xyz[[3, 10, h * w - 1]] = np.nan  # no-returns
    return PointCloud(
        xyz=xyz,
        intensity=rng.uniform(0, 100, h * w).astype(np.float32),
        ring=np.repeat(np.arange(h), w).astype(np.int32),
        shape=(h, w),
        fields={
            "t": (np.tile(np.arange(w), h) * 1000).astype(np.uint32),
            "reflectivity": rng.integers(0, 65535, h * w).astype(np.uint16),
            "label": rng.integers(-100, 100, h * w).astype(np.int8),
            "range": rng.uniform(0, 1e5, h * w).astype(np.float64),
        },
    )


def _unorganised(rng: np.random.Generator, n: int = 50) -> PointCloud:
    return PointCloud(
        xyz=rng.normal(size=(n, 3)).astype(np.float32),
        intensity=rng.uniform(0, 1, n).astype(np.float32),
        fields={"material": rng.integers(0, 7, n).astype(np.uint8)},
    )


def _same(a: PointCloud, b: PointCloud) -> None:
    assert b.shape == a.shape
    np.testing.assert_array_equal(b.xyz, a.xyz)  # NaN == NaN here; float32 values exact
    assert a.intensity is not None and b.intensity is not None
    np.testing.assert_array_equal(b.intensity, a.intensity)
    for name, values in a.fields.items():
        assert b.fields[name].dtype == values.dtype, name
        np.testing.assert_array_equal(b.fields[name], values)


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip_organised(tmp_path: Path, rng: np.random.Generator, encoding: str) -> None:
    cloud = _organised(rng)
    path = write_pcd(tmp_path / "c.pcd", cloud, encoding=encoding)  # type: ignore[arg-type]
    assert f"DATA {encoding}\n".encode() in path.read_bytes()[:400]
    back = read_cloud(path)
    _same(cloud, back)
    assert back.dropped_nonfinite == 3
    assert back.ring is not None and back.ring.reshape(4, 6)[:, 0].tolist() == [0, 1, 2, 3]


@pytest.mark.parametrize("encoding", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip_unorganised(tmp_path: Path, rng: np.random.Generator, encoding: str) -> None:
    cloud = _unorganised(rng)
    back = read_cloud(write_pcd(tmp_path / "u.pcd", cloud, encoding=encoding))  # type: ignore[arg-type]
    _same(cloud, back)
    assert back.shape is None and len(back) == 50 and back.dropped_nonfinite == 0


def test_pcd_fields_of_every_type_and_count(tmp_path: Path) -> None:
    # Hand-written header: every PCL type, a COUNT 3 field and a padding field "_".
    kinds = [("I", 1, "i1"), ("U", 1, "u1"), ("I", 2, "i2"), ("U", 2, "u2"), ("I", 4, "i4")]
    kinds += [("U", 4, "u4"), ("I", 8, "i8"), ("U", 8, "u8"), ("F", 8, "f8")]
    names = [f"f{k}" for k in range(len(kinds))]
    dtype = np.dtype(
        [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("_", "<u1", (3,)), ("normal", "<f4", (3,))]
        + [(n, "<" + d) for n, (_, _, d) in zip(names, kinds, strict=True)]
    )
    arr = np.zeros(3, dtype=dtype)
    arr["x"], arr["y"], arr["z"] = [1, 2, 3], [4, 5, 6], [7, 8, np.inf]
    arr["normal"] = np.arange(9).reshape(3, 3)
    for k, n in enumerate(names):
        arr[n] = [k, k + 1, 2 * k]
    header = (
        "VERSION 0.7\nFIELDS x y z _ normal " + " ".join(names) + "\n"
        "SIZE 4 4 4 1 4 " + " ".join(str(s) for _, s, _ in kinds) + "\n"
        "TYPE F F F U F " + " ".join(t for t, _, _ in kinds) + "\n"
        "COUNT 1 1 1 3 3 " + " ".join("1" for _ in kinds) + "\n"
        "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\n"
    )
    path = tmp_path / "typed.pcd"
    path.write_bytes(header.encode() + arr.tobytes())
    c = read_cloud(path)
    assert len(c) == 2 and c.dropped_nonfinite == 1  # the z = inf point is dropped and counted
    np.testing.assert_array_equal(c.xyz, [[1, 4, 7], [2, 5, 8]])
    assert c.fields["normal"].shape == (2, 3)
    np.testing.assert_array_equal(c.fields["normal"], [[0, 1, 2], [3, 4, 5]])
    for k, (n, (_, _, d)) in enumerate(zip(names, kinds, strict=True)):
        assert c.fields[n].dtype == np.dtype(d)
        assert c.fields[n].tolist() == [k, k + 1]
    assert not any(name.startswith("_") for name in c.fields)


@pytest.mark.parametrize("binary,big", [(False, False), (True, False), (True, True)])
def test_ply_round_trip(tmp_path: Path, rng: np.random.Generator, binary: bool, big: bool) -> None:
    cloud = _organised(rng, h=3, w=5)
    path = write_ply(tmp_path / "c.ply", cloud, binary=binary, big_endian=big)
    fmt = "ascii" if not binary else "binary_big_endian" if big else "binary_little_endian"
    assert f"format {fmt} 1.0".encode() in path.read_bytes()[:100]
    back = read_cloud(path)
    _same(cloud, back)  # the ring property restores the (3, 5) layout
    assert back.dropped_nonfinite == 3
    unorg = _unorganised(rng, n=20)
    back_u = read_cloud(write_ply(tmp_path / "u.ply", unorg, binary=binary, big_endian=big))
    _same(unorg, back_u)


def test_ply_skips_faces_before_vertices(tmp_path: Path) -> None:
    # A binary PLY whose first element carries list properties (faces), then the vertices.
    faces = b"".join(np.array([3], "u1").tobytes() + np.array([0, 1, 2], "<i4").tobytes() for _ in range(2))
    verts = np.array(
        [(1.0, 2.0, 3.0, 9), (4.0, 5.0, 6.0, 8)],
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("s", "u1")],
    )
    header = (
        b"ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list uchar int vertex_indices\n"
        b"element vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        b"property uchar s\nend_header\n"
    )
    path = tmp_path / "mesh.ply"
    path.write_bytes(header + faces + verts.tobytes())
    c = read_cloud(path)
    np.testing.assert_array_equal(c.xyz, [[1, 2, 3], [4, 5, 6]])
    assert c.fields["s"].tolist() == [9, 8]


def test_npy_plain_and_structured(tmp_path: Path, rng: np.random.Generator) -> None:
    pts = rng.normal(size=(10, 4)).astype(np.float32)
    pts[2, 0] = np.nan
    np.save(tmp_path / "p.npy", pts)
    c = read_cloud(tmp_path / "p.npy")
    assert len(c) == 9 and c.dropped_nonfinite == 1
    np.testing.assert_array_equal(c.intensity, np.delete(pts[:, 3], 2))
    np.save(tmp_path / "p3.npy", pts[:, :3].astype(np.float64))
    assert read_cloud(tmp_path / "p3.npy").intensity is None
    img = rng.normal(size=(2, 5, 3))
    np.save(tmp_path / "img.npy", img)
    c_img = read_cloud(tmp_path / "img.npy")
    assert c_img.shape == (2, 5)
    np.testing.assert_allclose(c_img.xyz, img.reshape(-1, 3).astype(np.float32))


def test_npz_structured_organised_by_time_field(tmp_path: Path, rng: np.random.Generator) -> None:
    # monoforce-style: flat (H*W,) structured array, row-major, t per column, NaN no-returns.
    h, w = 8, 16
    arr = np.zeros(
        h * w, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("t", "<u4")]
    )
    for c in "xyz":
        arr[c] = rng.normal(size=h * w)
    arr["x"][[5, 40]] = np.nan
    arr["t"] = np.tile(np.arange(w) * 97_000, h)
    np.savez(tmp_path / "s.npz", cloud=arr, pose=np.eye(4))
    c = read_cloud(tmp_path / "s.npz")
    assert c.shape == (h, w) and c.dropped_nonfinite == 2
    assert np.isnan(c.xyz[[5, 40]]).all() and int(c.valid_mask().sum()) == h * w - 2
    assert read_cloud(tmp_path / "s.npz", organised=False).shape is None
    assert len(read_cloud(tmp_path / "s.npz", organised=False)) == h * w - 2
    np.savez(tmp_path / "k.npz", a=arr[:10], b=arr[20:40])
    assert len(read_cloud(tmp_path / "k.npz", key="b")) == 20


def test_kitti_bin_and_ring_fastest_layout(tmp_path: Path) -> None:
    h, w = 4, 3
    # Stored column by column, ring index fastest: point (ring r, column c) at index c*h + r.
    pts = np.zeros((w * h, 4), dtype=np.float32)
    for c in range(w):
        for r in range(h):
            pts[c * h + r] = [10 * r + c + 1, r, c, 100 * r + c]
    pts[1 * h + 2] = 0.0  # a no-return at (ring 2, column 1)
    path = tmp_path / "scan.bin"
    pts.tofile(path)
    flat = read_cloud(path)
    assert flat.shape is None and len(flat) == 11 and flat.dropped_nonfinite == 1
    org = read_cloud(path, shape=(h, w), layout="ring-fastest")
    assert org.shape == (h, w)
    img = org.xyz.reshape(h, w, 3)
    assert np.isnan(img[2, 1]).all()
    assert img[3, 2].tolist() == [33.0, 3.0, 2.0]
    assert org.intensity is not None and org.intensity.reshape(h, w)[1, 2] == 102.0
    assert org.ring is not None and org.ring.reshape(h, w)[:, 0].tolist() == [0, 1, 2, 3]
    row = read_cloud(path, shape=(w, h))  # row-major reading of the same bytes
    assert row.xyz.reshape(w, h, 3)[0, 1].tolist() == [11.0, 1.0, 0.0]


def test_lzf_streams() -> None:
    # Hand-made liblzf streams: a literal run then a long back-reference that overlaps itself.
    assert lzf_decompress(bytes([2, 97, 98, 99, 0xE0, 0, 2]), 12) == b"abcabcabcabc"
    assert lzf_decompress(bytes([0, 97, 0x20, 0]), 4) == b"aaaa"
    rng = np.random.default_rng(3)
    for data in (b"", b"x", rng.integers(0, 3, 50_000).astype(np.uint8).tobytes(), rng.bytes(4000)):
        comp = lzf_compress(data)
        assert len(comp) <= len(data) + len(data) // 32 + 2
        assert lzf_decompress(comp, len(data)) == data
    repetitive = np.tile(np.arange(64, dtype=np.float32), 100).tobytes()
    assert len(lzf_compress(repetitive)) < len(repetitive) // 10


def test_detection_by_content_and_extension(tmp_path: Path, rng: np.random.Generator) -> None:
    cloud = _unorganised(rng, n=5)
    pcd = write_pcd(tmp_path / "cloud.pcd", cloud)
    disguised = tmp_path / "cloud.txt"
    disguised.write_bytes(pcd.read_bytes())
    assert detect_format(disguised) == "pcd"
    assert len(read_cloud(disguised)) == 5
    ply = write_ply(tmp_path / "cloud.dat", cloud)
    assert detect_format(ply) == "ply"
    np.save(tmp_path / "a.npy", np.zeros((2, 3)))
    assert detect_format(tmp_path / "a.npy") == "npy"
    (tmp_path / "s.bin").write_bytes(np.ones(8, np.float32).tobytes())
    assert detect_format(tmp_path / "s.bin") == "bin"
    # Options that do not apply are rejected, None-valued ones ignored.
    assert len(read_cloud(pcd, topic=None, index=None)) == 5
