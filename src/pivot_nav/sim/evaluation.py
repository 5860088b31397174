"""Closed-loop metrics as the paper defines them (section IV-C, table of online performance).

Per trial and per route segment:

- autonomy ``alpha = 100 d_auto / d_route`` where ``d_auto`` is the route distance completed
  under autonomous control and ``d_route`` the segment's length along the taught path;
- human interventions: each continuous operator takeover is one, a true positive (TP) when the
  terrain really was non-traversable, a false positive (FP) otherwise; it counts in the segment
  where the takeover began;
- collisions: a safety failure, counted in their own column and never as an intervention (a
  takeover after a collision is neither TP nor FP; its manual distance still counts against
  autonomy);
- MDBI ``= d_auto / N_int`` (None, printed "-", when there was no intervention);
- traversal time.

Over repeated trials the table reports mean and standard deviation of autonomy and time and
the interventions per trial; MDBI is the mean autonomous distance over the mean number of
interventions per trial (equal to the per-trial value when every trial has the same count),
which is how the paper's table reads: ``1277 m x 0.970 / 3 = 412.9 m``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.errors import PivotError
from pivot_nav.sim.kinds import Method, Segment

__all__ = [
    "COMPLETE",
    "HANDBACK_HEADER",
    "SEGMENT_LABELS",
    "EvaluationError",
    "InterventionRecord",
    "MethodSummary",
    "SegmentMetrics",
    "Track",
    "TrialMetrics",
    "format_handback_table",
    "format_table_markdown",
    "format_table_rich",
    "mdbi",
    "results_document",
    "stopper_answers",
    "summarize",
    "trial_metrics",
]

#: Upload volume of one query (five PNG views and the prompt; ``bench_semantic`` measures
#: 1.03 MB for a 131k-point scan), for the report's upload figure: simulated queries render
#: no images.
UPLOAD_MB_PER_QUERY = 1.03
COMPLETE = "complete"
SEGMENT_LABELS: dict[str, str] = {
    Segment.BUILDING: "Building Segment",
    Segment.GRASS: "Grass Segment",
    Segment.WOODS: "Woods Segment",
    Segment.PARKING_LOT: "Parking Lot Segment",
    COMPLETE: "Complete Route",
}
METHOD_LABELS: dict[str, str] = {Method.GEOMETRY: "Geometry", Method.PIVOT: "PIVOT"}


class EvaluationError(PivotError, ValueError):
    """Inputs to the metrics are inconsistent (shapes, unknown segments, empty trials)."""


def mdbi(d_auto_m: float, n_interventions: float) -> float | None:
    """Mean distance between interventions ``d_auto / N_int`` (m); None without interventions."""
    if n_interventions <= 0:
        return None
    return float(d_auto_m) / float(n_interventions)


@dataclass(frozen=True)
class InterventionRecord:
    """One continuous operator takeover.

    Attributes:
        start_m, end_m: route progress (m along the taught path) where it began and ended.
        x, y: odom position where the robot asked for help.
        true_positive: the blocked terrain really was non-traversable.
        t_s: simulation time at the request (s).
        manual_m: distance the operator drove (m).
        reason: why the navigator asked (e.g. "no-path", "assessor-failed", "no-go").
        collision: the takeover followed a collision: a safety failure, counted in the
            ``collisions`` column and never as an intervention (TP or FP).
    """

    start_m: float
    end_m: float
    x: float
    y: float
    true_positive: bool
    t_s: float = 0.0
    manual_m: float = 0.0
    reason: str = ""
    collision: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (the fields, in order)."""
        return asdict(self)


