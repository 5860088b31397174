"""What a study writes into its run directory, for ``pivot sim`` and ``pivot study`` alike.

Always ``runs.csv``: one row per run and segment (a run that raised: one row with its error),
after one column per varied key (:data:`RUNS_CSV_COLUMNS`). A study without axes (``pivot
sim``) adds ``results.json`` (the shape of :func:`~pivot_nav.sim.evaluation.results_document`:
mean and std over every run), ``table.md``, ``trials.json`` and ``route_map.png`` (the runs on
the first world); a study over a grid adds ``study.csv`` (one row per grid point, method and
segment: :data:`STUDY_CSV_COLUMNS`), ``study.json``, ``study.png`` (autonomy, interventions TP
and FP, collisions and time against each varied parameter, averaged over the other axes, one
line per method, with a band of ± 1 std over the runs for autonomy and time) and
``tradeoff.png`` (false stops per run against missed stoppers, queries about a stopper answered
clear or caution, and collisions per run, one point per value of each varied key). Each names
the VLM that answered.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.jsonable import json_default
from pivot_nav.sim.evaluation import METHOD_LABELS, format_table_markdown
from pivot_nav.sim.kinds import Method
from pivot_nav.sim.routemap import METHOD_COLOURS, pyplot, render_route_map, save_figure
from pivot_nav.sim.runs import RunRecord, StudyError, scene_of
from pivot_nav.sim.study import StudyResult

__all__ = [
    "RUNS_CSV_COLUMNS",
    "STUDY_CSV_COLUMNS",
    "compute_summary",
    "format_compute",
    "plot_study",
    "plot_tradeoff",
    "pooled_spread",
    "write_outputs",
    "write_runs_csv",
]

RUNS_CSV_COLUMNS = (
    "seed",
    "trial",
    "env_seed",
    "method",
    "vlm",
    "segment",
    "distance_m",
    "d_auto_m",
    "autonomy",
    "interventions",
    "tp",
    "fp",
    "collisions",
    "mdbi_m",
    "time_min",
    "vlm_queries",
    "hidden_stopper_queries",
    "stopper_queries",
    "missed_stoppers",
    "completed",
    "same_as",
    "stopper_draws",
    "error",
)
"""Columns of ``runs.csv`` after one column per varied key: one row per run (world seed, trial,
method) and segment; ``same_as`` names the grid point whose run stands in, ``stopper_draws``
the run's stopper draws (at miss rate r each draw below r is a stopper overlooked), ``error``
what a run that failed raised."""

STUDY_CSV_COLUMNS = (
    "method",
    "segment",
    "runs",
    "autonomy_mean",
    "autonomy_std",
    "interventions",
    "tp",
    "fp",
    "collisions",
    "time_min_mean",
    "time_min_std",
    "vlm_queries",
    "vlm",
    "stopper_queries",
    "missed_stoppers",
)
"""Columns of ``study.csv`` after one column per varied key."""


def write_outputs(run_dir: Path, study: StudyResult) -> dict[str, Path]:
    """Write the study's files into ``run_dir`` (see the module doc); their paths by name.

    ``runs.csv`` is written first, whatever else fails.

    Raises:
        StudyError: no run finished (``runs.csv`` lists their errors).
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    paths = {"runs": write_runs_csv(run_dir / "runs.csv", study)}
    if not any(r.ok for r in study.records):
        raise StudyError(f"no run finished; {paths['runs']} lists the error of each")
    if not study.keys:
        paths.update(_write_sim(run_dir, study))
    else:
        paths.update(_write_grid(run_dir, study))
    return paths


