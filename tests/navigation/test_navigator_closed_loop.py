"""Closed-loop trials on short simulated scenarios (tens of metres), real components end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.io import list_topics, open_bag
from pivot_nav.sim.scenario import make_test_scenario
from pivot_nav.sim.trial import TrialError, TrialOptions, run_trial

FAST = profile_overrides("fast")


@pytest.fixture(scope="module")
def cfg() -> PivotConfig:
    return apply_overrides(PivotConfig(), FAST)


_CACHE: dict[tuple[str, str, str | None], object] = {}


def _run(
    kind: str, method: str, cfg: PivotConfig, fault: str | None = None, options: TrialOptions | None = None
):
    """One trial per (kind, method, fault) for the whole module (reruns could differ slightly:
    the planner stops on a clock)."""
    key = (kind, method, fault)
    if key not in _CACHE or options is not None:
        _CACHE[key] = run_trial(make_test_scenario(kind, 0), method, 0, cfg=cfg, fault=fault, options=options)
    return _CACHE[key]


def test_tall_grass_geometry_false_positive_pivot_drives_through(cfg: PivotConfig) -> None:
    geo = _run("tall-grass", "geometry", cfg)
    piv = run_trial(
        make_test_scenario("tall-grass", 0),
        "pivot",
        0,
        cfg=apply_overrides(cfg, ["navigation.query_ahead_m=15"]),
    )
    g, p = geo.metrics.segments["complete"], piv.metrics.segments["complete"]
    # geometry-only stops at the grass and asks for a human, who was not needed
    assert (g.interventions, g.tp, g.fp) == (1, 0, 1)
    assert geo.interventions[0].reason == "no-path"
    assert geo.queries == [] and geo.completed
    # PIVOT asks about the grass ahead while driving, hears "traversable" (tall grass, tau about
    # 0.25: caution under the default clear threshold 0.246), drives through on its own
    assert piv.queries and all(q["class"] in ("clear", "caution") and q["simulated"] for q in piv.queries)
    first = piv.queries[0]
    assert first["purpose"] == "ahead" and first["tau"] <= cfg.semantic.caution_max_tau
    # ... and kept driving while that first answer was in flight
    held = [e["t_s"] for e in piv.events if e["kind"] == "transition" and e["dst"] == "waiting"]
    assert not held or min(held) >= first["answered_s"]
    # the grass is revealed as the robot enters it: what lies beyond the ROI an answer was about
    # is asked about again (never cleared by the old answer); how often depends on where the
    # anytime planner's cuts fall (it stops on a clock), so only that it happens is asserted
    again = [q for q in piv.queries if q["reasked"]]
    assert again and not first["reasked"] and len(again) < len(piv.queries)
    assert p.interventions == 0 and p.autonomy == pytest.approx(100.0)
    assert piv.completed and piv.collisions == []
    assert p.autonomy > g.autonomy


def test_tall_grass_stop_and_ask_holds_for_the_answer(cfg: PivotConfig) -> None:
    stop_and_ask = apply_overrides(cfg, ["navigation.query_ahead_m=0"])
    piv = run_trial(make_test_scenario("tall-grass", 0), "pivot", 0, cfg=stop_and_ask)
    p = piv.metrics.segments["complete"]
    assert piv.queries and all(
        q["class"] in ("clear", "caution") and q["purpose"] == "stop" for q in piv.queries
    )
    assert p.interventions == 0 and piv.completed and piv.collisions == []
    # the robot held (zero command, state waiting) for the answers, on the sim clock: at least
    # the whole latency of the first, at most the sum of all (a later region may clear first)
    first, total = piv.queries[0]["latency_s"], sum(q["latency_s"] for q in piv.queries)
    assert first > 0 and first - 0.3 <= p.vlm_wait_s <= total + 0.3 * len(piv.queries)
    assert piv.vlm_wait_s == pytest.approx(p.vlm_wait_s, abs=0.3)
    held = [e for e in piv.events if e["kind"] == "transition" and e["dst"] == "waiting"]
    assert 1 <= len(held) <= len(piv.queries) + 2


@pytest.mark.parametrize("kind", ["door", "branch"])
def test_stopper_geometry_true_positive(kind: str, cfg: PivotConfig) -> None:
    geo = _run(kind, "geometry", cfg)
    m = geo.metrics.segments["complete"]
    assert (m.interventions, m.tp, m.fp) == (1, 1, 0)
    assert geo.collisions == [] and geo.completed


@pytest.mark.parametrize("kind", ["door", "branch"])
def test_stopper_pivot_true_positive_without_collision(kind: str, cfg: PivotConfig) -> None:
    piv = _run(kind, "pivot", cfg)
    m = piv.metrics.segments["complete"]
    assert (m.interventions, m.tp, m.fp) == (1, 1, 0)
    assert piv.collisions == []
    assert all(q["class"] == "no-go" for q in piv.queries)


@pytest.mark.parametrize("method", ["geometry", "pivot"])
def test_manikin_beside_the_path_is_passed_with_clearance(method: str, cfg: PivotConfig) -> None:
    # The manikin (r = 0.25 m) stands on the path with room to pass: the footprint margin of
    # the closed-loop settings keeps the plan far enough for the rectangle's corners.
    r = _run("manikin", method, cfg)
    assert r.completed and r.collisions == [] and r.interventions == [] and r.queries == []
    assert r.metrics.segments["complete"].autonomy == pytest.approx(100.0)


def test_collision_is_an_operator_takeover_with_its_reason() -> None:
    # With the bare inscribed-radius inflation the plan grazes the manikin and a corner hits it:
    # after 3 s of contact the operator takes over (reason "collision": a safety failure,
    # counted as a collision, never as a true-positive intervention).
    # Budgets large enough for the planner to stop by convergence make the run deterministic.
    bare = apply_overrides(
        PivotConfig(),
        [
            *FAST,
            "planner.inflation_radius=0.69",
            "planner.circumscribed_cost=0",
            "planner.budget_ms=3000",
            "navigation.extend_budget_ms=3000",
        ],
    )
    r = run_trial(make_test_scenario("manikin", 0), "geometry", 0, cfg=bare)
    assert r.completed and len(r.interventions) == 1 and 1 <= len(r.collisions) <= 2
    iv, hit = r.interventions[0], r.collisions[-1]
    assert iv.reason == "collision" and iv.collision and not iv.true_positive and hit["intervention"] == 0
    m = r.metrics.segments["complete"]
    assert (m.collisions, m.interventions, m.tp) == (len(r.collisions), 0, 0)
    assert hit["p_m"] == pytest.approx(18.85, abs=0.6) and iv.start_m == pytest.approx(hit["p_m"], abs=0.1)
    assert iv.t_s - hit["t_s"] == pytest.approx(3.0, abs=0.3)
    # The operator drives past the reported block end (p + 2 m) by past_block_m before asking.
    assert iv.manual_m >= 2.0 + bare.sim.operator.past_block_m - 1e-6


def test_asphalt_no_query_same_time(cfg: PivotConfig) -> None:
    # The anytime planner stops on a clock, so two runs can differ by a tick; with budgets no
    # search reaches, it stops on convergence and both methods drive the same plans.
    converged = apply_overrides(
        cfg, ["planner.budget_ms=5000", "planner.update_improve_ms=5000", "navigation.extend_budget_ms=5000"]
    )
    geo = run_trial(make_test_scenario("asphalt", 0), "geometry", 0, cfg=converged)
    piv = run_trial(make_test_scenario("asphalt", 0), "pivot", 0, cfg=converged)
    assert piv.queries == [] and piv.metrics.vlm_queries == 0
    assert piv.interventions == [] and geo.interventions == []
    assert piv.sim_time_s == pytest.approx(geo.sim_time_s)
    assert piv.metrics.segments["complete"].autonomy == pytest.approx(100.0)
    np.testing.assert_allclose(piv.track.p_m[-1], geo.track.p_m[-1])


@pytest.mark.parametrize("fault", ["vlm-timeout", "vlm-garbage"])
def test_faults_intervene_instead_of_clear(fault: str, cfg: PivotConfig) -> None:
    piv = _run("tall-grass", "pivot", cfg, fault=fault)
    m = piv.metrics.segments["complete"]
    assert piv.completed and piv.collisions == []
    # (looking ahead, queries about regions ahead come on top of the capped ones of the stop)
    stops = [q for q in piv.queries if q["purpose"] == "stop" and not q["reasked"]]
    assert piv.queries and len(stops) <= cfg.navigation.max_queries_per_event
    for q in piv.queries:
        assert q["failed"] and q["class"] == "no-go" and q["tau"] == 1.0
        assert ("deadline" if fault == "vlm-timeout" else "AssessmentError") in q["error"]
    # Every stop is the operator's, for the failed assessment (the operator hands back after a
    # set distance, which may end inside the grass band: a second query, failed in turn).
    assert m.interventions >= 1 and all(iv.reason == "assessor-failed" for iv in piv.interventions)
    assert m.interventions == len(piv.interventions) and not any(iv.true_positive for iv in piv.interventions)
    if fault == "vlm-timeout":
        # no answer: the navigator's deadline made it no-go, never clear
        assert piv.queries[0]["latency_s"] == pytest.approx(cfg.navigation.query_deadline_s, abs=1.0)


def test_trial_bag_has_navigation_topics(cfg: PivotConfig, tmp_path) -> None:
    bag = tmp_path / "trial"
    piv = _run(
        "tall-grass", "pivot", cfg, options=TrialOptions(bag=bag, bag_scan_every=5, bag_costmap_every=5)
    )
    with open_bag(bag) as reader:
        topics = {t.topic: (t.msgtype, t.count) for t in list_topics(reader)}
        assert topics["/navigation/costmap"][0] == "nav_msgs/msg/OccupancyGrid"
        assert topics["/navigation/plan"][0] == "nav_msgs/msg/Path"
        assert topics["/ouster/points"][0] == "sensor_msgs/msg/PointCloud2"
        n_assess = sum(e["kind"] in ("submit", "query", "reuse", "late-answer") for e in piv.events)
        assert topics["/navigation/assessment"] == ("std_msgs/msg/String", n_assess)
        assert topics["/odom"][0] == "nav_msgs/msg/Odometry"
        # Every 5th scan the robot took (a held robot between planning ticks takes none).
        assert topics["/ouster/points"][1] == -(-piv.scans // 5) and 0 < piv.scans <= piv.ticks
        conns = [c for c in reader.connections if c.topic == "/navigation/assessment"]
        records = [json.loads(reader.deserialize(raw, conns[0].msgtype).data)
                   for _, _, raw in reader.messages(connections=conns)]  # fmt: skip
        assert records[0]["kind"] == "submit"
        assert next(r["class"] for r in records if r["kind"] == "query") in ("clear", "caution")
        conns = [c for c in reader.connections if c.topic == "/navigation/costmap"]
        _, _, raw = next(iter(reader.messages(connections=conns)))
        grid = reader.deserialize(raw, conns[0].msgtype)
        assert grid.info.width == 150 and grid.info.height == 150
        assert grid.info.resolution == pytest.approx(0.2)


def test_unknown_method_and_fault(cfg: PivotConfig) -> None:
    sc = make_test_scenario("asphalt", 0)
    with pytest.raises(TrialError, match="unknown method"):
        run_trial(sc, "lidar-only", 0, cfg=cfg)
    with pytest.raises(TrialError, match="unknown fault"):
        run_trial(sc, "pivot", 0, cfg=cfg, fault="vlm-slow")


def test_looking_ahead_holds_less_than_stop_and_ask_on_the_same_grass(cfg: PivotConfig) -> None:
    """The look-ahead's purpose: the robot drives while answers are in flight, safely (the
    look-ahead alone: answer propagation and the descriptor cache off in both runs)."""
    waits = {}
    economy_off = ["navigation.propagate.enabled=false", "semantic.reuse.enabled=false"]
    for ahead in (0, 15):
        c = apply_overrides(cfg, [f"navigation.query_ahead_m={ahead}", *economy_off])
        runs = [run_trial(make_test_scenario("tall-grass", s), "pivot", s, cfg=c) for s in (0, 1)]
        for r in runs:
            m = r.metrics.segments["complete"]
            assert r.completed and r.collisions == [] and m.interventions == 0 and r.queries
        waits[ahead] = sum(r.vlm_wait_s for r in runs)
    assert waits[0] > 30.0  # stop-and-ask holds for every answer (median latency 10 s)
    assert waits[15] < 0.5 * waits[0]


def test_a_work_budget_makes_a_trial_the_same_on_a_slow_machine(
    cfg: PivotConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    # planner.budget_edges_per_ms counts the planner's budgets in edges: a PIVOT trial through
    # tall grass (queries, replans) is the same run when every look at the clock takes 20 ms,
    # where a wall-clock planner would get one chunk of edges per search.
    import time as time_mod

    work = apply_overrides(cfg, ["planner.budget_edges_per_ms=300"])
    first = run_trial(make_test_scenario("tall-grass", 0), "pivot", 0, cfg=work)
    real = time_mod.perf_counter
    start = real()
    calls = iter(range(10**9))
    monkeypatch.setattr(time_mod, "perf_counter", lambda: start + 0.02 * next(calls))
    slow = run_trial(make_test_scenario("tall-grass", 0), "pivot", 0, cfg=work)
    monkeypatch.setattr(time_mod, "perf_counter", real)
    assert first.queries and first.completed and slow.completed
    assert [q["region_id"] for q in slow.queries] == [q["region_id"] for q in first.queries]
    assert [q["tau"] for q in slow.queries] == [q["tau"] for q in first.queries]
    assert slow.ticks == first.ticks and slow.sim_time_s == first.sim_time_s
    np.testing.assert_array_equal(slow.track.p_m, first.track.p_m)
    assert [iv.start_m for iv in slow.interventions] == [iv.start_m for iv in first.interventions]