@dataclass
class Track:
    """What a trial recorded over time, enough to compute every metric.

    Attributes:
        t_s: (N,) sample times (s), non-decreasing.
        p_m: (N,) route progress (m along the taught path) at each sample.
        manual: (N,) True when the step from sample k to k+1 was driven by the operator
            (the last entry is ignored).
        xy: optional (N, 2) odom positions, for maps.
        held: optional (N,) True when the step from sample k was spent holding for a VLM answer.
        caution: optional (N,) True when that step was driven at caution speed.
    """

    t_s: NDArray[np.float64]
    p_m: NDArray[np.float64]
    manual: NDArray[np.bool_]
    xy: NDArray[np.float64] | None = None
    held: NDArray[np.bool_] | None = None
    caution: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        self.t_s = np.asarray(self.t_s, dtype=np.float64).reshape(-1)
        self.p_m = np.asarray(self.p_m, dtype=np.float64).reshape(-1)
        self.manual = np.asarray(self.manual, dtype=bool).reshape(-1)
        n = self.t_s.shape[0]
        if self.p_m.shape[0] != n or self.manual.shape[0] != n:
            raise EvaluationError(
                f"track arrays differ in length: t_s {n}, p_m {self.p_m.shape[0]}, "
                f"manual {self.manual.shape[0]}"
            )
        if n and np.any(np.diff(self.t_s) < 0):
            raise EvaluationError("track times t_s must be non-decreasing")
        for name in ("held", "caution"):
            flags = getattr(self, name)
            flags = np.zeros(n, dtype=bool) if flags is None else np.asarray(flags, dtype=bool).reshape(-1)
            if flags.shape[0] != n:
                raise EvaluationError(f"track {name} has {flags.shape[0]} entries for {n} samples")
            setattr(self, name, flags)
        if self.xy is not None:
            self.xy = np.asarray(self.xy, dtype=np.float64).reshape(-1, 2)
            if self.xy.shape[0] != n:
                raise EvaluationError(f"track xy has {self.xy.shape[0]} rows for {n} samples")


@dataclass
class SegmentMetrics:
    """Metrics of one trial over one route segment (or the complete route)."""

    name: str
    distance_m: float
    d_auto_m: float
    interventions: int
    tp: int
    fp: int
    time_s: float
    collisions: int = 0
    vlm_wait_s: float = 0.0
    caution_s: float = 0.0
    vlm_queries: int = 0
    hidden_stopper_queries: int = 0
    vlm_propagated: int = 0
    vlm_reused: int = 0

    @property
    def queries_per_100m(self) -> float:
        """Queries asked per 100 m of the segment."""
        return 100.0 * self.vlm_queries / self.distance_m if self.distance_m > 0 else 0.0

    @property
    def autonomy(self) -> float:
        """Autonomy rate ``100 d_auto / d_route`` (%)."""
        if self.distance_m <= 0:
            return 100.0
        return 100.0 * self.d_auto_m / self.distance_m

    @property
    def mdbi_m(self) -> float | None:
        """``d_auto / N_int`` (m), None without interventions."""
        return mdbi(self.d_auto_m, self.interventions)

    @property
    def time_min(self) -> float:
        """Traversal time (min)."""
        return self.time_s / 60.0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (with derived autonomy, MDBI and minutes)."""
        return {
            "distance_m": self.distance_m,
            "d_auto_m": self.d_auto_m,
            "autonomy": self.autonomy,
            "interventions": self.interventions,
            "tp": self.tp,
            "fp": self.fp,
            "mdbi_m": self.mdbi_m,
            "time_min": self.time_min,
            "collisions": self.collisions,
            "vlm_wait_s": self.vlm_wait_s,
            "caution_s": self.caution_s,
            "vlm_queries": self.vlm_queries,
            "hidden_stopper_queries": self.hidden_stopper_queries,
            "vlm_propagated": self.vlm_propagated,
            "vlm_reused": self.vlm_reused,
            "queries_per_100m": self.queries_per_100m,
            "upload_mb": self.vlm_queries * UPLOAD_MB_PER_QUERY,
        }


@dataclass
class TrialMetrics:
    """Metrics of one trial: one entry per segment plus ``"complete"``."""

    method: str
    seed: int
    segments: dict[str, SegmentMetrics] = field(default_factory=dict)
    vlm_queries: int = 0
    hidden_stopper_queries: int = 0
    vlm_propagated: int = 0
    vlm_reused: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (the fields in order, ``segments`` last)."""
        out = {k: v for k, v in vars(self).items() if k != "segments"}
        return {**out, "segments": {k: v.to_dict() for k, v in self.segments.items()}}


def _overlap(a0: NDArray[np.float64], a1: NDArray[np.float64], s0: float, s1: float) -> NDArray[np.float64]:
    return np.asarray(np.clip(np.minimum(a1, s1) - np.maximum(a0, s0), 0.0, None), dtype=np.float64)


def _within(p: float, s0: float, s1: float, last: bool) -> bool:
    """Route position ``p`` lies in [s0, s1) (in [s0, s1] on the route's last segment)."""
    return s0 <= p and (p <= s1 if last else p < s1)


