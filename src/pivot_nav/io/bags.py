"""ROS 1 / ROS 2 bag access through rosbags: listing, topic selection, reading and writing.

Reading goes through ``rosbags.highlevel.AnyReader`` (ROS 1 ``.bag``, ROS 2 sqlite3 and
mcap). Writing produces ROS 2 bags (mcap by default, sqlite3 on request) or ROS 1 bags.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pivot_nav.errors import BagError

__all__ = [
    "BagWriter",
    "TopicInfo",
    "default_typestore",
    "find_topic",
    "is_bag",
    "list_topics",
    "open_bag",
]


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: name, message type and message count."""

    topic: str
    msgtype: str
    count: int


def default_typestore(distro: str = "humble") -> Any:
    """The rosbags typestore used to decode messages without embedded definitions."""
    from rosbags.typesys import Stores, get_typestore

    stores = {
        "humble": Stores.ROS2_HUMBLE,
        "jazzy": Stores.ROS2_JAZZY,
        "noetic": Stores.ROS1_NOETIC,
    }
    if distro not in stores:
        raise BagError(f"unknown ROS distribution {distro!r}; accepted: {sorted(stores)}")
    return get_typestore(stores[distro])


def is_bag(path: str | Path) -> bool:
    """True when ``path`` looks like a ROS 1 bag, a ROS 2 bag directory, or a ``.mcap``/``.db3``."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file() or any(p.glob("*.mcap")) or any(p.glob("*.db3"))
    return p.suffix in (".bag", ".mcap", ".db3")


def _bag_path(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists():
        raise BagError(f"bag {p} does not exist")
    # A bare .mcap/.db3 file inside a rosbag2 directory is opened through its directory.
    if p.is_file() and p.suffix in (".mcap", ".db3") and (p.parent / "metadata.yaml").is_file():
        return p.parent
    return p


@contextmanager
def open_bag(paths: str | Path | Sequence[str | Path]) -> Iterator[Any]:
    """Open one or more bags as a ``rosbags`` ``AnyReader`` (context manager).

    Raises:
        BagError: a path is missing or is not a readable bag.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError

    seq = [paths] if isinstance(paths, str | Path) else list(paths)
    if not seq:
        raise BagError("no bag given")
    resolved = [_bag_path(p) for p in seq]
    reader = AnyReader(resolved, default_typestore=default_typestore())
    try:
        reader.open()
    except (AnyReaderError, Exception) as exc:
        names = ", ".join(str(p) for p in resolved)
        raise BagError(f"cannot open bag {names}: {exc}") from None
    try:
        yield reader
    finally:
        reader.close()


def list_topics(reader: Any) -> list[TopicInfo]:
    """Topics of an open reader, merged over connections, sorted by name."""
    merged: dict[tuple[str, str], int] = {}
    for c in reader.connections:
        merged[(c.topic, c.msgtype)] = merged.get((c.topic, c.msgtype), 0) + int(c.msgcount)
    return [TopicInfo(t, m, n) for (t, m), n in sorted(merged.items())]


def _describe(topics: list[TopicInfo]) -> str:
    if not topics:
        return "the bag holds no topics"
    return "available topics: " + ", ".join(f"{t.topic} [{t.msgtype}, {t.count}]" for t in topics)


def find_topic(
    reader: Any, msgtypes: Sequence[str], topic: str | None = None, *, what: str = "messages"
) -> list[Any]:
    """Connections of the topic to read: ``topic`` if given, else the only one of ``msgtypes``.

    Raises:
        BagError: the named topic is missing or has another type, or no/several topics of the
            accepted types exist; the message lists the available topics and their types.
    """
    topics = list_topics(reader)
    accepted = set(msgtypes)
    if topic is not None:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise BagError(f"topic {topic!r} not found for {what}; {_describe(topics)}")
        bad = {c.msgtype for c in conns} - accepted
        if bad:
            raise BagError(
                f"topic {topic!r} has type {sorted(bad)[0]}, {what} need one of {sorted(accepted)}; "
                f"{_describe(topics)}"
            )
        return conns
    candidates = sorted({c.topic for c in reader.connections if c.msgtype in accepted})
    if not candidates:
        raise BagError(f"no topic of type {sorted(accepted)} for {what}; {_describe(topics)}")
    if len(candidates) > 1:
        raise BagError(
            f"several topics can hold {what} ({', '.join(candidates)}): name one; {_describe(topics)}"
        )
    return [c for c in reader.connections if c.topic == candidates[0]]


class BagWriter:
    """Write messages to a new bag: ROS 2 (mcap or sqlite3) or ROS 1.

    MCAP bags are written with zstd chunk compression unless ``compress=False``; it is part of
    the MCAP format, so ros2 bag, Foxglove and rosbags read them without extra steps.

    Example::

        with BagWriter(tmp / "drive", storage="mcap") as w:
            w.write("/imu", "sensor_msgs/msg/Imu", t_ns, msg)
    """

    def __init__(
        self,
        path: str | Path,
        *,
        storage: Literal["mcap", "sqlite3", "ros1"] = "mcap",
        distro: str = "humble",
        compress: bool = True,
    ) -> None:
        self.path = Path(path)
        self.storage = storage
        self.compress = compress
        self.typestore = default_typestore("noetic" if storage == "ros1" else distro)
        self._conns: dict[str, Any] = {}
        self._writer: Any = None
        if self.path.exists():
            raise BagError(f"bag output {self.path} already exists; choose a new path")

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Create the bag on disk."""
        if self.storage == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            self._writer = Writer1(self.path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
            self._writer = Writer(self.path, version=9, storage_plugin=plugin)
            if self.compress and self.storage == "mcap":
                from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

                # Native MCAP chunk compression (zstd): Foxglove and rosbags read it as is.
                self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()

    def connection(self, topic: str, msgtype: str) -> Any:
        """The connection of ``topic``, added on first use."""
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._conns[topic] = conn
        elif conn.msgtype != msgtype:
            raise BagError(f"topic {topic!r} already holds {conn.msgtype}, cannot write {msgtype}")
        return conn

    def write(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        """Serialise and write one message object at ``t_ns`` (bag receive time)."""
        conn = self.connection(topic, msgtype)
        if self.storage == "ros1":
            raw = self.typestore.serialize_ros1(msg, msgtype)
        else:
            raw = self.typestore.serialize_cdr(msg, msgtype)
        self._writer.write(conn, int(t_ns), raw)

    def write_raw(self, topic: str, msgtype: str, t_ns: int, raw: bytes) -> None:
        """Write an already serialised message (CDR for ROS 2, ROS 1 wire format for ROS 1)."""
        self._writer.write(self.connection(topic, msgtype), int(t_ns), raw)

    def close(self) -> None:
        """Finish the bag (writes the index / metadata)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
