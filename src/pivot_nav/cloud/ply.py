"""PLY reader and writer (ascii, binary little- and big-endian).

The ``vertex`` element is read with every scalar property it has (char ... double, or their
``int8`` ... ``float64`` spellings); other elements (faces, ...) are skipped. A per-vertex
``ring`` or time field ``t`` makes the cloud organised (see :mod:`pivot_nav.cloud.structured`).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.cloud.errors import CloudFieldError, EmptyCloudFileError, TruncatedCloudError
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.cloud.structured import cloud_from_structured
from pivot_nav.errors import CloudError

__all__ = ["PLY_TYPES", "read_ply", "write_ply"]

PLY_TYPES: dict[str, str] = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}
_NUMPY_TO_PLY = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint"}
_NUMPY_TO_PLY |= {"f4": "float", "f8": "double"}


class _Element:
    def __init__(self, name: str, count: int) -> None:
        self.name = name
        self.count = count
        self.props: list[tuple[str, str]] = []  # (name, numpy kind)
        self.lists: list[tuple[str, str, str]] = []  # (name, count kind, item kind)
        self.order: list[tuple[str, bool]] = []  # (name, is_list) in file order


def _kind(t: str, source: str, prop: str) -> str:
    if t not in PLY_TYPES:
        raise CloudFieldError(
            f"{source}: PLY property {prop!r} has unknown type {t!r}; accepted: {sorted(set(PLY_TYPES))}"
        )
    return PLY_TYPES[t]


def _parse_header(raw: bytes, source: str) -> tuple[str, list[_Element], int]:
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise TruncatedCloudError(f"{source}: PLY header is missing 'ply' or 'end_header'")
    nl = raw.find(b"\n", end)
    body_start = len(raw) if nl < 0 else nl + 1
    fmt = ""
    elements: list[_Element] = []
    for line in raw[:end].decode("ascii", errors="replace").splitlines()[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3:
            try:
                elements.append(_Element(words[1], int(words[2])))
            except ValueError:
                raise CloudError(f"{source}: PLY element line {line!r} has a non-numeric count") from None
        elif words[0] == "property" and elements:
            el = elements[-1]
            if len(words) == 5 and words[1] == "list":
                el.lists.append(
                    (words[4], _kind(words[2], source, words[4]), _kind(words[3], source, words[4]))
                )
                el.order.append((words[4], True))
            elif len(words) == 3:
                el.props.append((words[2], _kind(words[1], source, words[2])))
                el.order.append((words[2], False))
            else:
                raise CloudError(f"{source}: PLY property line {line!r} is malformed")
    if fmt not in _FORMATS:
        raise CloudError(f"{source}: PLY format {fmt!r} is unknown; accepted: {sorted(_FORMATS)}")
    return fmt, elements, body_start


def _skip_binary(el: _Element, body: bytes, pos: int, order: str, source: str) -> int:
    if not el.lists:
        return pos + el.count * int(np.dtype([(n, order + k) for n, k in el.props]).itemsize)
    kinds = dict(el.props)
    lists = {n: (c, i) for n, c, i in el.lists}
    for _ in range(el.count):
        for name, is_list in el.order:
            if is_list:
                ck, ik = lists[name]
                if pos + np.dtype(ck).itemsize > len(body):
                    raise TruncatedCloudError(f"{source}: PLY element {el.name!r} is truncated")
                cnt = int(np.frombuffer(body, dtype=order + ck, count=1, offset=pos)[0])
                pos += np.dtype(ck).itemsize + cnt * np.dtype(ik).itemsize
            else:
                pos += np.dtype(kinds[name]).itemsize
    return pos


def read_ply(
    path: str | Path,
    *,
    organised: bool | None = None,
    shape: Any = None,
    layout: str = "row-major",
    frame_id: str | None = None,
) -> PointCloud:
    """Read the vertices of a PLY file as a point cloud.

    Raises:
        EmptyCloudFileError, TruncatedCloudError, CloudFieldError (unknown property type,
        missing x/y/z, list properties on vertices), CloudError (no vertex element).
    """
    p = Path(path)
    raw = p.read_bytes()
    if not raw:
        raise EmptyCloudFileError(f"{p}: file is empty")
    src = str(p)
    fmt, elements, start = _parse_header(raw, src)
    vertex = next((e for e in elements if e.name == "vertex"), None)
    if vertex is None:
        raise CloudError(f"{src}: PLY has no 'vertex' element; it has {[e.name for e in elements]}")
    if vertex.lists:
        raise CloudFieldError(
            f"{src}: PLY vertex list properties {[n for n, _, _ in vertex.lists]} are not supported"
        )
    if vertex.count == 0:
        raise EmptyCloudFileError(f"{src}: PLY declares 0 vertices")
    body = raw[start:]
    order = _FORMATS[fmt]
    arr: NDArray[Any]
    if fmt == "ascii":
        lines = body.splitlines()
        skip = 0
        for el in elements:
            if el is vertex:
                break
            skip += el.count
        rows = lines[skip : skip + vertex.count]
        nprop = len(vertex.props)
        tokens = b" ".join(rows).split()
        if len(rows) < vertex.count or len(tokens) < vertex.count * nprop:
            raise TruncatedCloudError(f"{src}: PLY ascii data has {len(rows)} of {vertex.count} vertex lines")
        if len(tokens) != vertex.count * nprop:
            raise CloudError(f"{src}: PLY ascii vertex lines do not all have {nprop} values")
        try:
            table = np.array(tokens, dtype=np.float64).reshape(vertex.count, nprop)
        except ValueError:
            raise CloudError(f"{src}: PLY ascii vertex data holds a value that is not a number") from None
        arr = np.zeros(vertex.count, dtype=[(n, k) for n, k in vertex.props])
        for j, (name, _) in enumerate(vertex.props):
            arr[name] = table[:, j]
    else:
        pos = 0
        for el in elements:
            if el is vertex:
                break
            pos = _skip_binary(el, body, pos, order, src)
        dtype = np.dtype([(n, order + k) for n, k in vertex.props])
        need = vertex.count * dtype.itemsize
        if len(body) - pos < need:
            raise TruncatedCloudError(
                f"{src}: PLY binary vertex data is truncated ({max(0, len(body) - pos)} of {need} bytes "
                f"for {vertex.count} vertices)"
            )
        arr = np.frombuffer(body, dtype=dtype, count=vertex.count, offset=pos)
        arr = arr.astype(dtype.newbyteorder("=")) if order == ">" else arr.copy()
    return cloud_from_structured(
        arr, source=src, shape=shape, layout=layout, organised=organised, frame_id=frame_id or "lidar"
    )


def write_ply(path: str | Path, cloud: PointCloud, *, binary: bool = True, big_endian: bool = False) -> Path:
    """Write ``cloud`` as PLY vertices (x, y, z, intensity, ring, then ``cloud.fields``); returns the path.

    Organised clouds are written row-major with a ``ring`` property (the row), so the reader
    restores the (H, W) layout.
    """
    p = Path(path)
    n = len(cloud)
    cols: list[tuple[str, NDArray[Any]]] = [
        ("x", cloud.xyz[:, 0]),
        ("y", cloud.xyz[:, 1]),
        ("z", cloud.xyz[:, 2]),
    ]
    if cloud.intensity is not None and "intensity" not in cloud.fields:
        cols.append(("intensity", cloud.intensity))
    ring = cloud.ring
    if ring is None and cloud.shape is not None:
        ring = np.repeat(np.arange(cloud.shape[0], dtype=np.int32), cloud.shape[1])
    if ring is not None and "ring" not in cloud.fields:
        cols.append(
            ("ring", ring.astype(np.uint16) if ring.size and ring.min() >= 0 and ring.max() < 65536 else ring)
        )
    for name, values in cloud.fields.items():
        v = np.asarray(values)
        if v.ndim != 1 or any(name == c for c, _ in cols):
            continue
        if v.dtype == np.bool_:
            v = v.astype(np.uint8)
        if v.dtype.str[1:] not in _NUMPY_TO_PLY:
            raise CloudFieldError(f"cannot write field {name!r} of dtype {v.dtype} to PLY")
        cols.append((name, v))
    order = ">" if big_endian else "<"
    dtype = np.dtype([(name, order + v.dtype.str[1:]) for name, v in cols])
    arr = np.empty(n, dtype=dtype)
    for name, v in cols:
        arr[name] = v
    fmt = ("binary_big_endian" if big_endian else "binary_little_endian") if binary else "ascii"
    props = "".join(f"property {_NUMPY_TO_PLY[v.dtype.str[1:]]} {name}\n" for name, v in cols)
    header = f"ply\nformat {fmt} 1.0\ncomment written by pivot-nav\nelement vertex {n}\n{props}end_header\n"
    if binary:
        body = arr.tobytes()
    else:
        buf = io.StringIO()
        fmts = [
            "%.9g" if v.dtype == np.float32 else "%.17g" if v.dtype.kind == "f" else "%d" for _, v in cols
        ]
        table = np.empty((n, len(cols)), dtype=np.float64)
        for j, (_, v) in enumerate(cols):
            table[:, j] = v
        np.savetxt(buf, table, fmt=fmts, delimiter=" ")
        body = buf.getvalue().encode("ascii")
    p.write_bytes(header.encode("ascii") + body)
    return p
