"""PCD v0.7 (Point Cloud Library) reader and writer: ascii, binary and binary_compressed.

Fields may have any of PCL's types (``I``/``U`` of 1, 2, 4 or 8 bytes, ``F`` of 4 or 8 bytes)
and any ``COUNT``; ``binary_compressed`` data (LZF, fields stored one after another) is
decompressed in numba. ``HEIGHT > 1`` gives an organised (HEIGHT, WIDTH) cloud.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.errors import CloudFieldError, EmptyCloudFileError, TruncatedCloudError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.cloud.structured import cloud_from_structured
from pivot_nav.errors import CloudError

__all__ = ["PCD_ENCODINGS", "PcdHeader", "parse_pcd_header", "read_pcd", "write_pcd"]

PCD_ENCODINGS = ("ascii", "binary", "binary_compressed")
_TYPES: dict[tuple[str, int], str] = {
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
    ("F", 4): "f4",
    ("F", 8): "f8",
}
_MAX_HEADER = 1 << 16


class PcdHeader:
    """The parsed header of a PCD file."""

    def __init__(
        self,
        fields: list[str],
        dtypes: list[np.dtype[Any]],
        counts: list[int],
        width: int,
        height: int,
        points: int,
        data: str,
        data_offset: int,
        viewpoint: tuple[float, ...],
    ) -> None:
        self.fields = fields
        self.dtypes = dtypes
        self.counts = counts
        self.width = width
        self.height = height
        self.points = points
        self.data = data
        self.data_offset = data_offset
        self.viewpoint = viewpoint

    def record_dtype(self) -> np.dtype[Any]:
        """Packed structured dtype of one point (little-endian, PCL's binary layout)."""
        spec: list[Any] = []
        for i, (name, dt, count) in enumerate(zip(self.fields, self.dtypes, self.counts, strict=True)):
            label = name if name != "_" else f"_pad{i}"
            spec.append((label, dt) if count == 1 else (label, dt, (count,)))
        return np.dtype(spec)


def parse_pcd_header(raw: bytes, source: str) -> PcdHeader:
    """Parse the header of PCD bytes ``raw``.

    Raises:
        CloudError: the header is malformed; CloudFieldError: a field type is unknown.
    """
    keys: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0 or pos > _MAX_HEADER:
            raise TruncatedCloudError(f"{source}: PCD header ends before its DATA line")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        keys[key.upper()] = vals
        if key.upper() == "DATA":
            break
    for need in ("FIELDS", "SIZE", "TYPE", "WIDTH", "DATA"):
        if need not in keys:
            raise CloudError(f"{source}: PCD header lacks {need}")
    fields = keys["FIELDS"]
    sizes, types = keys["SIZE"], keys["TYPE"]
    counts = keys.get("COUNT", ["1"] * len(fields))
    if not (len(sizes) == len(types) == len(counts) == len(fields)):
        raise CloudError(
            f"{source}: PCD header has {len(fields)} FIELDS but {len(sizes)} SIZE, "
            f"{len(types)} TYPE and {len(counts)} COUNT entries"
        )
    try:
        width = int(keys["WIDTH"][0])
        height = int(keys.get("HEIGHT", ["1"])[0])
        points = int(keys.get("POINTS", [str(width * height)])[0])
        count_i = [int(c) for c in counts]
        size_i = [int(s) for s in sizes]
        viewpoint = tuple(float(v) for v in keys.get("VIEWPOINT", []))
    except (ValueError, IndexError):
        raise CloudError(
            f"{source}: PCD header has a non-numeric WIDTH, HEIGHT, POINTS, SIZE or COUNT"
        ) from None
    dtypes = []
    for name, t, s in zip(fields, types, size_i, strict=True):
        kind = _TYPES.get((t.upper(), s))
        if kind is None:
            raise CloudFieldError(
                f"{source}: PCD field {name!r} has unknown type {t!r} of size {s}; accepted: "
                + ", ".join(f"{a}{b}" for a, b in _TYPES)
            )
        dtypes.append(np.dtype("<" + kind))
    data = keys["DATA"][0].lower() if keys["DATA"] else ""
    if data not in PCD_ENCODINGS:
        raise CloudError(f"{source}: PCD DATA {data!r} is unknown; accepted: {list(PCD_ENCODINGS)}")
    if points != width * height:
        raise CloudError(f"{source}: PCD POINTS {points} != WIDTH {width} x HEIGHT {height}")
    return PcdHeader(fields, dtypes, count_i, width, height, points, data, pos, viewpoint)


def _decode_ascii(body: bytes, hdr: PcdHeader, source: str) -> NDArray[Any]:
    dtype = hdr.record_dtype()
    ncol = sum(hdr.counts)
    tokens = body.split()
    if len(tokens) < hdr.points * ncol:
        raise TruncatedCloudError(
            f"{source}: PCD ascii data has {len(tokens)} values, expected {hdr.points * ncol} "
            f"({hdr.points} points x {ncol} values)"
        )
    try:
        table = np.array(tokens[: hdr.points * ncol], dtype=np.float64).reshape(hdr.points, ncol)
    except ValueError:
        raise CloudError(f"{source}: PCD ascii data holds a value that is not a number") from None
    out = np.zeros(hdr.points, dtype=dtype)
    col = 0
    for name in dtype.names or ():
        c = hdr.counts[(dtype.names or ()).index(name)]
        out[name] = table[:, col] if c == 1 else table[:, col : col + c]
        col += c
    return out


def _decode_compressed(body: bytes, hdr: PcdHeader, source: str) -> NDArray[Any]:
    from pivot_nav.cloud.lzf import lzf_decompress

    if len(body) < 8:
        raise TruncatedCloudError(f"{source}: PCD binary_compressed data lacks its 8-byte size header")
    csize, usize = (int(v) for v in np.frombuffer(body[:8], dtype="<u4"))
    dtype = hdr.record_dtype()
    if usize != hdr.points * dtype.itemsize:
        raise CloudError(
            f"{source}: PCD binary_compressed expands to {usize} bytes, expected "
            f"{hdr.points * dtype.itemsize} for {hdr.points} points of {dtype.itemsize} bytes"
        )
    if len(body) - 8 < csize:
        raise TruncatedCloudError(
            f"{source}: PCD binary_compressed data is truncated ({len(body) - 8} of {csize} bytes)"
        )
    raw = lzf_decompress(body[8 : 8 + csize], usize, source=source) if usize else b""
    out = np.zeros(hdr.points, dtype=dtype)
    pos = 0
    layout: dict[str, Any] = dict(dtype.fields or {})
    for name in dtype.names or ():
        field_dt: np.dtype[Any] = layout[name][0]
        nbytes = field_dt.itemsize * hdr.points
        values = np.frombuffer(raw, dtype=field_dt.base, count=nbytes // field_dt.base.itemsize, offset=pos)
        out[name] = values.reshape(out[name].shape)
        pos += nbytes
    return out


def read_pcd(
    path: str | Path,
    *,
    organised: bool | None = None,
    shape: Any = None,
    layout: str = "row-major",
    frame_id: str | None = None,
) -> PointCloud:
    """Read a PCD v0.7 file (ascii, binary or binary_compressed).

    ``HEIGHT > 1`` makes an organised cloud (no-returns kept as NaN); otherwise non-finite
    points are dropped and counted. ``shape``/``layout``/``organised`` as in
    :func:`pivot_nav.cloud.read_cloud`.

    Raises:
        EmptyCloudFileError, TruncatedCloudError, CloudFieldError (unknown type, missing x/y/z).
    """
    p = Path(path)
    raw = p.read_bytes()
    if not raw:
        raise EmptyCloudFileError(f"{p}: file is empty")
    hdr = parse_pcd_header(raw, str(p))
    body = raw[hdr.data_offset :]
    dtype = hdr.record_dtype()
    if hdr.data == "ascii":
        arr = _decode_ascii(body, hdr, str(p))
    elif hdr.data == "binary":
        need = hdr.points * dtype.itemsize
        if len(body) < need:
            raise TruncatedCloudError(
                f"{p}: PCD binary data is truncated ({len(body)} of {need} bytes for {hdr.points} points)"
            )
        arr = np.frombuffer(body, dtype=dtype, count=hdr.points).copy()
    else:
        arr = _decode_compressed(body, hdr, str(p))
    return cloud_from_structured(
        arr,
        source=str(p),
        shape=shape,
        layout=layout,
        organised=organised,
        native_shape=(hdr.height, hdr.width),
        frame_id=frame_id or "lidar",
    )


def _pcd_type(dt: np.dtype[Any]) -> tuple[str, int]:
    kind = {"i": "I", "u": "U", "f": "F", "b": "U"}.get(dt.kind)
    if kind is None or (kind, dt.itemsize) not in _TYPES:
        raise CloudFieldError(f"cannot write a field of dtype {dt} to PCD")
    return kind, dt.itemsize


def _columns(cloud: PointCloud) -> list[tuple[str, NDArray[Any]]]:
    cols: list[tuple[str, NDArray[Any]]] = [
        ("x", cloud.xyz[:, 0]),
        ("y", cloud.xyz[:, 1]),
        ("z", cloud.xyz[:, 2]),
    ]
    taken = {"x", "y", "z"}
    if cloud.intensity is not None and "intensity" not in cloud.fields:
        cols.append(("intensity", cloud.intensity))
        taken.add("intensity")
    if cloud.ring is not None and "ring" not in cloud.fields:
        ring = cloud.ring
        fits = ring.size == 0 or (ring.min() >= 0 and ring.max() < 1 << 16)
        cols.append(("ring", ring.astype(np.uint16) if fits else ring))
        taken.add("ring")
    for name, values in cloud.fields.items():
        if name in taken or " " in name:
            continue
        v = np.asarray(values)
        cols.append((name, v.astype(np.uint8) if v.dtype == np.bool_ else v))
    return cols


def write_pcd(
    path: str | Path,
    cloud: PointCloud,
    *,
    encoding: Literal["ascii", "binary", "binary_compressed"] = "binary",
) -> Path:
    """Write ``cloud`` as a PCD v0.7 file; returns the path.

    Fields: x, y, z (F4), intensity (F4), ring (U2) and every entry of ``cloud.fields`` with its
    own dtype (2-D entries as COUNT > 1). Organised clouds keep WIDTH x HEIGHT and their NaNs.
    """
    if encoding not in PCD_ENCODINGS:
        raise CloudError(f"unknown PCD encoding {encoding!r}; accepted: {list(PCD_ENCODINGS)}")
    p = Path(path)
    cols = _columns(cloud)
    n = len(cloud)
    h, w = cloud.shape if cloud.shape is not None else (1, n)
    spec: list[Any] = []
    sizes, types, counts = [], [], []
    for name, v in cols:
        count = 1 if v.ndim == 1 else int(np.prod(v.shape[1:]))
        t, s = _pcd_type(v.dtype)
        sizes.append(str(s))
        types.append(t)
        counts.append(str(count))
        base = np.dtype("<" + _TYPES[(t, s)])
        spec.append((name, base) if count == 1 else (name, base, (count,)))
    dtype = np.dtype(spec)
    arr = np.empty(n, dtype=dtype)
    for name, v in cols:
        arr[name] = v.reshape(arr[name].shape)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        f"FIELDS {' '.join(n_ for n_, _ in cols)}\n"
        f"SIZE {' '.join(sizes)}\n"
        f"TYPE {' '.join(types)}\n"
        f"COUNT {' '.join(counts)}\n"
        f"WIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {encoding}\n"
    ).encode("ascii")
    if encoding == "ascii":
        buf = io.StringIO()
        flat_cols = []
        fmts = []
        for name, _ in cols:
            v = arr[name].reshape(n, -1)
            for k in range(v.shape[1]):
                flat_cols.append(v[:, k])
                fmts.append("%.9g" if v.dtype == np.float32 else "%.17g" if v.dtype.kind == "f" else "%d")
        wide = any(c.dtype.itemsize == 8 and c.dtype.kind in "iu" for c in flat_cols)
        table = np.empty((n, len(flat_cols)), dtype=object if wide else np.float64)
        for k, c in enumerate(flat_cols):
            table[:, k] = c
        np.savetxt(buf, table, fmt=fmts, delimiter=" ")
        body = buf.getvalue().encode("ascii")
    elif encoding == "binary":
        body = arr.tobytes()
    else:
        from pivot_nav.cloud.lzf import lzf_compress

        raw = b"".join(np.ascontiguousarray(arr[name]).tobytes() for name, _ in cols)
        comp = lzf_compress(raw)
        body = np.array([len(comp), len(raw)], dtype="<u4").tobytes() + comp
    p.write_bytes(header + body)
    return p
