"""Read grounding signals from ROS 1 and ROS 2 bags, decoding fixed-layout messages in bulk.

Bulk path: the raw messages of a topic are grouped by a layout key, each group joined into one
buffer and the needed fields cut out with numpy strided views. Layout keys:

* ``Imu``, ``Odometry``, ``Twist``, ``TwistStamped``: everything after the last string is
  fixed-size and ends the message, so fields sit at fixed offsets from the end; the key is the
  message size (a longer ``frame_id`` shifts the start, not the tail).
* ``BatteryState``: voltage and current follow the header, so their offset is the position
  after ``frame_id``; the key is the ``frame_id`` length (bytes 12..16 in both wire formats).

ROS 2 CDR (4-byte encapsulation header, 8-byte alignment counted after it) and ROS 1 (no header,
no alignment) differ before the tail but not inside it. The header stamp is at bytes 4..12 in
both. Every group is verified against rosbags' own deserialisation of its first and last
message; a group that does not match (or a big-endian CDR message, or an unknown layout) is
decoded one message at a time. ``sources[signal]["decode"]`` says which path ran.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.signals import Series, Signals
from pivot_nav.grounding.spill import SpillWriter
from pivot_nav.io.bags import find_topic, list_topics, open_bag

__all__ = ["SIGNAL_MSGTYPES", "ProgressFn", "iterate_raw", "open_readable", "read_bag_signals"]

ProgressFn = Callable[[int, int], None]
"""Called as ``progress(done, total)`` while messages are read."""

SIGNAL_MSGTYPES: dict[str, tuple[str, ...]] = {
    "battery": ("sensor_msgs/msg/BatteryState",),
    "imu": ("sensor_msgs/msg/Imu",),
    "cmd": ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist"),
    "odom": ("nav_msgs/msg/Odometry",),
}

# Tail-anchored fields: (column names, offset from the end in bytes, number of float64).
_TAIL: dict[str, tuple[int, list[tuple[tuple[str, ...], int]]]] = {
    # tail size, [(columns, offset from end)]
    "sensor_msgs/msg/Imu": (
        296,
        [(("qx", "qy", "qz", "qw"), 296), (("qcov0",), 264), (("ax", "ay", "az"), 96)],
    ),
    "nav_msgs/msg/Odometry": (
        680,
        [(("x", "y", "z"), 680), (("oqx", "oqy", "oqz", "oqw"), 656), (("u_odo",), 336)],
    ),
    "geometry_msgs/msg/TwistStamped": (48, [(("u_cmd",), 48)]),
    "geometry_msgs/msg/Twist": (48, [(("u_cmd",), 48)]),
}
_HAS_HEADER = {
    "sensor_msgs/msg/Imu",
    "nav_msgs/msg/Odometry",
    "geometry_msgs/msg/TwistStamped",
    "sensor_msgs/msg/BatteryState",
}


def _fields_of(msg: Any, msgtype: str) -> dict[str, float]:
    """The grounding fields of one deserialised message."""
    if msgtype == "sensor_msgs/msg/Imu":
        q, a = msg.orientation, msg.linear_acceleration
        return {
            "qx": q.x, "qy": q.y, "qz": q.z, "qw": q.w,
            "qcov0": float(msg.orientation_covariance[0]),
            "ax": a.x, "ay": a.y, "az": a.z,
        }  # fmt: skip
    if msgtype == "nav_msgs/msg/Odometry":
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        return {
            "x": p.x, "y": p.y, "z": p.z, "oqx": o.x, "oqy": o.y, "oqz": o.z, "oqw": o.w,
            "u_odo": msg.twist.twist.linear.x,
        }  # fmt: skip
    if msgtype == "geometry_msgs/msg/TwistStamped":
        return {"u_cmd": msg.twist.linear.x}
    if msgtype == "geometry_msgs/msg/Twist":
        return {"u_cmd": msg.linear.x}
    if msgtype == "sensor_msgs/msg/BatteryState":
        return {"voltage": float(msg.voltage), "current": float(msg.current)}
    raise KeyError(msgtype)


def _stamp(msg: Any) -> float | None:
    header = getattr(msg, "header", None)
    if header is None:
        return None
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


def _is_ros1(conn: Any) -> bool:
    from rosbags.interfaces import ConnectionExtRosbag1

    return isinstance(conn.ext, ConnectionExtRosbag1)


def _matrix(raws: Sequence[bytes], idx: NDArray[np.intp], size: int) -> NDArray[np.uint8]:
    buf = b"".join([raws[i] for i in idx])
    return np.frombuffer(buf, dtype=np.uint8).reshape(len(idx), size)


def _f8(mat: NDArray[np.uint8], start: int, count: int) -> NDArray[np.float64]:
    return np.ascontiguousarray(mat[:, start : start + 8 * count]).view("<f8").reshape(len(mat), count)


def _f4(mat: NDArray[np.uint8], start: int) -> NDArray[np.float64]:
    return np.ascontiguousarray(mat[:, start : start + 4]).view("<f4").reshape(-1).astype(np.float64)


def _stamps(mat: NDArray[np.uint8]) -> NDArray[np.float64]:
    sec = np.ascontiguousarray(mat[:, 4:8]).view("<u4").reshape(-1).astype(np.float64)
    nsec = np.ascontiguousarray(mat[:, 8:12]).view("<u4").reshape(-1).astype(np.float64)
    return sec + 1e-9 * nsec


def _decode_group(
    mat: NDArray[np.uint8], msgtype: str, ros1: bool, battery_offsets: tuple[int, int] | None
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.float64] | None] | None:
    """Fields and header stamps of one layout group, or None when the layout does not apply."""
    size = mat.shape[1]
    if not ros1 and not np.all(mat[:, 1] == 1):
        return None  # only little-endian CDR is decoded in bulk
    out: dict[str, NDArray[np.float64]] = {}
    if msgtype in _TAIL:
        tail, fields = _TAIL[msgtype]
        if size < tail + (0 if ros1 else 4):
            return None
        for names, off in fields:
            vals = _f8(mat, size - off, len(names))
            for k, name in enumerate(names):
                out[name] = vals[:, k]
    elif msgtype == "sensor_msgs/msg/BatteryState" and battery_offsets is not None:
        flen = int(np.frombuffer(mat[0, 12:16].tobytes(), "<u4")[0])
        start = 16 + flen
        if not ros1:
            start += (-(start - 4)) % 4  # float32 alignment counted after the CDR header
        v_off, i_off = battery_offsets
        if start + max(v_off, i_off) + 4 > size:
            return None
        out["voltage"] = _f4(mat, start + v_off)
        out["current"] = _f4(mat, start + i_off)
    else:
        return None
    stamps = _stamps(mat) if msgtype in _HAS_HEADER and size >= 12 else None
    return out, stamps


def _battery_offsets(sample: Any) -> tuple[int, int] | None:
    """Byte offsets of voltage and current after the header, from the message class's field order."""
    names = [n for n in type(sample).__dataclass_fields__ if not n.isupper() and n != "__msgtype__"]
    try:
        after = names[names.index("header") + 1 :]
        floats = after[: after.index("present")]
        return 4 * floats.index("voltage"), 4 * floats.index("current")
    except ValueError:
        return None


