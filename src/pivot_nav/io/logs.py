"""Signal logs as CSV or Parquet tables: a column name per quantity, one row per sample.

Column names (SI units; a file may hold any subset, one or several signals):

========== ===================================================== =====================
column     meaning                                                signal
========== ===================================================== =====================
``t``      time (s); or ``t_ns`` (int, nanoseconds)               every row
``voltage`` battery voltage (V)                                   battery
``current`` battery current (A)                                   battery
``ax ay az`` linear acceleration in the IMU frame (m/s^2)         imu
``qx qy qz qw`` IMU orientation quaternion (optional)              imu
``u_cmd``  commanded longitudinal velocity (m/s)                  cmd
``x y``    odometry position (m); ``z`` optional                  odom
``u_odo``  odometry longitudinal velocity (m/s, optional)         odom
========== ===================================================== =====================

Empty cells read as NaN. Parquet needs ``pyarrow`` (extra ``parquet``).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.errors import PivotError

__all__ = ["LOG_COLUMNS", "LOG_SUFFIXES", "LogError", "is_log", "read_log", "write_log"]

LOG_SUFFIXES = (".csv", ".parquet", ".pq")

LOG_COLUMNS: dict[str, tuple[str, ...]] = {
    "battery": ("voltage", "current"),
    "imu": ("ax", "ay", "az"),
    "cmd": ("u_cmd",),
    "odom": ("x", "y"),
}
"""Required columns of each signal (``t`` or ``t_ns`` is required in every file)."""


class LogError(PivotError, ValueError):
    """A CSV/Parquet log cannot be read or lacks the columns a signal needs."""


def is_log(path: str | Path) -> bool:
    """True when ``path`` has a CSV or Parquet suffix."""
    return Path(path).suffix.lower() in LOG_SUFFIXES


def read_log(path: str | Path) -> dict[str, NDArray[np.float64]]:
    """Read a CSV or Parquet log into float64 columns; ``t_ns`` becomes ``t`` in seconds.

    Raises:
        LogError: the file is missing, unreadable, has no time column or non-numeric cells.
    """
    p = Path(path)
    if not p.is_file():
        raise LogError(f"log file {p} does not exist")
    suffix = p.suffix.lower()
    if suffix == ".csv":
        cols = _read_csv(p)
    elif suffix in (".parquet", ".pq"):
        cols = _read_parquet(p)
    else:
        raise LogError(f"log file {p}: unsupported suffix {suffix!r}; accepted: {', '.join(LOG_SUFFIXES)}")
    if "t" not in cols:
        if "t_ns" not in cols:
            raise LogError(f"log file {p} has no time column 't' (s) or 't_ns' (ns); columns: {sorted(cols)}")
        cols["t"] = cols.pop("t_ns") * 1e-9
    return cols


def _read_csv(p: Path) -> dict[str, NDArray[np.float64]]:
    with p.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise LogError(f"log file {p} is empty") from None
        rows = list(reader)
    if len(set(header)) != len(header):
        raise LogError(f"log file {p} repeats a column name: {header}")
    out: dict[str, NDArray[np.float64]] = {}
    for k, name in enumerate(header):
        vals = np.empty(len(rows), dtype=np.float64)
        for r, row in enumerate(rows):
            cell = row[k].strip() if k < len(row) else ""
            try:
                vals[r] = float(cell) if cell else np.nan
            except ValueError:
                raise LogError(
                    f"log file {p}, row {r + 2}, column {name!r}: {cell!r} is not a number"
                ) from None
        out[name] = vals
    return out


def _read_parquet(p: Path) -> dict[str, NDArray[np.float64]]:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise LogError("reading Parquet logs needs pyarrow: pip install 'pivot-nav[parquet]'") from None
    try:
        table = pq.read_table(p)
    except Exception as exc:
        raise LogError(f"cannot read Parquet log {p}: {exc}") from None
    out: dict[str, NDArray[np.float64]] = {}
    for name in table.column_names:
        col = table.column(name).to_numpy(zero_copy_only=False)
        try:
            out[name] = np.asarray(col, dtype=np.float64)
        except (TypeError, ValueError):
            raise LogError(f"Parquet log {p}: column {name!r} is not numeric") from None
    return out


def write_log(path: str | Path, columns: Mapping[str, Any]) -> Path:
    """Write equal-length columns to CSV or Parquet (by suffix); NaN becomes an empty CSV cell."""
    p = Path(path)
    arrays = {k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in columns.items()}
    lengths = {len(a) for a in arrays.values()}
    if len(lengths) > 1:
        raise LogError(f"columns for {p} differ in length: { {k: len(a) for k, a in arrays.items()} }")
    p.parent.mkdir(parents=True, exist_ok=True)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        names = list(arrays)
        with p.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            stacked = np.stack([arrays[n] for n in names], axis=1) if names else np.zeros((0, 0))
            for row in stacked:
                w.writerow(["" if not np.isfinite(v) else repr(float(v)) for v in row])
    elif suffix in (".parquet", ".pq"):
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise LogError("writing Parquet logs needs pyarrow: pip install 'pivot-nav[parquet]'") from None
        pq.write_table(pa.table(arrays), p)
    else:
        raise LogError(f"log file {p}: unsupported suffix {suffix!r}; accepted: {', '.join(LOG_SUFFIXES)}")
    return p