def write_runs_csv(path: Path, study: StudyResult) -> Path:
    """``runs.csv``: one row per run and segment, in job order within each grid point."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow([*study.keys, *RUNS_CSV_COLUMNS])
        for pi, point in enumerate(study.points):
            values = [v for _, v in point.values]
            for rec, own in zip(study.records, study.owners, strict=True):
                if pi in own:
                    w.writerows([*values, *row] for row in _run_rows(rec, study))
    return path


def _run_rows(rec: RunRecord, study: StudyResult) -> list[list[Any]]:
    job = rec.job
    head = [job.world_seed, job.trial, job.env_seed, str(job.method)]
    vlm = study.vlm if job.method == Method.PIVOT else "none"
    same_as = ""
    if rec.same_as is not None:
        same_as = " ".join(study.points[study.owners[rec.same_as][0]].overrides())
    if not rec.ok:
        return [[*head, vlm, *[""] * (len(RUNS_CSV_COLUMNS) - 6), rec.error]]
    res = rec.result
    stopper_u = sorted(u for n, u in res.vlm_draws or [] if n == "stopper_miss_rate")
    draws = ";".join(f"{u:.3f}" for u in stopper_u)
    rows = []
    for name, m in res.metrics.segments.items():
        rows.append(
            [
                *head,
                vlm,
                name,
                f"{m.distance_m:.2f}",
                f"{m.d_auto_m:.2f}",
                f"{m.autonomy:.3f}",
                m.interventions,
                m.tp,
                m.fp,
                m.collisions,
                "" if m.mdbi_m is None else f"{m.mdbi_m:.2f}",
                f"{m.time_min:.3f}",
                res.metrics.vlm_queries,
                m.hidden_stopper_queries,
                *rec.stopper_counts(name),
                int(bool(res.completed)),
                same_as,
                draws,
                "",
            ]
        )
    return rows


def _write_sim(run_dir: Path, study: StudyResult) -> dict[str, Path]:
    """results.json, table.md, trials.json and the route map of a study without axes."""
    paths = {
        "results": run_dir / "results.json",
        "table": run_dir / "table.md",
        "trials": run_dir / "trials.json",
        "map": run_dir / "route_map.png",
    }
    doc = study.results()
    paths["results"].write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    paths["table"].write_text(format_table_markdown(doc, caption=_caption(study)), encoding="utf-8")
    runs = study.finished()
    summaries = json.dumps([r.result.summary() for r in runs], indent=2, default=json_default)
    paths["trials"].write_text(summaries + "\n", encoding="utf-8")
    seed = study.seeds[0]
    first: dict[str, Any] = {}
    for r in runs:
        if r.job.world_seed == seed:
            first.setdefault(str(r.job.method), r.result)
    if not first:  # every run on the first world failed: draw the world of the first that finished
        seed = runs[0].job.world_seed
        first = {str(runs[0].job.method): runs[0].result}
    scenario = scene_of(study.spec.segment, seed, study.cfg)
    render_route_map(
        scenario.world,
        list(first.values()),
        paths["map"],
        taught_path=scenario.taught_path,
        segments=getattr(scenario, "segments", ()),
        title=(
            f"Closed-loop route (world seed {seed}): trajectories, interventions and VLM queries "
            f"— VLM: {study.vlm}"
        ),
    )
    return paths


def _caption(study: StudyResult) -> str:
    seeds = ", ".join(str(x) for x in study.seeds)
    runs = len(study.finished()) // max(1, len({r.job.method for r in study.finished()}))
    return f"VLM: {study.vlm}; world seeds {seeds}; {runs} run(s) per method (mean ± std over runs)"


def _write_grid(run_dir: Path, study: StudyResult) -> dict[str, Path]:
    """study.csv, study.json and the two figures of a study over a grid."""
    paths = {
        "csv": run_dir / "study.csv",
        "json": run_dir / "study.json",
        "figure": run_dir / "study.png",
        "tradeoff": run_dir / "tradeoff.png",
    }
    rows = study.rows()
    with paths["csv"].open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=[*study.keys, *STUDY_CSV_COLUMNS])
        w.writeheader()
        w.writerows(rows)
    doc = {
        "vlm": study.vlm,
        "vary": {k: [p.as_dict()[k] for p in study.points] for k in study.keys},
        "seeds": study.seeds,
        "trials_per_seed": study.trials,
        "methods": [str(m) for m in study.methods],
        "wall_s": study.wall_s,
        "runs_computed": study.count("ran"),
        "runs_resumed": study.count("file"),
        "runs_reused": study.count("same"),
        "failed": [{"run": r.job.label(), "error": r.error} for r in study.failed],
        "rows": rows,
    }
    paths["json"].write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    plot_study(study, paths["figure"], rows=rows)
    plot_tradeoff(study, paths["tradeoff"], rows=rows)
    return paths


def compute_summary(trials: Sequence[Any]) -> dict[str, dict[str, Any]]:
    """Where the wall time of each method's trials went: per trial (mean) and per navigator tick.

    ``per_tick_ms`` divides each stage's total (scan rendering, costmap, planning, views,
    assessor, and the simulator's stepping between ticks, ``sim``) by the ticks of the trial,
    averaged over the trials.
    """
    out: dict[str, dict[str, Any]] = {}
    for method in sorted({str(t.method) for t in trials}):
        ts = [t for t in trials if t.method == method]
        stages = list(ts[0].timings) if ts else []
        per_tick = {
            k: float(np.mean([t.timings[k]["total_ms"] / max(t.ticks, 1) for t in ts])) for k in stages
        }
        out[method] = {
            "trials": len(ts),
            "wall_s_mean": float(np.mean([t.wall_s for t in ts])),
            "cpu_s_mean": float(np.mean([t.cpu_s for t in ts])),
            "ticks_mean": float(np.mean([t.ticks for t in ts])),
            "scans_mean": float(np.mean([t.scans for t in ts])),
            "per_tick_ms": {k: round(v, 2) for k, v in per_tick.items()},
        }
    return out


def format_compute(compute: dict[str, dict[str, Any]]) -> list[str]:
    """One console line per method: wall and CPU per trial, ticks, and the per-tick breakdown."""
    lines = []
    for method, c in compute.items():
        tick = ", ".join(f"{k} {v:.1f}" for k, v in c["per_tick_ms"].items() if v > 0)
        lines.append(
            f"{method}: {c['wall_s_mean']:.1f} s wall, {c['cpu_s_mean']:.1f} s CPU per trial, "
            f"{c['ticks_mean']:.0f} ticks ({c['scans_mean']:.0f} scans); per tick (ms): {tick}"
        )
    return lines


_PANELS = (
    ("autonomy_mean", "autonomy (%), band: ± 1 std"),
    ("interventions", "interventions / run (TP solid, FP dashed)"),
    ("collisions", "collisions / run"),
    ("time_min_mean", "time (min), band: ± 1 std"),
)
_BANDS = {"autonomy_mean": ("autonomy", 100.0), "time_min_mean": ("time_min", np.inf)}
"""Panels drawn with the spread of the runs: panel metric -> (``SegmentMetrics`` attribute, the
highest value it can take; a band is clipped to [0, that])."""


def plot_study(study: StudyResult, png: Path, *, rows: list[dict[str, Any]] | None = None) -> Path:
    """The study figure: one column per varied key, rows autonomy, interventions, collisions, time.

    Values are for the complete route (or the one segment run), averaged over the other axes.
    """
    plt = pyplot()
    rows = [r for r in (rows if rows is not None else study.rows()) if r["segment"] == "complete"]
    n = len(study.keys)
    fig, axes = plt.subplots(len(_PANELS), n, figsize=(max(7.0, 4.2 * n), 10.5), squeeze=False)
    for col, key in enumerate(study.keys):
        values = sorted({r[key] for r in rows}, key=_sort_key)
        for method in study.methods:
            colour = METHOD_COLOURS.get(method, "#9467bd")
            label = METHOD_LABELS.get(method, method)
            mine = [r for r in rows if r["method"] == method]

            xs = np.arange(len(values)) if not all(isinstance(v, (int, float)) for v in values) else values
            for row_i, (metric, _) in enumerate(_PANELS):
                ax = axes[row_i][col]
                if metric == "interventions":
                    ax.plot(xs, _means(mine, key, values, "tp"), "-o", color=colour, label=f"{label} TP")
                    ax.plot(xs, _means(mine, key, values, "fp"), "--s", color=colour, label=f"{label} FP")
                else:
                    ax.plot(xs, _means(mine, key, values, metric), "-o", color=colour, label=label)
                    attr, top = _BANDS.get(metric, ("", 0.0))
                    band = pooled_spread(study, method, key, values, attr) if attr else None
                    if band is not None:
                        mean, std = band
                        low, high = np.clip(mean - std, 0.0, top), np.clip(mean + std, 0.0, top)
                        ax.fill_between(xs, low, high, color=colour, alpha=0.15, linewidth=0)
        for row_i, (_, title) in enumerate(_PANELS):
            ax = axes[row_i][col]
            ax.set_ylabel(title, fontsize=8)
            ax.grid(alpha=0.3)
            if not all(isinstance(v, (int, float)) for v in values):
                ax.set_xticks(np.arange(len(values)), [str(v) for v in values])
            if row_i == len(_PANELS) - 1:
                ax.set_xlabel(key)
            if col == 0:
                ax.legend(fontsize=7)
    seeds = ",".join(str(s) for s in study.seeds)
    fig.suptitle(f"Sensitivity study — VLM: {study.vlm}; world seeds {seeds}; {study.trials} trial(s) each")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return save_figure(fig, png, dpi=110)


def pooled_spread(
    study: StudyResult, method: str, key: str, values: Sequence[Any], attr: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Mean and sample std, per value of ``key``, of the complete route's ``attr`` over every run
    of ``method`` at that value (the other varied keys pooled), as the figure's bands show them.

    ``attr`` names a :class:`~pivot_nav.sim.evaluation.SegmentMetrics` field (``autonomy``,
    ``time_min``). ``None`` when a value has no runs (a study rebuilt from its CSV rows).
    """
    means, stds = [], []
    runs = study.runs
    for v in values:
        samples = [
            float(getattr(rec.result.metrics.segments["complete"], attr))
            for pi, point in enumerate(study.points)
            if point.as_dict().get(key) == v
            for rec in runs.get((pi, method), [])
            if rec.ok
        ]
        if not samples:
            return None
        means.append(float(np.mean(samples)))
        stds.append(float(np.std(samples, ddof=1)) if len(samples) > 1 else 0.0)
    return np.asarray(means), np.asarray(stds)