def _decode_signal(
    reader: Any,
    conns: Mapping[int, Any],
    conn_ids: NDArray[np.int64],
    raws: list[bytes],
    *,
    bulk: bool,
) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.float64], str]:
    """Decode messages of one signal; returns (columns, header stamps (NaN: none), decode path)."""
    n = len(raws)
    columns: dict[str, NDArray[np.float64]] = {}
    stamps = np.full(n, np.nan)
    paths: set[str] = set()
    done = np.zeros(n, dtype=bool)
    if bulk and n:
        sizes = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
        for cid in np.unique(conn_ids):
            conn = conns[int(cid)]
            ros1 = _is_ros1(conn)
            msgtype = conn.msgtype
            in_conn = conn_ids == cid
            if msgtype == "sensor_msgs/msg/BatteryState":
                lens = np.array(
                    [int.from_bytes(bytes(raws[i][12:16]), "little") if sizes[i] >= 16 else -1
                     for i in np.flatnonzero(in_conn)]
                )  # fmt: skip
                keys = np.full(n, -1, dtype=np.int64)
                keys[in_conn] = lens
            else:
                keys = np.where(in_conn, sizes, -1)
            for key in np.unique(keys[in_conn]):
                idx = np.flatnonzero(in_conn & (keys == key))
                if key < 0 or sizes[idx].min() < 16:
                    continue  # too short to hold a header: per message
                first = reader.deserialize(raws[idx[0]], msgtype)
                offsets = _battery_offsets(first) if msgtype == "sensor_msgs/msg/BatteryState" else None
                group_sizes = np.unique(sizes[idx])
                if group_sizes.size != 1:
                    continue  # battery messages whose arrays differ in length: per message
                res = _decode_group(_matrix(raws, idx, int(group_sizes[0])), msgtype, ros1, offsets)
                if res is None:
                    continue
                vals, st = res
                # Verify against rosbags on the first and last message of the group.
                ok = True
                for pos in {0, len(idx) - 1}:
                    ref = _fields_of(
                        first if pos == 0 else reader.deserialize(raws[idx[pos]], msgtype), msgtype
                    )
                    for name, want in ref.items():
                        got = float(vals[name][pos])
                        same = got == want or (np.isnan(got) and np.isnan(want))
                        if not (same or np.isclose(got, want, rtol=1e-6)):
                            ok = False
                if not ok:
                    continue
                for name, v in vals.items():
                    if name not in columns:
                        columns[name] = np.full(n, np.nan)
                    columns[name][idx] = v
                if st is not None:
                    stamps[idx] = st
                done[idx] = True
                paths.add("bulk")
    rest = np.flatnonzero(~done)
    if rest.size:
        paths.add("per-message")
        for i in rest:
            msgtype = conns[int(conn_ids[i])].msgtype
            msg = reader.deserialize(raws[i], msgtype)
            for name, fv in _fields_of(msg, msgtype).items():
                if name not in columns:
                    columns[name] = np.full(n, np.nan)
                columns[name][i] = fv
            st_i = _stamp(msg)
            if st_i is not None:
                stamps[i] = st_i
    return columns, stamps, "+".join(sorted(paths)) if paths else "none"


