"""The simulated VLM in closed loop: ``--set sim.vlm.*`` and the trial seed reach it, its errors matter."""

from __future__ import annotations

import pytest

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.scenario import make_test_scenario
from pivot_nav.sim.trial import make_trial_assessor, run_trial

_SPEED = ["navigation.cruise_speed=0.46", "navigation.caution_speed=0.25"]


def _cfg(*sets: str) -> PivotConfig:
    return apply_overrides(PivotConfig(), [*profile_overrides("fast"), *_SPEED, *sets])


def _first_answer(kind: str, cfg: PivotConfig, seed: int) -> tuple[float, float, float, float]:
    # A short stretch: the answers are what this test is about, not the drive after them.
    sc = make_test_scenario(kind, 0, length=22.0, feature_at=10.0)
    r = run_trial(sc, "pivot", seed, cfg=cfg)
    assert r.queries, "the trial asked the VLM nothing"
    q = r.queries[0]
    s = q["scores"]
    return (float(s["power"]), float(s["vibration"]), float(s["slip"]), float(q["latency_s"]))


def test_set_sim_vlm_fields_and_the_trial_seed_change_closed_loop_answers() -> None:
    base = _first_answer("tall-grass", _cfg(), seed=3)
    # The trial seed reaches the simulated VLM: another seed, another noise draw.
    assert _first_answer("tall-grass", _cfg(), seed=4)[:3] != base[:3]
    # --set sim.vlm.noise=0 / confusion_rate=0: the noise-free answer, different from the default.
    clean = _first_answer("tall-grass", _cfg("sim.vlm.noise=0.0", "sim.vlm.confusion_rate=0.0"), seed=3)
    assert clean[:3] != base[:3]
    # --set sim.vlm.latency_s: the drawn latency follows the median; the answers do not move.
    slow = _first_answer("tall-grass", _cfg("sim.vlm.latency_s=40", "sim.vlm.latency_sigma=0"), seed=3)
    assert slow[3] == pytest.approx(40.0) and slow[:3] == base[:3]
    a = make_trial_assessor(
        make_test_scenario("tall-grass", 0), _cfg("sim.vlm.stopper_miss_rate=0.3"), seed=9
    )
    assert a.cfg.stopper_miss_rate == 0.3 and a.seed == 9


def test_a_false_stop_turns_traversable_grass_into_a_false_positive() -> None:
    sc = make_test_scenario("tall-grass", 0)
    ok = run_trial(sc, "pivot", 0, cfg=_cfg())
    stop = run_trial(sc, "pivot", 0, cfg=_cfg("sim.vlm.false_stop_rate=1.0"))
    assert ok.completed and not [iv for iv in ok.interventions if not iv.collision]
    assert stop.queries and all(q["class"] == "no-go" for q in stop.queries)
    assert stop.interventions and not any(iv.true_positive for iv in stop.interventions)
    assert stop.metrics.segments["complete"].fp >= 1


def test_a_missed_door_ends_in_a_collision_or_a_true_positive_never_a_tp_collision() -> None:
    # A closed door in a fence: there is no way around it.
    sc = make_test_scenario("door", 0)
    r = run_trial(sc, "pivot", 0, cfg=_cfg("sim.vlm.stopper_miss_rate=1.0"))
    seg = r.metrics.segments["complete"]
    # Told "clear", the robot drives on; either it hits the stopper (a safety failure, in its
    # own column) or it stops again on what it sees and the operator's takeover is necessary.
    assert r.collisions or seg.tp >= 1
    for iv in r.interventions:
        assert not (iv.collision and iv.true_positive)
    assert seg.collisions == len({c["p_m"] for c in r.collisions})
    assert seg.tp + seg.fp == seg.interventions