def _means(rows: list[dict[str, Any]], key: str, values: list[Any], metric: str) -> list[float]:
    return [float(np.mean([r[metric] for r in rows if r[key] == v])) for v in values]


def _sort_key(v: Any) -> tuple[int, Any]:
    return (0, float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else (1, str(v))


def plot_tradeoff(study: StudyResult, png: Path, *, rows: list[dict[str, Any]] | None = None) -> Path:
    """False stops against missed stoppers and collisions, one point per value of each varied key.

    One panel per varied key (the other axes averaged), complete route (or the one segment run):
    x is false stops per run (FP interventions), y missed stoppers per run (queries about a
    stopper answered clear or caution, solid) and collisions per run (dashed), each point
    labelled with its value, one colour per method. For ``--vary semantic.caution_max_tau=...``
    this is the trade-off a no-go threshold chooses.
    """
    plt = pyplot()
    rows = [r for r in (rows if rows is not None else study.rows()) if r["segment"] == "complete"]
    n = len(study.keys)
    fig, axes = plt.subplots(1, n, figsize=(max(6.5, 5.5 * n), 4.8), squeeze=False)
    for col, key in enumerate(study.keys):
        ax = axes[0][col]
        values = sorted({r[key] for r in rows}, key=_sort_key)
        top, right = 1.0, 1.0
        for method in study.methods:
            mine = [r for r in rows if r["method"] == method]
            if not mine:
                continue
            colour = METHOD_COLOURS.get(method, "#9467bd")
            label = METHOD_LABELS.get(method, method)
            fp = _means(mine, key, values, "fp")
            missed = _means(mine, key, values, "missed_stoppers")
            hits = _means(mine, key, values, "collisions")
            ax.plot(fp, missed, "-o", color=colour, label=f"{label}: missed stoppers")
            ax.plot(fp, hits, "--x", color=colour, label=f"{label}: collisions")
            if method == Method.PIVOT or len(study.methods) == 1:
                labels: dict[tuple[float, float], list[str]] = {}
                for x, y, v in zip(fp, missed, values, strict=True):
                    labels.setdefault((x, y), []).append(f"{v:g}" if isinstance(v, float) else str(v))
                for (x, y), names in labels.items():  # values that land on one point share a label
                    ax.annotate(", ".join(names), (x, y), fontsize=7, textcoords="offset points",
                                xytext=(4, 4))  # fmt: skip
            top, right = max([top, *missed, *hits]), max([right, *fp])
        ax.set_ylim(-0.05 * top, 1.15 * top)  # counts: from zero, whatever the values
        ax.set_xlim(-0.05 * right, 1.15 * right)
        ax.set_xlabel("false stops / run (FP interventions)")
        ax.set_ylabel("missed stoppers / run (solid), collisions / run (dashed)", fontsize=8)
        ax.set_title(f"points: {key}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    seeds = ",".join(str(s) for s in study.seeds)
    title = f"Trade-off — VLM: {study.vlm}; world seeds {seeds}; {study.trials} trial(s) each"
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return save_figure(fig, png, dpi=110)