def iterate_raw(paths: str | Path | Sequence[str | Path], topics: Sequence[str] | None = None) -> int:
    """Iterate the raw messages of a bag without decoding (the reference for read throughput)."""
    with open_bag(paths) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        n = 0
        for _ in reader.messages(connections=conns):
            n += 1
        return n


def _select(reader: Any, name: str, topic: str | None) -> list[Any]:
    accepted = SIGNAL_MSGTYPES[name]
    if topic is None and not any(c.msgtype in accepted for c in reader.connections):
        return []
    conns: list[Any] = find_topic(reader, accepted, topic, what=f"{name} signal")
    return conns


class _Chunks:
    """Decoded columns and times of one signal, gathered chunk by chunk."""

    def __init__(self) -> None:
        self.columns: list[dict[str, NDArray[np.float64]]] = []
        self.stamps: list[NDArray[np.float64]] = []
        self.log: list[NDArray[np.float64]] = []
        self.paths: set[str] = set()
        self.count = 0

    def add(self, cols: dict[str, NDArray[np.float64]], stamps: NDArray[np.float64], log: NDArray[np.float64],
            path: str) -> None:  # fmt: skip
        self.columns.append(cols)
        self.stamps.append(stamps)
        self.log.append(log)
        self.paths.update(path.split("+"))
        self.count += len(log)

    def joined(self) -> tuple[dict[str, NDArray[np.float64]], NDArray[np.float64], NDArray[np.float64]]:
        names = sorted(set().union(*(c.keys() for c in self.columns))) if self.columns else []
        cols = {
            n: np.concatenate([c.get(n, np.full(len(lg), np.nan)) for c, lg in zip(self.columns, self.log,
                                                                                      strict=True)])
            for n in names
        }  # fmt: skip
        stamps = np.concatenate(self.stamps) if self.stamps else np.zeros(0)
        log = np.concatenate(self.log) if self.log else np.zeros(0)
        return cols, stamps, log

    @property
    def path(self) -> str:
        known = sorted(self.paths - {"none"})
        return "+".join(known) if known else "none"


def open_readable(paths: str | Path | Sequence[str | Path], warnings_out: list[str]) -> tuple[Any, Any]:
    """(exit stack, reader): ``open_bag``'s reader, or the recovery reader of an MCAP bag cut off mid-chunk.

    Notes on the fallback are appended to ``warnings_out``.
    """
    import contextlib

    from pivot_nav.errors import BagError
    from pivot_nav.grounding.mcapscan import TruncatedMcapReader, mcap_file_of

    stack = contextlib.ExitStack()
    try:
        return stack, stack.enter_context(open_bag(paths))
    except BagError as exc:
        seq = [paths] if isinstance(paths, str | Path) else list(paths)
        mcap = mcap_file_of(seq[0]) if len(seq) == 1 else None
        if mcap is None:
            raise
        try:
            rec = TruncatedMcapReader(mcap)
        except (BagError, OSError, ValueError, IndexError) as exc2:
            raise BagError(f"{exc}; recovery of the readable part failed too: {exc2}") from None
        if not rec.connections:
            raise BagError(f"{exc}; its readable part holds no complete chunk") from None
        warnings_out.append(f"bag {seq[0]}: cannot be opened normally ({exc}); reading its readable part")
        return stack, rec