def trial_metrics(
    track: Track,
    segments: Sequence[tuple[str, float, float]],
    interventions: Sequence[InterventionRecord],
    *,
    method: str,
    seed: int,
    collisions: Sequence[float] = (),
    vlm_queries: int = 0,
    query_p_m: Sequence[float] = (),
    hidden_p_m: Sequence[float] = (),
    propagated_p_m: Sequence[float] = (),
    reused_p_m: Sequence[float] = (),
) -> TrialMetrics:
    """Per-segment and complete-route metrics of one trial.

    Route distance is counted once: the progress along the taught path is its running maximum,
    and each new stretch goes to the autonomous or manual account of the step that covered it.
    A stretch never reached (trial ended early) is neither. Time goes to the segment the robot
    was in at the start of each step; an intervention and a collision count in the segment of
    their route position.

    Args:
        track: the trial's samples.
        segments: ``(name, start_m, end_m)`` along the taught path, in route order.
        interventions: the operator takeovers.
        method: "geometry" or "pivot".
        seed: the trial's seed.
        collisions: route positions (m) of collisions.
        vlm_queries: number of assessor queries in the trial.
        query_p_m: route position (m) of the robot at each query, to count them per segment.
        hidden_p_m: the same for each query about a region holding a stopper with no LiDAR
            return on it (``hidden_stopper_queries``; the simulator's evaluation knows this).
        propagated_p_m, reused_p_m: the same for each answer inherited by propagation and each
            answer reused from the descriptor cache (no query asked).

    Raises:
        EvaluationError: no segment, or a segment with end before start.
    """
    if not segments:
        raise EvaluationError("trial_metrics needs at least one segment (name, start_m, end_m)")
    for name, s0, s1 in segments:
        if s1 < s0:
            raise EvaluationError(f"segment {name!r} ends ({s1} m) before it starts ({s0} m)")
    progress = np.maximum.accumulate(track.p_m) if track.p_m.size else track.p_m
    a0, a1 = progress[:-1], progress[1:]
    step_manual = track.manual[:-1]
    dt = np.diff(track.t_s)
    assert track.held is not None and track.caution is not None
    held, caution = track.held[:-1], track.caution[:-1]
    out = TrialMetrics(
        method=method,
        seed=seed,
        vlm_queries=int(vlm_queries),
        hidden_stopper_queries=len(hidden_p_m),
        vlm_propagated=len(propagated_p_m),
        vlm_reused=len(reused_p_m),
    )
    route0, route1 = float(segments[0][1]), float(segments[-1][2])
    bounds = [(str(n), float(s0), float(s1)) for n, s0, s1 in segments]
    bounds.append((COMPLETE, route0, route1))
    for name, s0, s1 in bounds:
        last = name == COMPLETE or s1 >= route1
        auto = float(_overlap(a0[~step_manual], a1[~step_manual], s0, s1).sum())
        in_seg = (a0 >= s0) & ((a0 <= s1) if last else (a0 < s1))
        # A step that moves along the route counts in each segment for the share of its way
        # there (a takeover recorded as a few long steps spans segments); a step in place
        # counts where it starts.
        moved = a1 > a0
        share = np.where(moved, _overlap(a0, a1, s0, s1) / np.where(moved, a1 - a0, 1.0), in_seg)
        ivs = [iv for iv in interventions if not iv.collision and _within(iv.start_m, s0, s1, last)]
        tp = sum(1 for iv in ivs if iv.true_positive)
        out.segments[name] = SegmentMetrics(
            name=name,
            distance_m=s1 - s0,
            d_auto_m=min(auto, s1 - s0),
            interventions=len(ivs),
            tp=tp,
            fp=len(ivs) - tp,
            time_s=float((dt * share).sum()),
            collisions=sum(_within(q, s0, s1, last) for q in collisions),
            vlm_wait_s=float(dt[in_seg & held].sum()),
            caution_s=float((dt * share * caution).sum()),
            vlm_queries=sum(_within(q, s0, s1, last) for q in query_p_m),
            hidden_stopper_queries=sum(_within(q, s0, s1, last) for q in hidden_p_m),
            vlm_propagated=sum(_within(q, s0, s1, last) for q in propagated_p_m),
            vlm_reused=sum(_within(q, s0, s1, last) for q in reused_p_m),
        )
    return out


