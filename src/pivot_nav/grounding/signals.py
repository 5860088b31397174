"""The robot's logged signals: battery, IMU, commanded velocity and odometry, as time series.

Every signal is a :class:`Series` (times in seconds, one column per quantity). ``Signals``
holds the four, any of which may be missing, plus where each came from. ``Signals.cleaned``
applies the input rules: NaN samples are dropped, small reorderings are sorted, duplicated
timestamps keep their first sample, and a backward time step longer than ``max_gap_s`` is a
clock jump (:class:`ClockJumpError`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.errors import ClockJumpError, SignalError
from pivot_nav.io.logs import LOG_COLUMNS, read_log

__all__ = ["SIGNAL_COLUMNS", "SIGNAL_NAMES", "Series", "Signals", "clean_index", "signals_from_logs"]

SIGNAL_NAMES = ("battery", "imu", "cmd", "odom")

SIGNAL_COLUMNS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "battery": (("voltage", "current"), ()),
    "imu": (("ax", "ay", "az"), ("qx", "qy", "qz", "qw")),
    "cmd": (("u_cmd",), ()),
    "odom": (("x", "y"), ("z", "u_odo", "yaw")),
}
"""(required, optional) columns of each signal; the same names as the CSV/Parquet logs."""


@dataclass(frozen=True)
class Series:
    """One signal: ``t`` (N,) seconds and ``values`` (N, C) with ``columns`` naming the C columns."""

    t: NDArray[np.float64]
    values: NDArray[np.float64]
    columns: tuple[str, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        v = np.asarray(self.values, dtype=np.float64).reshape(len(t), -1)
        if v.shape[1] != len(self.columns):
            raise SignalError(f"series has {v.shape[1]} value columns but {len(self.columns)} names")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "values", v)

    @classmethod
    def from_columns(cls, t: Any, **cols: Any) -> Series:
        """Build from ``t`` and named 1-D columns."""
        names = tuple(cols)
        values = np.stack([np.asarray(cols[n], dtype=np.float64).reshape(-1) for n in names], axis=1)
        return cls(np.asarray(t, dtype=np.float64), values, names)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def has(self, name: str) -> bool:
        """True when the series has column ``name``."""
        return name in self.columns

    def col(self, name: str) -> NDArray[np.float64]:
        """Column ``name`` (view)."""
        try:
            return self.values[:, self.columns.index(name)]
        except ValueError:
            raise SignalError(f"series has no column {name!r}; columns: {list(self.columns)}") from None

    def cols(self, *names: str) -> NDArray[np.float64]:
        """Columns ``names`` as an (N, len(names)) array."""
        return np.stack([self.col(n) for n in names], axis=1)

    def drop(self, *names: str) -> Series:
        """A copy without columns ``names``."""
        keep = [k for k, c in enumerate(self.columns) if c not in names]
        return Series(self.t, self.values[:, keep], tuple(self.columns[k] for k in keep))

    @property
    def span(self) -> tuple[float, float]:
        """(first, last) time (s)."""
        return (float(self.t[0]), float(self.t[-1])) if len(self) else (np.nan, np.nan)

    @property
    def rate_hz(self) -> float:
        """Median sample rate (Hz); NaN with fewer than two samples."""
        if len(self) < 2:
            return float("nan")
        dt = np.diff(self.t)
        dt = dt[dt > 0]
        return float(1.0 / np.median(dt)) if dt.size else float("nan")

    def cleaned(self, name: str, max_gap_s: float) -> tuple[Series, list[str]]:
        """Drop NaN rows, sort small reorderings, drop duplicated stamps; returns (series, notes).

        Optional columns that are NaN throughout are removed first (e.g. an empty quaternion).

        Raises:
            ClockJumpError: time runs backwards by more than ``max_gap_s``.
            SignalError: nothing is left.
        """
        s = self
        _, optional = SIGNAL_COLUMNS.get(name, ((), ()))
        empty = [c for c in s.columns if c in optional and not np.isfinite(s.col(c)).any()]
        if empty:
            s = s.drop(*empty)
        finite = np.isfinite(s.t) & np.isfinite(s.values).all(axis=1)
        keep, notes = clean_index(name, s.t, finite, max_gap_s)
        if keep is not None:
            s = Series(s.t[keep], s.values[keep], s.columns)
        return s, notes

    def rows(self, i0: int, i1: int) -> Series:
        """Rows ``[i0, i1)`` (views); a spilled series reads them from its file."""
        return Series(self.t[i0:i1], self.values[i0:i1], self.columns)


def clean_index(
    name: str, t: NDArray[np.float64], finite: NDArray[np.bool_], max_gap_s: float
) -> tuple[NDArray[np.intp] | None, list[str]]:
    """The rows of a signal that survive the input rules, in time order (None: all, as they are).

    ``finite`` flags the rows whose time and values are finite. Rows that are not are dropped,
    small reorderings sorted, duplicated stamps keep their first row; returns (rows, notes).

    Raises:
        ClockJumpError: time runs backwards by more than ``max_gap_s``.
        SignalError: nothing is left.
    """
    notes: list[str] = []
    idx: NDArray[np.intp] | None = None
    n_bad = int((~finite).sum())
    if n_bad:
        notes.append(f"{name}: dropped {n_bad} sample(s) with NaN or infinite values")
        idx = np.flatnonzero(finite)
    tt = t if idx is None else t[idx]
    if len(tt) == 0:
        raise SignalError(f"{name}: no finite samples")
    dt = np.diff(tt)
    back = np.flatnonzero(dt < -max_gap_s)
    if back.size:
        k = int(back[0])
        raise ClockJumpError(
            f"{name}: time jumps back by {-dt[k]:.3f} s at sample {k + 1} "
            f"(t = {tt[k]:.3f} s -> {tt[k + 1]:.3f} s), more than max_gap_s = {max_gap_s} s; "
            "split the log at the jump or fix the clock"
        )
    n_unsorted = int((dt < 0).sum())
    if n_unsorted:
        order = np.argsort(tt, kind="stable")
        idx = order if idx is None else idx[order]
        tt = tt[order]
        notes.append(f"{name}: sorted {n_unsorted} out-of-order timestamp(s)")
    dup = np.concatenate([[False], np.diff(tt) == 0])
    n_dup = int(dup.sum())
    if n_dup:
        idx = np.flatnonzero(~dup) if idx is None else idx[~dup]
        notes.append(f"{name}: dropped {n_dup} sample(s) with a duplicated timestamp (kept the first)")
    return idx, notes


@dataclass
class Signals:
    """The four signals of a drive (any may be None) and where each came from.

    Attributes:
        battery: columns voltage (V), current (A).
        imu: columns ax, ay, az (m/s^2, IMU frame) and optionally qx, qy, qz, qw (orientation).
        cmd: column u_cmd (m/s), commanded longitudinal velocity.
        odom: columns x, y (m), optionally z and u_odo (m/s, longitudinal velocity).
        sources: per signal, facts about its origin (file or topic, message type, count,
            decoding path).
        notes: what cleaning or decoding changed, in words.
    """

    battery: Series | None = None
    imu: Series | None = None
    cmd: Series | None = None
    odom: Series | None = None
    sources: dict[str, dict[str, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def get(self, name: str) -> Series | None:
        """The series of signal ``name`` (battery, imu, cmd, odom)."""
        if name not in SIGNAL_NAMES:
            raise SignalError(f"unknown signal {name!r}; accepted: {', '.join(SIGNAL_NAMES)}")
        s: Series | None = getattr(self, name)
        return s

    @property
    def missing(self) -> list[str]:
        """Names of the signals that are absent or empty."""
        return [n for n in SIGNAL_NAMES if (s := self.get(n)) is None or len(s) == 0]

    def cleaned(self, max_gap_s: float) -> Signals:
        """All signals cleaned (see :meth:`Series.cleaned`); notes accumulate."""
        out = replace(self, sources={k: dict(v) for k, v in self.sources.items()}, notes=list(self.notes))
        for name in SIGNAL_NAMES:
            s = self.get(name)
            if s is None or len(s) == 0:
                setattr(out, name, None)
                continue
            cs, notes = s.cleaned(name, max_gap_s)
            setattr(out, name, cs)
            out.notes.extend(notes)
        return out


def signals_from_logs(paths: Sequence[str | Path]) -> Signals:
    """Signals from CSV/Parquet logs (columns documented in :mod:`pivot_nav.io.logs`).

    A file may hold one or several signals; a signal found in several files is concatenated.

    Raises:
        SignalError: no file holds any signal's required columns.
    """
    parts: dict[str, list[Series]] = {n: [] for n in SIGNAL_NAMES}
    sources: dict[str, dict[str, Any]] = {}
    for path in paths:
        cols = read_log(path)
        found = False
        for name in SIGNAL_NAMES:
            required, optional = SIGNAL_COLUMNS[name]
            assert required == LOG_COLUMNS[name]
            if not all(c in cols for c in required):
                continue
            names = [*required, *(c for c in optional if c in cols)]
            block = np.stack([cols[c] for c in names], axis=1)
            # In a wide file, rows that hold none of this signal's values belong to another signal.
            keep = np.isfinite(block[:, : len(required)]).any(axis=1)
            parts[name].append(Series(cols["t"][keep], block[keep], tuple(names)))
            src = sources.setdefault(name, {"files": [], "count": 0, "decode": "log"})
            src["files"].append(str(path))
            src["count"] += int(keep.sum())
            found = True
        if not found:
            accepted = "; ".join(f"{n}: {', '.join(c)}" for n, c in LOG_COLUMNS.items())
            raise SignalError(
                f"log file {path} holds no signal; columns {sorted(cols)}; accepted: {accepted}"
            )
    sig = Signals(sources=sources)
    for name, ss in parts.items():
        if not ss:
            continue
        common = [c for c in ss[0].columns if all(c in s.columns for s in ss)]
        t = np.concatenate([s.t for s in ss])
        v = np.concatenate([s.cols(*common) for s in ss])
        setattr(sig, name, Series(t, v, tuple(common)))
    return sig
