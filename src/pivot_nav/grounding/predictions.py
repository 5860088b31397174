"""Predicted scores per window: from a file, an array, or any assessor.

The interface is :class:`PredictionSource`: ``predict(windows) -> (K, 3)`` array of
(power, vibration, slip) scores in [0, 1], NaN where a window has no prediction. Three
implementations:

* :class:`FilePredictions`: a CSV or JSONL file with columns ``d`` (window centre, m of
  travelled distance), ``power``, ``vibration``, ``slip`` and optionally ``geometry`` (the
  geometry score of the window's region). Each row goes to the window whose centre is nearest,
  within half a window; rows landing on the same window are averaged.
* :class:`ArrayPredictions`: scores already aligned with the windows.
* :class:`AssessorPredictions`: adapts an assessor (an object with ``assess(query)`` returning
  an object with ``power``, ``vibration``, ``slip``, such as ``pivot_nav.semantic``'s
  assessors) with a function that builds the query of each window (e.g. from a scan taken
  before the robot reached it). A failed query leaves that window's row NaN.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from pivot_nav.errors import PivotError
from pivot_nav.grounding.errors import PredictionError
from pivot_nav.grounding.windows import Windows

__all__ = [
    "PREDICTION_COLUMNS",
    "ArrayPredictions",
    "AssessmentLike",
    "AssessorLike",
    "AssessorPredictions",
    "FilePredictions",
    "PredictionSource",
    "check_predictions",
]

PREDICTION_COLUMNS = ("d", "power", "vibration", "slip")


@runtime_checkable
class PredictionSource(Protocol):
    """Anything that predicts (power, vibration, slip) scores for windows."""

    name: str

    def predict(self, windows: Windows) -> NDArray[np.float64]:
        """(K, 3) scores in [0, 1] for the K windows; NaN where there is no prediction."""
        ...


class AssessmentLike(Protocol):
    """The part of an assessment the grounding uses."""

    @property
    def power(self) -> float: ...
    @property
    def vibration(self) -> float: ...
    @property
    def slip(self) -> float: ...


class AssessorLike(Protocol):
    """An assessor: ``assess(query) -> assessment`` (``pivot_nav.semantic.Assessor`` fits)."""

    name: str

    def assess(self, query: Any) -> AssessmentLike: ...


def check_predictions(values: Any, k: int, *, where: str = "predictions") -> NDArray[np.float64]:
    """Validate a (K, 3) score array: shape, and finite values within [0, 1] (NaN = missing).

    Raises:
        PredictionError: wrong shape or a score outside [0, 1].
    """
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (k, 3):
        raise PredictionError(f"{where}: expected shape ({k}, 3) (power, vibration, slip), got {a.shape}")
    bad = np.isfinite(a) & ((a < 0) | (a > 1))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise PredictionError(
            f"{where}: scores must lie in [0, 1]; row {i}, {('power', 'vibration', 'slip')[j]} = {a[i, j]:g}"
        )
    return np.where(np.isinf(a), np.nan, a)


@dataclass
class ArrayPredictions:
    """Scores already aligned with the windows, (K, 3)."""

    values: NDArray[np.float64]
    name: str = "array"

    def predict(self, windows: Windows) -> NDArray[np.float64]:
        """The stored scores (validated against the number of windows)."""
        return check_predictions(self.values, len(windows), where=self.name)


def _read_rows(path: Path) -> list[dict[str, Any]]:
    import csv

    if path.suffix.lower() in (".jsonl", ".ndjson"):
        rows = []
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise PredictionError(f"predictions {path}, line {n}: not JSON ({exc.msg})") from None
            if not isinstance(obj, dict):
                raise PredictionError(f"predictions {path}, line {n}: expected a JSON object")
            rows.append(obj)
        return rows
    if path.suffix.lower() == ".csv":
        with path.open(newline="", encoding="utf-8") as fh:
            return [dict(r) for r in csv.DictReader(fh)]
    raise PredictionError(f"predictions {path}: unsupported suffix {path.suffix!r}; accepted: .csv, .jsonl")


def _num(v: Any, path: Path, row: int, col: str) -> float:
    if v is None or (isinstance(v, str) and not v.strip()):
        return float("nan")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise PredictionError(
            f"predictions {path}, row {row}, column {col!r}: {v!r} is not a number"
        ) from None
    if not np.isfinite(f):
        raise PredictionError(
            f"predictions {path}, row {row}, column {col!r}: {v!r} is not a finite number "
            "(leave the cell empty for a window without a prediction)"
        )
    return f


@dataclass
class FilePredictions:
    """Predictions from a CSV/JSONL file with columns d, power, vibration, slip (+ geometry)."""

    path: Path
    d: NDArray[np.float64]
    scores: NDArray[np.float64]
    geometry_scores: NDArray[np.float64] | None = None
    name: str = "file"
    notes: list[str] = field(default_factory=list)
    bags: NDArray[np.object_] | None = None

    def for_bag(self, bag: str) -> FilePredictions:
        """The rows of one bag (the optional ``bag`` column names it; a file without it is one drive).

        Raises:
            PredictionError: the file has a ``bag`` column and no row for ``bag``.
        """
        if self.bags is None:
            return self
        keep = self.bags == bag
        if not keep.any():
            raise PredictionError(
                f"predictions file {self.path} has no row for bag {bag!r}; "
                f"bags in it: {sorted(set(self.bags))}"
            )
        geom = None if self.geometry_scores is None else self.geometry_scores[keep]
        return FilePredictions(self.path, self.d[keep], self.scores[keep], geom, name=self.name)

    @classmethod
    def load(cls, path: str | Path) -> FilePredictions:
        """Read and validate the file.

        Raises:
            PredictionError: missing file or columns, non-numbers, scores outside [0, 1].
        """
        p = Path(path)
        if not p.is_file():
            raise PredictionError(f"predictions file {p} does not exist")
        rows = _read_rows(p)
        if not rows:
            raise PredictionError(f"predictions file {p} holds no rows")
        cols = set().union(*(r.keys() for r in rows))
        missing = [c for c in PREDICTION_COLUMNS if c not in cols]
        if missing:
            raise PredictionError(
                f"predictions file {p} lacks column(s) {missing}; needs {list(PREDICTION_COLUMNS)} "
                f"(optional: geometry); found {sorted(cols)}"
            )
        d = np.array([_num(r.get("d"), p, k + 1, "d") for k, r in enumerate(rows)])
        if not np.isfinite(d).all():
            raise PredictionError(f"predictions file {p}: every row needs a finite d (window centre, m)")
        scores = np.array(
            [[_num(r.get(c), p, k + 1, c) for c in PREDICTION_COLUMNS[1:]] for k, r in enumerate(rows)]
        )
        out = np.isfinite(scores) & ((scores < 0) | (scores > 1))
        if out.any():
            i, j = np.argwhere(out)[0]
            raise PredictionError(
                f"predictions file {p}, row {i + 1}, column {PREDICTION_COLUMNS[1 + j]!r}: "
                f"{scores[i, j]:g} is outside [0, 1] (scores lie in [0, 1], 1 = hardest)"
            )
        scores = check_predictions(scores, len(rows), where=f"predictions file {p}")
        geom = None
        if "geometry" in cols:
            geom = np.array([_num(r.get("geometry"), p, k + 1, "geometry") for k, r in enumerate(rows)])
        bags = None
        if "bag" in cols:
            bags = np.array([str(r.get("bag") or "") for r in rows], dtype=object)
        return cls(p, d, scores, geom, name=f"file:{p.name}", bags=bags)

    def _assign(self, windows: Windows) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        if len(windows) == 0:
            return np.zeros(len(self.d), np.int64), np.zeros(len(self.d), bool)
        j = np.clip(np.searchsorted(windows.d, self.d), 1, len(windows) - 1) if len(windows) > 1 else None
        if j is None:
            near = np.zeros(len(self.d), dtype=np.int64)
        else:
            left, right = windows.d[j - 1], windows.d[j]
            near = np.where(np.abs(self.d - left) <= np.abs(self.d - right), j - 1, j).astype(np.int64)
        half = 0.5 * (windows.d_end - windows.d_start)
        ok = np.abs(self.d - windows.d[near]) <= half[near] + 1e-9
        return near, ok

    def _average(self, windows: Windows, values: NDArray[np.float64]) -> NDArray[np.float64]:
        near, ok = self._assign(windows)
        k = len(windows)
        v = values.reshape(len(self.d), -1)
        total = np.zeros((k, v.shape[1]))
        count = np.zeros((k, v.shape[1]))
        fin = np.isfinite(v) & ok[:, None]
        np.add.at(total, near[ok], np.where(fin, v, 0.0)[ok])
        np.add.at(count, near[ok], fin[ok].astype(float))
        out: NDArray[np.float64] = np.where(count > 0, total / np.where(count > 0, count, 1.0), np.nan)
        return out

    def predict(self, windows: Windows) -> NDArray[np.float64]:
        """Scores of the nearest rows, (K, 3); NaN for windows without a row within half a window."""
        near, ok = self._assign(windows)
        self.notes = []
        if (~ok).any():
            self.notes.append(
                f"{int((~ok).sum())} prediction row(s) have no evaluated window within half a window "
                "of their d and were not used"
            )
        dup = np.bincount(near[ok], minlength=max(len(windows), 1))
        if (dup > 1).any():
            self.notes.append(f"{int((dup > 1).sum())} window(s) received several prediction rows (averaged)")
        return self._average(windows, self.scores)

    def geometry(self, windows: Windows) -> NDArray[np.float64] | None:
        """The optional geometry column aligned like :meth:`predict`, or None."""
        if self.geometry_scores is None:
            return None
        return self._average(windows, self.geometry_scores)[:, 0]


@dataclass
class AssessorPredictions:
    """Adapt an assessor to :class:`PredictionSource`.

    ``make_query(windows, k)`` returns the query of window k (e.g. a
    ``pivot_nav.semantic.Query`` from the scan taken before the robot reached it), or None
    when there is none; ``assessor.assess(query)`` is called once per query.
    """

    assessor: AssessorLike
    make_query: Callable[[Windows, int], Any]
    name: str = "assessor"
    notes: list[str] = field(default_factory=list)

    def predict(self, windows: Windows) -> NDArray[np.float64]:
        """Assess every window with a query; failed or absent queries give NaN rows."""
        out = np.full((len(windows), 3), np.nan)
        self.notes = []
        for k in range(len(windows)):
            query = self.make_query(windows, k)
            if query is None:
                continue
            try:
                a = self.assessor.assess(query)
            except PivotError as exc:
                self.notes.append(f"window at d = {windows.d[k]:.2f} m: {type(exc).__name__}: {exc}")
                continue
            out[k] = (float(a.power), float(a.vibration), float(a.slip))
        return check_predictions(out, len(windows), where=f"assessor {getattr(self.assessor, 'name', '?')}")