@dataclass(frozen=True)
class MethodSummary:
    """One method over repeated trials on one segment (one row of the paper's table).

    ``interventions``, ``tp``, ``fp`` and ``collisions`` are per trial (means over trials);
    ``mdbi_m`` = mean autonomous distance / mean interventions per trial, None without any.
    """

    autonomy_mean: float
    autonomy_std: float
    interventions: float
    tp: float
    fp: float
    mdbi_m: float | None
    time_min_mean: float
    time_min_std: float
    collisions: float
    trials: int
    vlm_wait_s: float = 0.0
    caution_s: float = 0.0
    vlm_queries: float = 0.0
    hidden_stopper_queries: float = 0.0
    vlm_propagated: float = 0.0
    vlm_reused: float = 0.0
    queries_per_100m: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The method object of ``results.json``: the fields in order but ``trials`` (counts as
        ints where whole), then ``upload_mb``."""
        out = {k: _intish(v) if k in _COUNTS else v for k, v in vars(self).items() if k != "trials"}
        return {**out, "upload_mb": self.vlm_queries * UPLOAD_MB_PER_QUERY}


_COUNTS = (
    "interventions",
    "tp",
    "fp",
    "collisions",
    "vlm_queries",
    "hidden_stopper_queries",
    "vlm_propagated",
    "vlm_reused",
)
"""Per-trial counts: :class:`MethodSummary` holds their means (written as ints where whole)."""
_MEANS = (*_COUNTS, "vlm_wait_s", "caution_s", "queries_per_100m")
"""The :class:`MethodSummary` fields that are means over trials of the attribute of that name."""


def _intish(v: float) -> int | float:
    return round(v) if abs(v - round(v)) < 1e-9 else float(v)


def _std(values: NDArray[np.float64]) -> float:
    # Sample standard deviation over repeated trials; a single trial has none.
    return float(np.std(values, ddof=1)) if values.size > 1 else 0.0


def summarize(rows: Sequence[SegmentMetrics]) -> MethodSummary:
    """Mean and standard deviation over trials of one method on one segment.

    Raises:
        EvaluationError: no trials, or trials of different segments.
    """
    if not rows:
        raise EvaluationError("summarize needs the metrics of at least one trial")
    names = {r.name for r in rows}
    if len(names) != 1:
        raise EvaluationError(f"summarize got metrics of several segments: {sorted(names)}")
    autonomy = np.array([r.autonomy for r in rows], dtype=np.float64)
    minutes = np.array([r.time_min for r in rows], dtype=np.float64)
    means = {k: float(np.mean([getattr(r, k) for r in rows])) for k in _MEANS}
    return MethodSummary(
        autonomy_mean=float(autonomy.mean()),
        autonomy_std=_std(autonomy),
        mdbi_m=mdbi(float(np.mean([r.d_auto_m for r in rows])), means["interventions"]),
        time_min_mean=float(minutes.mean()),
        time_min_std=_std(minutes),
        trials=len(rows),
        **means,
    )


def results_document(
    trials: Sequence[TrialMetrics],
    *,
    wall_s: float,
    segment_names: Sequence[str] | None = None,
    vlm: str | None = None,
    seeds: Sequence[int] | None = None,
) -> dict[str, Any]:
    """The ``results.json`` object.

    Shape: ``{"route_m", "trials", "vlm", "seeds", "vlm_queries", "wall_s", "segments": {NAME:
    {"distance_m",
    METHOD: {autonomy_mean, autonomy_std, interventions, tp, fp, mdbi_m, time_min_mean,
    time_min_std, collisions, vlm_wait_s, caution_s, vlm_queries, hidden_stopper_queries}}}}``
    (per run) with NAME the segments driven plus ``"complete"`` and METHOD each method that ran.
    ``trials`` is the number of runs per method (over every world seed); ``vlm`` names the VLM that answered
    (``"simulated"`` or the model; None: not given); ``seeds`` the world seeds; ``vlm_queries``
    the assessor queries over all trials.

    Raises:
        EvaluationError: no trials, or a requested segment missing from a trial.
    """
    if not trials:
        raise EvaluationError("results_document needs at least one trial")
    names = list(segment_names) if segment_names is not None else list(trials[0].segments)
    if COMPLETE not in names:
        names.append(COMPLETE)
    methods = [m.value for m in Method if any(t.method == m for t in trials)]
    methods += sorted({t.method for t in trials} - set(methods))
    per_method = {m: [t for t in trials if t.method == m] for m in methods}
    segments: dict[str, Any] = {}
    for name in names:
        entry: dict[str, Any] = {}
        for m in methods:
            rows = []
            for t in per_method[m]:
                if name not in t.segments:
                    raise EvaluationError(
                        f"trial (method {t.method}, seed {t.seed}) has no segment {name!r}; "
                        f"it has {sorted(t.segments)}"
                    )
                rows.append(t.segments[name])
            entry["distance_m"] = rows[0].distance_m
            entry[m] = summarize(rows).to_dict()
        segments[name] = entry
    return {
        "route_m": segments[COMPLETE]["distance_m"],
        "trials": max(len(v) for v in per_method.values()),
        "vlm": vlm,
        "seeds": sorted({int(t.seed) for t in trials}) if seeds is None else [int(x) for x in seeds],
        "vlm_queries": int(sum(t.vlm_queries for t in trials)),
        "wall_s": float(wall_s),
        "segments": segments,
    }


def stopper_answers(scenario: Any, queries: Sequence[dict[str, Any]]) -> dict[str, tuple[int, int]]:
    """Per segment (and ``"complete"``): (queries about a stopper, those answered clear or caution).

    A query is about a stopper when a cell of one of the scenario's stoppers (its ground truth:
    door, branch, manikin, ...) lies inside the query's region; it is missed when its answer let
    the planner through (clear or caution). The simulator knows the world; nothing the robot runs
    sees this count. A stopper's segment is the one its obstacle record names.
    """
    from pivot_nav.costmap.polygon import points_in_polygon

    stoppers = [o for o in scenario.obstacles if o.kind == "stopper" and not o.traversable]
    cells = [scenario.world.cell_centers_in(o.polygon) for o in stoppers]
    out: dict[str, list[int]] = {"complete": [0, 0]}
    for q in queries:
        poly = np.asarray(q.get("polygon") or [], dtype=np.float64).reshape(-1, 2)
        if poly.shape[0] < 3:
            continue
        inside = [o for o, c in zip(stoppers, cells, strict=True) if points_in_polygon(c, poly).any()]
        hit = inside[0] if inside else None
        if hit is None:
            continue
        missed = int(q.get("class") in ("clear", "caution"))
        for name in ("complete", hit.segment) if hit.segment else ("complete",):
            counts = out.setdefault(name, [0, 0])
            counts[0] += 1
            counts[1] += missed
    return {k: (v[0], v[1]) for k, v in out.items()}


# ---------------------------------------------------------------------------- table
def _fmt_count(v: Any) -> str:
    f = float(v)
    return str(round(f)) if abs(f - round(f)) < 1e-9 else f"{f:.1f}"


_METHOD_CELLS: tuple[tuple[str, Callable[[Mapping[str, Any]], str]], ...] = (
    ("Autonomy Mean (%)", lambda s: f"{s['autonomy_mean']:.1f}"),
    ("Autonomy Std", lambda s: f"±{s['autonomy_std']:.1f}"),
    ("Interventions Total", lambda s: _fmt_count(s["interventions"])),
    ("TP", lambda s: _fmt_count(s["tp"])),
    ("FP", lambda s: _fmt_count(s["fp"])),
    ("MDBI (m)", lambda s: "-" if s["mdbi_m"] is None else f"{s['mdbi_m']:.1f}"),
    ("Time Mean (min)", lambda s: f"{s['time_min_mean']:.1f}"),
    ("Time Std", lambda s: f"±{s['time_min_std']:.1f}"),
    ("Collisions", lambda s: _fmt_count(s.get("collisions", 0))),
    ("VLM wait (s)", lambda s: f"{s.get('vlm_wait_s', 0.0):.0f}"),
    ("Caution (s)", lambda s: f"{s.get('caution_s', 0.0):.0f}"),
    ("Queries", lambda s: _fmt_count(s.get("vlm_queries", 0))),
    ("Hidden-stopper queries", lambda s: _fmt_count(s.get("hidden_stopper_queries", 0))),
)
"""The table's columns after route, distance and method: header and cell of a method's results."""
TABLE_HEADER = ("Route", "Distance (m)", "Method", *(h for h, _ in _METHOD_CELLS))


def table_rows(results: Mapping[str, Any]) -> list[list[str]]:
    """The table's rows in the paper's layout (one per segment and method) as strings."""
    rows: list[list[str]] = []
    for name, entry in results["segments"].items():
        methods = [m for m in entry if m != "distance_m"]
        for k, m in enumerate(methods):
            head = [SEGMENT_LABELS.get(name, name), f"{entry['distance_m']:.0f}"] if k == 0 else ["", ""]
            rows.append([*head, METHOD_LABELS.get(m, m), *(cell(entry[m]) for _, cell in _METHOD_CELLS)])
    return rows


def format_table_markdown(results: Mapping[str, Any], *, caption: str | None = None) -> str:
    """The paper's table as GitHub markdown (plus a collisions column), under ``caption``.

    Without a caption, one naming the VLM (``results["vlm"]``) is written when the results have it.
    """
    if caption is None and results.get("vlm"):
        caption = f"VLM: {results['vlm']}"
    lines = [caption, ""] if caption else []
    lines += [
        "| " + " | ".join(TABLE_HEADER) + " |",
        "|" + "|".join([":---"] + [":---:"] * (len(TABLE_HEADER) - 1)) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(results)]
    return "\n".join(lines) + "\n"


def format_table_rich(results: Mapping[str, Any], *, title: str | None = None) -> Any:
    """The paper's table as a ``rich.table.Table`` (PIVOT rows in bold)."""
    from rich.table import Table

    if title is None:
        title = "Online navigation performance" + (f" — VLM: {results['vlm']}" if results.get("vlm") else "")
    table = Table(title=title, show_lines=False)
    for k, h in enumerate(TABLE_HEADER):
        table.add_column(h, justify="left" if k < 3 else "center")
    rows = table_rows(results)
    for k, r in enumerate(rows):
        end = k + 1 < len(rows) and rows[k + 1][0] != ""
        table.add_row(*r, style="bold" if r[2] == "PIVOT" else None, end_section=end)
    return table


