"""Recover the readable part of a truncated MCAP file (a recording cut off by a crash or a full disk).

An MCAP file whose end was cut off has no footer or summary, so the indexed reader cannot open
it. The records are still in order from the start: this reader walks them (chunks decompressed
one at a time, zstd or lz4), yields the messages of every complete chunk and stops at the
first incomplete record, saying where (byte offset, last log time). It offers the small part of
the ``rosbags`` reader interface that :mod:`pivot_nav.grounding.bagread` uses: ``connections``,
``messages(connections)`` and ``deserialize(raw, msgtype)``.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pivot_nav.errors import BagError

__all__ = ["RecoveredConnection", "TruncatedMcapReader", "mcap_file_of"]

_MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_FOOTER, _OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x02, 0x0F


@dataclass
class RecoveredConnection:
    """A channel found while scanning (``msgcount`` counts the messages seen so far)."""

    id: int
    topic: str
    msgtype: str
    msgcount: int = 0
    ext: Any = None


def mcap_file_of(path: str | Path) -> Path | None:
    """The single ``.mcap`` file of a bag path (the file itself or a rosbag2 directory), or None."""
    p = Path(path)
    if p.is_file() and p.suffix == ".mcap":
        return p
    if p.is_dir():
        files = sorted(p.glob("*.mcap"))
        if len(files) == 1:
            return files[0]
    return None


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return buf[pos + 4 : pos + 4 + n].decode(), pos + 4 + n


def _decompress(kind: str, data: bytes, size: int) -> bytes:
    if not kind:
        return data
    if kind == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]
        except ImportError:
            from backports import zstd  # type: ignore[no-redef]
        out: bytes = zstd.decompress(data)
        return out
    if kind == "lz4":
        from lz4.frame import decompress  # type: ignore[import-untyped]

        res: bytes = decompress(data)
        return res
    raise BagError(f"MCAP chunk compression {kind!r} is not supported; accepted: zstd, lz4, none")


class TruncatedMcapReader:
    """Sequential reader of the complete records of a (truncated) MCAP file.

    After :meth:`scan_channels` or a full :meth:`messages` pass, ``stopped_at`` is the byte
    offset of the first incomplete record (None when the file ended cleanly) and
    ``last_time_ns`` the log time of the last message read.
    """

    def __init__(self, path: str | Path) -> None:
        from pivot_nav.io.bags import default_typestore

        self.path = Path(path)
        self.size = self.path.stat().st_size
        self.typestore = default_typestore()
        self.stopped_at: int | None = None
        self.last_time_ns: int | None = None
        self.messages_read = 0
        self._schemas: dict[int, str] = {}
        self._channels: dict[int, RecoveredConnection] = {}
        self.scan_channels()

    @property
    def connections(self) -> list[RecoveredConnection]:
        """The channels found in the readable part."""
        return list(self._channels.values())

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Decode one CDR message with the default typestore."""
        return self.typestore.deserialize_cdr(raw, msgtype)

    def _records(self, data: bytes, start: int, end: int) -> Iterator[tuple[int, int, bytes, int]]:
        """(opcode, offset, body, next offset) of the complete records in data[start:end]."""
        pos = start
        while pos + 9 <= end:
            op = data[pos]
            (length,) = struct.unpack_from("<Q", data, pos + 1)
            body_start = pos + 9
            if body_start + length > end:
                return
            yield op, pos, data[body_start : body_start + length], body_start + length
            pos = body_start + length

    def _inner(self, body: bytes) -> Iterator[tuple[int, bytes]]:
        for op, _off, rec, _next in self._records(body, 0, len(body)):
            yield op, rec

    def _walk(self, decode_chunks: bool) -> Iterator[tuple[int, bytes]]:
        """Top-level records and, when asked, the records inside each complete chunk."""
        data = self.path.read_bytes() if self.size < 64 << 20 else None
        if data is None:
            yield from self._walk_file(decode_chunks)
            return
        if not data.startswith(_MAGIC):
            raise BagError(f"{self.path} is not an MCAP file (bad magic)")
        pos = len(_MAGIC)
        self.stopped_at = None
        for op, _off, body, nxt in self._records(data, pos, len(data)):
            pos = nxt
            if op in (_OP_FOOTER, _OP_DATA_END):
                return
            if op == _OP_CHUNK:
                if decode_chunks:
                    yield from self._chunk(body)
            else:
                yield op, body
        if pos < len(data):
            self.stopped_at = pos

    def _walk_file(self, decode_chunks: bool) -> Iterator[tuple[int, bytes]]:
        with self.path.open("rb") as fh:
            if fh.read(len(_MAGIC)) != _MAGIC:
                raise BagError(f"{self.path} is not an MCAP file (bad magic)")
            pos = len(_MAGIC)
            self.stopped_at = None
            while True:
                head = fh.read(9)
                if len(head) < 9:
                    if head:
                        self.stopped_at = pos
                    return
                op = head[0]
                (length,) = struct.unpack_from("<Q", head, 1)
                if pos + 9 + length > self.size:
                    self.stopped_at = pos
                    return
                if op in (_OP_FOOTER, _OP_DATA_END):
                    return
                if op == _OP_CHUNK and not decode_chunks:
                    fh.seek(length, 1)
                else:
                    body = fh.read(length)
                    if op == _OP_CHUNK:
                        yield from self._chunk(body)
                    else:
                        yield op, body
                pos += 9 + length

    def _chunk(self, body: bytes) -> Iterator[tuple[int, bytes]]:
        (usize,) = struct.unpack_from("<Q", body, 16)
        kind, pos = _string(body, 28)
        (n,) = struct.unpack_from("<Q", body, pos)
        records = _decompress(kind, body[pos + 8 : pos + 8 + n], usize)
        yield from self._inner(records)

    def _learn(self, op: int, body: bytes) -> None:
        if op == _OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", body, 0)
            name, _ = _string(body, 2)
            self._schemas[sid] = name
        elif op == _OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, _ = _string(body, 4)
            if cid not in self._channels:
                self._channels[cid] = RecoveredConnection(cid, topic, self._schemas.get(sid, ""))

    def scan_channels(self) -> None:
        """Find every schema and channel in the readable part (decompresses the chunks once)."""
        for op, body in self._walk(decode_chunks=True):
            self._learn(op, body)
            if op == _OP_MESSAGE:
                (cid,) = struct.unpack_from("<H", body, 0)
                if cid in self._channels:
                    self._channels[cid].msgcount += 1

    def messages(
        self, connections: Sequence[Any] | None = None
    ) -> Iterator[tuple[RecoveredConnection, int, bytes]]:
        """(connection, log time ns, raw CDR) of every readable message on ``connections``."""
        wanted = None if connections is None else {c.id for c in connections}
        self.messages_read = 0
        for op, body in self._walk(decode_chunks=True):
            if op != _OP_MESSAGE:
                self._learn(op, body)
                continue
            (cid,) = struct.unpack_from("<H", body, 0)
            (log_time,) = struct.unpack_from("<Q", body, 6)
            self.last_time_ns = int(log_time)
            self.messages_read += 1
            if wanted is not None and cid not in wanted:
                continue
            conn = self._channels.get(cid)
            if conn is not None:
                yield conn, int(log_time), body[22:]

    def where_stopped(self) -> str:
        """Where the readable part ends, in words."""
        last = "no message" if self.last_time_ns is None else f"log time {self.last_time_ns * 1e-9:.3f} s"
        if self.stopped_at is None:
            return f"{self.path.name}: no footer, but every record is complete (last message at {last})"
        return (
            f"{self.path.name} is truncated: an incomplete record at byte {self.stopped_at} of "
            f"{self.size}; read the complete chunks before it (last message at {last})"
        )