def read_bag_signals(
    paths: str | Path | Sequence[str | Path],
    *,
    topics: Mapping[str, str] | None = None,
    bulk: bool = True,
    time_source: str = "header",
    progress: ProgressFn | None = None,
    chunk_messages: int = 10_000,
    clock_tolerance_s: float = 1.0,
    spill_imu: bool = False,
) -> Signals:
    """Read battery, IMU, command and odometry signals from one or more bags.

    Messages are decoded chunk by chunk (at most ``chunk_messages`` raw messages per signal are
    held at a time), so memory grows with the decoded numbers only. Times are put on one clock
    per bag (:mod:`pivot_nav.grounding.clock`); the choice is a note and ``sources["_clock"]``.
    A single MCAP bag cut off mid-chunk is read up to the last complete chunk, with a
    :class:`~pivot_nav.grounding.errors.GroundingWarning` and a note saying where it stopped.

    Args:
        paths: ROS 1 ``.bag`` files or ROS 2 bag directories (sqlite3 or mcap).
        topics: topic per signal (keys ``battery``, ``imu``, ``cmd``, ``odom``); a signal without
            a name uses the only topic of its message type, and is missing when there is none.
        bulk: decode fixed-layout messages in bulk (numpy) instead of one by one.
        time_source: ``header`` (header stamps, log time on topics without them, one clock per
            bag) or ``bag`` (log time everywhere).
        progress: called as ``progress(done, total)`` every few thousand messages.
        chunk_messages: raw messages of one signal decoded together.
        clock_tolerance_s: header and log clocks further apart than this are different clocks.
        spill_imu: keep the decoded IMU samples in an unlinked temporary file, chunk by chunk
            (:mod:`pivot_nav.grounding.spill`): memory then holds their times only.

    Raises:
        BagError: a named topic is missing or has another type, or several topics could hold a
            signal; the message lists the available topics.
    """
    import warnings

    from pivot_nav.grounding.clock import TopicTimes, resolve_clock
    from pivot_nav.grounding.errors import GroundingWarning

    topics = dict(topics or {})
    opened: list[str] = []
    stack, reader = open_readable(paths, opened)
    with stack:
        selected: dict[str, list[Any]] = {}
        for name in SIGNAL_MSGTYPES:
            conns = _select(reader, name, topics.get(name))
            if conns:
                selected[name] = conns
        by_id: dict[int, str] = {}
        conn_map: dict[int, Any] = {}
        for name, conns in selected.items():
            for c in conns:
                by_id[c.id] = name
                conn_map[c.id] = c
        total = sum(int(c.msgcount) for c in conn_map.values())
        raws: dict[str, list[bytes]] = {n: [] for n in selected}
        cids: dict[str, list[int]] = {n: [] for n in selected}
        times: dict[str, list[int]] = {n: [] for n in selected}
        chunks: dict[str, _Chunks] = {n: _Chunks() for n in selected}
        spill = SpillWriter(_IMU_COLUMNS) if spill_imu and "imu" in selected else None
        imu_valid = 0  # IMU messages with a valid orientation (spilled path)

        def flush(name: str) -> None:
            nonlocal imu_valid
            if not raws[name]:
                return
            cols, stamps, path = _decode_signal(
                reader, conn_map, np.asarray(cids[name], dtype=np.int64), raws[name], bulk=bulk
            )
            log = np.asarray(times[name], dtype=np.int64).astype(np.float64) * 1e-9
            if name == "imu" and spill is not None:
                values, valid = _imu_values(cols, len(log))
                spill.append(values)
                imu_valid += int(valid.sum())
                cols = {}
            chunks[name].add(cols, stamps, log, path)
            raws[name], cids[name], times[name] = [], [], []

        done = 0
        every = 20000
        if progress is not None:
            progress(0, total)
        for conn, t_ns, raw in reader.messages(connections=list(conn_map.values())):
            name = by_id[conn.id]
            raws[name].append(bytes(raw))
            cids[name].append(conn.id)
            times[name].append(t_ns)
            if len(raws[name]) >= chunk_messages:
                flush(name)
            done += 1
            if progress is not None and done % every == 0:
                progress(done, total)
        for name in selected:
            flush(name)
        if progress is not None:
            progress(done, total)
        sig = Signals()
        sig.notes.extend(opened)
        stopped = getattr(reader, "where_stopped", None)
        if stopped is not None:
            msg = stopped()
            sig.notes.append(msg)
            sig.sources["_truncated"] = {"where": msg, "byte": reader.stopped_at, "size": reader.size}
            warnings.warn(msg, GroundingWarning, stacklevel=2)
        available = [f"{t.topic} [{t.msgtype}]" for t in list_topics(reader)]
        joined = {n: chunks[n].joined() for n in selected}
        raw_times = {
            n: TopicTimes(joined[n][1], joined[n][2], selected[n][0].msgtype in _HAS_HEADER) for n in selected
        }
        t_of, clock = resolve_clock(raw_times, time_source=time_source, tolerance_s=clock_tolerance_s)
        sig.notes.append(clock.note())
        sig.sources["_clock"] = clock.to_dict()
        for name in selected:
            cols = joined[name][0]
            topic = selected[name][0].topic
            sig.sources[name] = {
                "topic": topic,
                "msgtype": selected[name][0].msgtype,
                "count": chunks[name].count,
                "decode": chunks[name].path,
                "found": "named" if name in topics else "auto",
            }
            if name not in topics:
                sig.notes.append(f"{name}: using {topic} (the only {selected[name][0].msgtype} topic)")
            if name == "imu" and spill is not None:
                series: Series = _spilled_imu(spill, t_of[name], imu_valid, sig.notes)
            else:
                series = _to_series(name, t_of[name], cols, sig.notes)
            setattr(sig, name, series)
        seq = [paths] if isinstance(paths, str | Path) else list(paths)
        sig.sources["_bag"] = {"paths": [str(p) for p in seq], "topics": available}
    return sig