# ---------------------------------------------------------------------------- hand-back rules
def _tp_fp(s: Mapping[str, Any]) -> str:
    return f"{_fmt_count(s['interventions'])} ({_fmt_count(s['tp'])}/{_fmt_count(s['fp'])})"


_HANDBACK_CELLS: tuple[tuple[str, Callable[[Mapping[str, Any]], str]], ...] = (
    ("Autonomy Mean (%)", lambda s: f"{s['autonomy_mean']:.1f} ± {s['autonomy_std']:.1f}"),
    ("Interventions (TP/FP)", _tp_fp),
    ("Collisions", lambda s: _fmt_count(s.get("collisions", 0))),
    ("Hidden-stopper queries", lambda s: _fmt_count(s.get("hidden_stopper_queries", 0))),
    ("Queries asked", lambda s: _fmt_count(s.get("vlm_queries", 0))),
    ("Propagated", lambda s: _fmt_count(s.get("vlm_propagated", 0))),
    ("Reused", lambda s: _fmt_count(s.get("vlm_reused", 0))),
    ("VLM wait (s)", lambda s: f"{s.get('vlm_wait_s', 0):.0f}"),
    ("Time Mean (min)", lambda s: f"{s['time_min_mean']:.1f}"),
)
"""The hand-back table's columns after route, method and run: header and cell of a run's results."""
HANDBACK_HEADER = ("Route", "Method", "Run", *(h for h, _ in _HANDBACK_CELLS))


