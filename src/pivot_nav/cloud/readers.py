"""``read_cloud``: one entry point for every point-cloud file pivot-nav reads.

The reader is chosen by the file's content (magic bytes) first, then by its extension; see
``docs/formats.md`` for the formats and their options.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pivot_nav.cloud.arrays import read_bin, read_npy
from pivot_nav.cloud.bag import read_bag_cloud
from pivot_nav.cloud.errors import EmptyCloudFileError, UnsupportedCloudFormatError
from pivot_nav.cloud.pcd import read_pcd
from pivot_nav.cloud.ply import read_ply
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.errors import CloudError

__all__ = ["EXTENSIONS", "READERS", "detect_format", "read_cloud", "read_ouster", "reader_options"]


def read_ouster(
    path: str | Path,
    *,
    meta: str | Path | None = None,
    index: int = 0,
    frame_id: str | None = None,
) -> PointCloud:
    """Read scan ``index`` of an Ouster pcap/osf (ouster-sdk imported on first use).

    See :func:`pivot_nav.cloud.ouster.read_ouster`.
    """
    from pivot_nav.cloud.ouster import read_ouster as _read

    return _read(path, meta=meta, index=index, frame_id=frame_id)


READERS: dict[str, Callable[..., PointCloud]] = {
    "pcd": read_pcd,
    "ply": read_ply,
    "npy": read_npy,
    "bin": read_bin,
    "bag": read_bag_cloud,
    "ouster": read_ouster,
}
EXTENSIONS: dict[str, str] = {
    ".pcd": "pcd",
    ".ply": "ply",
    ".npy": "npy",
    ".npz": "npy",
    ".bin": "bin",
    ".bag": "bag",
    ".mcap": "bag",
    ".db3": "bag",
    ".pcap": "ouster",
    ".osf": "ouster",
}
_PCAP_MAGIC = (
    b"\xd4\xc3\xb2\xa1",
    b"\xa1\xb2\xc3\xd4",
    b"\x4d\x3c\xb2\xa1",
    b"\xa1\xb2\x3c\x4d",
    b"\x0a\x0d\x0d\x0a",
)


def reader_options(fmt: str) -> tuple[str, ...]:
    """The keyword options the reader of format ``fmt`` accepts."""
    params = inspect.signature(READERS[fmt]).parameters.values()
    return tuple(p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY)


def _sniff(head: bytes) -> str | None:
    if head.startswith((b"\x93NUMPY", b"PK\x03\x04")):
        return "npy"
    if head.startswith((b"ply\n", b"ply\r\n")):
        return "ply"
    if head.startswith((b"#ROSBAG", b"\x89MCAP", b"SQLite format 3\x00")):
        return "bag"
    if head[:4] in _PCAP_MAGIC or b"OSF" in head[:16]:
        return "ouster"
    if head.lstrip().startswith((b"#", b"VERSION", b"FIELDS")) and b"FIELDS" in head and b"DATA" in head:
        return "pcd"
    return None


def detect_format(path: str | Path) -> str:
    """Name of the reader for ``path`` ("pcd", "ply", "npy", "bin", "bag" or "ouster").

    Raises:
        CloudError: the path does not exist; EmptyCloudFileError: it is empty;
        UnsupportedCloudFormatError: no reader applies (the message lists the accepted ones).
    """
    p = Path(path)
    if not p.exists():
        raise CloudError(f"{p}: no such file or directory")
    if p.is_dir():
        if (p / "metadata.yaml").is_file() or any(p.glob("*.mcap")) or any(p.glob("*.db3")):
            return "bag"
        raise UnsupportedCloudFormatError(f"{p}: is a directory but not a ROS 2 bag (no metadata.yaml)")
    if p.stat().st_size == 0:
        raise EmptyCloudFileError(f"{p}: file is empty")
    with p.open("rb") as fh:
        head = fh.read(4096)
    found = _sniff(head)
    if found is not None:
        return found
    ext = p.suffix.lower()
    if ext in EXTENSIONS:
        return EXTENSIONS[ext]
    raise UnsupportedCloudFormatError(
        f"{p}: unsupported point-cloud format (extension {ext or 'none'!r}, content not recognised); "
        f"accepted: {', '.join(sorted(EXTENSIONS))} and ROS 2 bag directories"
    )


def read_cloud(path: str | Path, **opts: Any) -> PointCloud:
    """Read a point cloud from any supported file; options go to the format's reader.

    Options set to None are ignored, so callers may pass e.g. ``topic=None`` for any file.
    Common ones: ``organised`` (None: detect, False: unorganised, True: require), ``shape=(H, W)``
    and ``layout`` ("row-major" | "ring-fastest") for PCD/PLY/npy/bin, ``key`` for npz,
    ``columns`` and ``zero_is_noreturn`` for bin, ``topic``/``index``/``time`` for bags,
    ``meta``/``index`` for Ouster pcap/osf, ``frame_id`` everywhere.

    Returns:
        The cloud: organised clouds keep no-returns as NaN; unorganised ones are finite, with
        the removed points counted in ``dropped_nonfinite``.

    Raises:
        CloudError (or a subclass from :mod:`pivot_nav.cloud.errors`) naming the file and problem.
    """
    fmt = detect_format(path)
    given = {k: v for k, v in opts.items() if v is not None}
    accepted = reader_options(fmt)
    unknown = sorted(set(given) - set(accepted))
    if unknown:
        raise CloudError(
            f"{path}: option(s) {unknown} do not apply to {fmt} files; accepted: {list(accepted)}"
        )
    return READERS[fmt](path, **given)