_IMU_COLUMNS = ("ax", "ay", "az", "qx", "qy", "qz", "qw")
_MIN_VALID_ORIENTATION = 0.99
"""An IMU orientation is used when at least this share of its messages carries a valid one."""


def _imu_values(
    cols: dict[str, NDArray[np.float64]], n: int
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(n, 7) acceleration and unit quaternion of decoded IMU columns, and which quaternions are valid."""
    if n == 0 or "qx" not in cols:
        return np.full((n, len(_IMU_COLUMNS)), np.nan), np.zeros(n, dtype=bool)
    q = np.stack([cols["qx"], cols["qy"], cols["qz"], cols["qw"]], axis=1)
    norm = np.linalg.norm(q, axis=1)
    valid = (cols["qcov0"] != -1) & (np.abs(norm - 1.0) < 0.05)
    qn = q / np.where(norm > 0, norm, 1.0)[:, None]
    return np.column_stack([cols["ax"], cols["ay"], cols["az"], qn]), valid


def _orientation_used(n: int, n_valid: int, notes: list[str]) -> bool:
    if n and n_valid / n >= _MIN_VALID_ORIENTATION:
        return True
    if n:
        notes.append(
            f"imu: orientation unavailable in {100 * (1 - n_valid / n):.0f}% of messages "
            "(covariance[0] = -1 or not a unit quaternion): not used"
        )
    return False


def _spilled_imu(spill: SpillWriter, t: NDArray[np.float64], n_valid: int, notes: list[str]) -> Series:
    keep = len(_IMU_COLUMNS) if _orientation_used(len(t), n_valid, notes) else 3
    return spill.series(t, keep=keep)


def _to_series(
    name: str, t: NDArray[np.float64], cols: dict[str, NDArray[np.float64]], notes: list[str]
) -> Series:
    if name == "imu":
        values, valid = _imu_values(cols, len(t))
        keep = len(_IMU_COLUMNS) if _orientation_used(len(t), int(valid.sum()), notes) else 3
        return Series(t, values[:, :keep], _IMU_COLUMNS[:keep])
    if name == "odom":
        qx, qy, qz, qw = (cols[k] for k in ("oqx", "oqy", "oqz", "oqw"))
        yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return Series.from_columns(t, x=cols["x"], y=cols["y"], z=cols["z"], u_odo=cols["u_odo"], yaw=yaw)
    if name == "cmd":
        return Series.from_columns(t, u_cmd=cols["u_cmd"])
    return Series.from_columns(t, voltage=cols["voltage"], current=cols["current"])