def format_handback_table(runs: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    """Several runs' results side by side, one row per segment, method and run (GitHub markdown).

    ``runs`` are ``(label, results.json object)``, e.g. the same worlds under each operator
    hand-back rule (``sim.operator.hand_back``: ``"navigator"`` and ``"planner"``). The columns
    are per run (means over the runs of each): autonomy, interventions with TP/FP, collisions,
    queries about a region holding a stopper with no LiDAR return on it, queries asked, answers
    propagated and reused, time held for answers, time.

    Raises:
        EvaluationError: no runs, or runs over different segments.
    """
    if not runs:
        raise EvaluationError("format_handback_table needs at least one run's results")
    names = list(runs[0][1]["segments"])
    for label, res in runs[1:]:
        if list(res["segments"]) != names:
            raise EvaluationError(
                f"run {label!r} has segments {list(res['segments'])}; the first has {names}"
            )
    lines = [
        "| " + " | ".join(HANDBACK_HEADER) + " |",
        "|" + "|".join([":---"] * 3 + [":---:"] * (len(HANDBACK_HEADER) - 3)) + "|",
    ]
    for name in names:
        first = True
        methods = [m for m in runs[0][1]["segments"][name] if m != "distance_m"]
        for m in methods:
            for label, res in runs:
                s = res["segments"][name].get(m)
                if s is None:
                    continue
                cells = [SEGMENT_LABELS.get(name, name) if first else "", METHOD_LABELS.get(m, m), label]
                lines.append("| " + " | ".join([*cells, *(cell(s) for _, cell in _HANDBACK_CELLS)]) + " |")
                first = False
    return "\n".join(lines) + "\n"
