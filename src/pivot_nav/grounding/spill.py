"""High-rate signals kept on disk while a bag is grounded: memory follows a block, not the drive.

A one-hour bag at 200 Hz holds 720 000 IMU samples (seven columns: 40 MB as float64, several
times that while they are joined and converted); an eight-hour bag would not fit the memory a
field laptop gives a background job. :class:`SpillWriter` takes the decoded samples chunk by
chunk as the reader produces them and appends them to an unlinked temporary file, keeping in
memory only their times and a per-value finite flag. :class:`SpilledSeries` is a
:class:`~pivot_nav.grounding.signals.Series` over that file: :meth:`SpilledSeries.rows` reads
a block of rows (what the vibration metric does, block by block), ``values`` is a read-only
memory map for any other consumer, and :meth:`SpilledSeries.cleaned` applies the input rules on
the times and flags, rewriting the file block by block only when samples must be dropped or
reordered. The file is unlinked when created, so nothing is left behind, even after a crash.
"""

from __future__ import annotations

import os
import tempfile
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.grounding.signals import SIGNAL_COLUMNS, Series, clean_index

__all__ = ["SpillWriter", "SpilledSeries"]

_BLOCK_ROWS = 1 << 18
"""Rows copied at a time when a spilled series is rewritten (2 MB per column)."""


class SpillWriter:
    """Appends (n, C) float64 blocks to an unlinked temporary file (``dir``: where; None: TMPDIR)."""

    def __init__(self, columns: tuple[str, ...], dir: str | None = None) -> None:
        self.columns = columns
        # Lives as long as the series over it (closed when that is collected), hence no `with`.
        self.file: IO[bytes] = tempfile.TemporaryFile(dir=dir)  # noqa: SIM115
        self.rows = 0
        self._finite: list[NDArray[np.bool_]] = []

    def append(self, values: NDArray[np.float64]) -> None:
        """Write ``values`` (n, C) after the rows already written."""
        v = np.ascontiguousarray(values, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != len(self.columns):
            raise ValueError(f"expected (n, {len(self.columns)}) values, got {v.shape}")
        self.file.write(v.tobytes())
        self._finite.append(np.isfinite(v))
        self.rows += v.shape[0]

    def series(self, t: NDArray[np.float64], keep: int | None = None) -> SpilledSeries:
        """The written rows as a series with times ``t`` (one per row) and the first ``keep`` columns."""
        if len(t) != self.rows:
            raise ValueError(f"{len(t)} times for {self.rows} spilled rows")
        self.file.flush()
        finite = np.concatenate(self._finite) if self._finite else np.zeros((0, len(self.columns)), bool)
        self._finite = []
        return SpilledSeries.over(self.file, t, self.columns, finite, keep=keep)


class SpilledSeries(Series):
    """A :class:`Series` whose values live in an unlinked temporary file (see the module docstring)."""

    _file: IO[bytes]
    _file_columns: tuple[str, ...]
    _finite: NDArray[np.bool_]

    @classmethod
    def over(
        cls,
        file: IO[bytes],
        t: NDArray[np.float64],
        file_columns: tuple[str, ...],
        finite: NDArray[np.bool_],
        *,
        keep: int | None = None,
    ) -> SpilledSeries:
        """A series over ``file`` of len(t) rows of ``file_columns``, using the first ``keep`` of them."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        n, c = len(t), len(file_columns)
        k = c if keep is None else int(keep)
        if n == 0:
            values: NDArray[np.float64] = np.zeros((0, k))
        else:
            values = np.memmap(file, dtype=np.float64, mode="r", shape=(n, c))[:, :k]
        out = cls(t, values, file_columns[:k])
        object.__setattr__(out, "_file", file)
        object.__setattr__(out, "_file_columns", file_columns)
        object.__setattr__(out, "_finite", finite)
        return out

    def __reduce__(self) -> tuple[Any, ...]:
        # A worker process cannot share the unlinked file: send the values themselves.
        return (Series, (self.t, np.array(self.values), self.columns))

    def rows(self, i0: int, i1: int) -> Series:
        """Rows ``[i0, i1)`` read from the file into memory (a plain :class:`Series`)."""
        n, c, k = len(self), len(self._file_columns), len(self.columns)
        i0, i1 = max(0, int(i0)), min(n, int(i1))
        if i1 <= i0:
            return Series(self.t[:0], np.zeros((0, k)), self.columns)
        raw = os.pread(self._file.fileno(), (i1 - i0) * c * 8, i0 * c * 8)
        v = np.frombuffer(raw, dtype=np.float64).reshape(i1 - i0, c)[:, :k]
        return Series(self.t[i0:i1], v, self.columns)

    def drop(self, *names: str) -> Series:
        """Without columns ``names``: still spilled when they end the row, else copied to memory."""
        keep = [c for c in self.columns if c not in names]
        if tuple(keep) == self.columns[: len(keep)]:
            return SpilledSeries.over(self._file, self.t, self._file_columns, self._finite, keep=len(keep))
        return Series(self.t, np.array(self.values), self.columns).drop(*names)

    def cleaned(self, name: str, max_gap_s: float) -> tuple[Series, list[str]]:
        """:meth:`Series.cleaned` from the times and finite flags: the file is read only to drop or sort."""
        k = len(self.columns)
        finite_cols = self._finite[:, :k]
        _, optional = SIGNAL_COLUMNS.get(name, ((), ()))
        empty = [c for j, c in enumerate(self.columns) if c in optional and not finite_cols[:, j].any()]
        s: SpilledSeries = self
        if empty:
            dropped = self.drop(*empty)
            if not isinstance(dropped, SpilledSeries):
                return dropped.cleaned(name, max_gap_s)
            s = dropped
            finite_cols = s._finite[:, : len(s.columns)]
        finite = np.isfinite(s.t) & finite_cols.all(axis=1)
        keep, notes = clean_index(name, s.t, finite, max_gap_s)
        if keep is None:
            return s, notes
        return s._gathered(keep), notes

    def _gathered(self, idx: NDArray[np.intp]) -> SpilledSeries:
        """A new spilled series of rows ``idx`` (in that order), copied block by block."""
        writer = SpillWriter(self.columns)
        for b0 in range(0, len(idx), _BLOCK_ROWS):
            part = idx[b0 : b0 + _BLOCK_ROWS]
            lo, hi = int(part.min()), int(part.max()) + 1
            block = self.rows(lo, hi)
            writer.append(block.values[part - lo])
        return writer.series(self.t[idx])
