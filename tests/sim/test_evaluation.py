"""Metrics against the arithmetic of the paper's table (tab:online_navigation_performance)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pivot_nav.sim.evaluation import (
    COMPLETE,
    EvaluationError,
    InterventionRecord,
    SegmentMetrics,
    Track,
    format_table_markdown,
    format_table_rich,
    mdbi,
    results_document,
    summarize,
    trial_metrics,
)

ROUTE = [
    ("building", 0.0, 319.0),
    ("grass", 319.0, 540.0),
    ("woods", 540.0, 896.0),
    ("parking-lot", 896.0, 1277.0),
]


def _seg(name: str, dist: float, autonomy: float, n: int, tp: int, minutes: float) -> SegmentMetrics:
    return SegmentMetrics(
        name=name,
        distance_m=dist,
        d_auto_m=dist * autonomy / 100.0,
        interventions=n,
        tp=tp,
        fp=n - tp,
        time_s=minutes * 60.0,
    )


@pytest.mark.parametrize(
    ("dist", "autonomy", "n", "expected"),
    [
        (1277, 97.0, 3, 412.9),  # complete route, PIVOT
        (1277, 59.6, 11, 69.2),  # complete route, geometry
        (319, 85.2, 3, 90.6),  # building, geometry
        (319, 96.3, 1, 307.2),  # building, PIVOT
        (221, 12.3, 3, 9.1),  # grass, geometry
        (356, 22.7, 5, 16.2),  # woods, geometry
        (356, 92.6, 2, 164.8),  # woods, PIVOT
    ],
)
def test_mdbi_matches_paper_rows(dist: float, autonomy: float, n: int, expected: float) -> None:
    assert round(mdbi(dist * autonomy / 100.0, n) or 0.0, 1) == expected
    assert _seg("x", dist, autonomy, n, 0, 1.0).mdbi_m == pytest.approx(dist * autonomy / 100 / n)


def test_mdbi_is_none_without_interventions() -> None:
    assert mdbi(221.0, 0) is None
    row = _seg("grass", 221, 100.0, 0, 0, 13.8)
    assert row.mdbi_m is None
    assert row.autonomy == pytest.approx(100.0)


def test_summary_mean_std_over_five_trials() -> None:
    # Five trials whose mean is the paper's complete-route PIVOT row: 97.0 % and 3 interventions.
    autonomy = [96.2, 97.5, 96.8, 97.6, 96.9]
    minutes = [60.0, 70.0, 58.0, 75.0, 63.5]
    rows = [_seg(COMPLETE, 1277, a, 3, 3, m) for a, m in zip(autonomy, minutes, strict=True)]
    s = summarize(rows)
    assert s.autonomy_mean == pytest.approx(97.0)
    assert s.autonomy_std == pytest.approx(np.std(autonomy, ddof=1))
    assert s.interventions == 3 and s.tp == 3 and s.fp == 0
    assert round(s.mdbi_m or 0.0, 1) == 412.9
    assert s.time_min_mean == pytest.approx(65.3)
    assert s.time_min_std == pytest.approx(np.std(minutes, ddof=1))
    assert s.trials == 5


def test_summary_single_trial_has_zero_std_and_rejects_mixed() -> None:
    s = summarize([_seg("woods", 356, 22.7, 5, 2, 12.9)])
    assert s.autonomy_std == 0.0 and s.time_min_std == 0.0
    assert (s.interventions, s.tp, s.fp) == (5, 2, 3)
    with pytest.raises(EvaluationError, match="several segments"):
        summarize([_seg("woods", 356, 22.7, 5, 2, 12.9), _seg("grass", 221, 12.3, 3, 0, 8.2)])
    with pytest.raises(EvaluationError):
        summarize([])


def _track_with_takeover() -> tuple[Track, list[InterventionRecord]]:
    # 0..100 m at 1 m/s; operator drives 40..50 (building) and 130..160 (grass); last 10 m not driven.
    p = np.concatenate([np.arange(0.0, 267.0, 1.0)])
    t = p.copy()
    manual = ((p >= 40) & (p < 50)) | ((p >= 130) & (p < 160))
    ivs = [
        InterventionRecord(start_m=40, end_m=50, x=40, y=0, true_positive=True),
        InterventionRecord(start_m=130, end_m=160, x=130, y=0, true_positive=False),
    ]
    return Track(t_s=t, p_m=p, manual=manual), ivs


def test_trial_metrics_per_segment() -> None:
    track, ivs = _track_with_takeover()
    segs = [("building", 0.0, 100.0), ("grass", 100.0, 276.0)]
    m = trial_metrics(track, segs, ivs, method="geometry", seed=3, collisions=[150.0], vlm_queries=2)
    b, g, c = m.segments["building"], m.segments["grass"], m.segments[COMPLETE]
    assert b.d_auto_m == pytest.approx(90.0) and b.autonomy == pytest.approx(90.0)
    assert (b.interventions, b.tp, b.fp, b.collisions) == (1, 1, 0, 0)
    assert b.time_s == pytest.approx(100.0)
    # grass: reached 266 of 276 m, 30 of them manual -> 136 m autonomous.
    assert g.d_auto_m == pytest.approx(136.0)
    assert g.autonomy == pytest.approx(100 * 136 / 176)
    assert (g.interventions, g.tp, g.fp, g.collisions) == (1, 0, 1, 1)
    assert c.distance_m == 276.0 and c.d_auto_m == pytest.approx(226.0)
    assert c.mdbi_m == pytest.approx(113.0)
    assert c.time_s == pytest.approx(266.0)
    assert m.vlm_queries == 2


def test_a_takeover_after_a_collision_is_a_safety_failure_never_an_intervention() -> None:
    track, ivs = _track_with_takeover()
    # The grass takeover followed a collision with something really non-traversable.
    crash = InterventionRecord(
        start_m=130, end_m=160, x=130, y=0, true_positive=False, reason="collision", collision=True
    )
    segs = [("building", 0.0, 100.0), ("grass", 100.0, 276.0)]
    m = trial_metrics(track, segs, [ivs[0], crash], method="pivot", seed=3, collisions=[131.0])
    g, c = m.segments["grass"], m.segments[COMPLETE]
    assert (g.interventions, g.tp, g.fp, g.collisions) == (0, 0, 0, 1)
    assert (c.interventions, c.tp, c.fp, c.collisions) == (1, 1, 0, 1)
    # The operator's drive after the collision still counts against autonomy.
    assert g.d_auto_m == pytest.approx(136.0)
    assert crash.to_dict()["collision"] is True


def test_progress_is_counted_once_when_the_robot_backs_up() -> None:
    p = np.array([0.0, 5.0, 3.0, 5.0, 10.0])
    m = trial_metrics(
        Track(t_s=np.arange(5.0), p_m=p, manual=np.zeros(5, bool)),
        [("a", 0.0, 10.0)],
        [],
        method="pivot",
        seed=0,
    )
    assert m.segments["a"].d_auto_m == pytest.approx(10.0)
    assert m.segments["a"].time_s == pytest.approx(4.0)


def test_track_validation() -> None:
    with pytest.raises(EvaluationError, match="length"):
        Track(t_s=np.zeros(3), p_m=np.zeros(2), manual=np.zeros(3, bool))
    with pytest.raises(EvaluationError, match="non-decreasing"):
        Track(t_s=np.array([1.0, 0.0]), p_m=np.zeros(2), manual=np.zeros(2, bool))
    with pytest.raises(EvaluationError, match="before it starts"):
        trial_metrics(
            Track(t_s=np.zeros(1), p_m=np.zeros(1), manual=np.zeros(1, bool)),
            [("a", 5.0, 1.0)],
            [],
            method="pivot",
            seed=0,
        )


PAPER = {
    # name: (distance, geometry (autonomy, n, tp, minutes), pivot (...))
    "building": (319, (85.2, 3, 1, 10.2), (96.3, 1, 1, 13.3)),
    "grass": (221, (12.3, 3, 0, 8.2), (100.0, 0, 0, 13.8)),
    "woods": (356, (22.7, 5, 2, 12.9), (92.6, 2, 2, 24.4)),
    "parking-lot": (381, (100.0, 0, 0, 13.9), (100.0, 0, 0, 13.8)),
    COMPLETE: (1277, (59.6, 11, 3, 45.2), (97.0, 3, 3, 65.3)),
}


def _paper_trials() -> list:
    from pivot_nav.sim.evaluation import TrialMetrics

    out = []
    for k, method in enumerate(("geometry", "pivot")):
        t = TrialMetrics(method=method, seed=0, vlm_queries=5 * k)
        for name, (dist, *rows) in PAPER.items():
            a, n, tp, minutes = rows[k]
            t.segments[name] = _seg(name, dist, a, n, tp, minutes)
        out.append(t)
    return out


def test_results_document_shape_and_paper_table() -> None:
    doc = results_document(_paper_trials(), wall_s=12.5, vlm="gpt-5")
    assert set(doc) == {"route_m", "trials", "vlm", "seeds", "vlm_queries", "wall_s", "segments"}
    assert doc["vlm"] == "gpt-5" and doc["seeds"] == [0]
    assert doc["route_m"] == 1277 and doc["trials"] == 1 and doc["vlm_queries"] == 5
    assert list(doc["segments"]) == ["building", "grass", "woods", "parking-lot", COMPLETE]
    piv = doc["segments"][COMPLETE]["pivot"]
    assert set(piv) == {
        "autonomy_mean",
        "autonomy_std",
        "interventions",
        "tp",
        "fp",
        "mdbi_m",
        "time_min_mean",
        "time_min_std",
        "collisions",
        "vlm_wait_s",
        "caution_s",
        "vlm_queries",
        "hidden_stopper_queries",
        "vlm_propagated",
        "vlm_reused",
        "queries_per_100m",
        "upload_mb",
    }
    assert piv["upload_mb"] == pytest.approx(piv["vlm_queries"] * 1.03)
    assert round(piv["mdbi_m"], 1) == 412.9 and piv["interventions"] == 3 and piv["fp"] == 0
    assert doc["segments"]["grass"]["pivot"]["mdbi_m"] is None
    assert doc["segments"]["grass"]["geometry"]["fp"] == 3
    json.dumps(doc)  # JSON-ready
    md = format_table_markdown(doc)
    assert md.startswith("VLM: gpt-5\n\n")  # the table names the VLM that answered
    lines = md.strip().splitlines()[2:]
    assert len(lines) == 2 + 10
    header = [c.strip() for c in lines[0].split("|")[1:-1]]
    assert header[-5:] == ["Collisions", "VLM wait (s)", "Caution (s)", "Queries", "Hidden-stopper queries"]
    assert lines[2].split("|")[1:12] == [
        " Building Segment ",
        " 319 ",
        " Geometry ",
        " 85.2 ",
        " ±0.0 ",
        " 3 ",
        " 1 ",
        " 2 ",
        " 90.6 ",
        " 10.2 ",
        " ±0.0 ",
    ]
    assert "| Complete Route | 1277 | Geometry | 59.6 | ±0.0 | 11 | 3 | 8 | 69.2 | 45.2 | ±0.0 | 0 |" in md
    assert "|  |  | PIVOT | 100.0 | ±0.0 | 0 | 0 | 0 | - | 13.8 | ±0.0 | 0 |" in md
    table = format_table_rich(doc)
    assert table.row_count == 10


def test_results_document_missing_segment() -> None:
    trials = _paper_trials()
    del trials[1].segments["woods"]
    with pytest.raises(EvaluationError, match="no segment 'woods'"):
        results_document(trials, wall_s=0.0)


def test_a_long_step_across_segments_splits_its_time_by_the_way_covered() -> None:
    # A takeover recorded as one step from 90 m to 190 m over 200 s: 10 m (20 s) of it in
    # "a", 90 m (180 s) in "b"; a 30 s hold in place at 190 m counts in "b" only.
    track = Track(
        t_s=np.array([0.0, 90.0, 290.0, 320.0, 330.0]),
        p_m=np.array([0.0, 90.0, 190.0, 190.0, 200.0]),
        manual=np.array([False, True, False, False, False]),
        held=np.array([False, False, True, False, False]),
        caution=np.zeros(5, bool),
    )
    m = trial_metrics(track, [("a", 0.0, 100.0), ("b", 100.0, 200.0)], [], method="geometry", seed=0)
    assert m.segments["a"].time_s == pytest.approx(90.0 + 20.0)
    assert m.segments["b"].time_s == pytest.approx(180.0 + 30.0 + 10.0)
    assert m.segments["b"].vlm_wait_s == pytest.approx(30.0) and m.segments["a"].vlm_wait_s == 0
    assert m.segments[COMPLETE].time_s == pytest.approx(330.0)
