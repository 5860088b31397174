"""A cleared region does not hide what appears inside it later (``navigation.reexamine_cleared``).

The scene: a band of tall grass across the path with a 0.45 m rock 3.5 m into it. From afar the
grass hides the rock; the grass is answered clear. Lethal cells that a later scan shows inside
that region, not lethal when it was asked, are not lifted by its answer: they are asked about,
and the robot stops at the rock (or is told no-go); it never drives over it.
"""

from __future__ import annotations

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.scenario import make_test_scenario
from pivot_nav.sim.trial import run_trial

_SPEED = ["navigation.cruise_speed=0.46", "navigation.caution_speed=0.25"]


def _run(seed: int, *sets: str):
    cfg = apply_overrides(PivotConfig(), [*profile_overrides("fast"), *_SPEED, *sets])
    sc = make_test_scenario("rock-in-grass", seed, length=34.0, feature_at=15.0)
    return run_trial(sc, "pivot", seed, cfg=cfg)


def test_a_rock_first_seen_inside_cleared_grass_is_never_driven_over() -> None:
    for seed in (0, 2):
        r = _run(seed)
        assert not r.collisions, (seed, r.collisions)
        # The grass was answered clear first, with no return on the rock...
        first = r.queries[0]
        assert first["class"] == "clear" and "rock" not in first["evidence"]["returns"]
        # ...and the rock, once the scan shows it, stops the robot: a true positive at a no-go.
        stops = [iv for iv in r.interventions if not iv.collision]
        assert stops and all(iv.true_positive for iv in stops), (seed, r.interventions)
        assert any(q["class"] == "no-go" and q["evidence"]["stopper"] == "rock" for q in r.queries)
        # Every query record carries its evidence; the re-examinations name the region they re-ask.
        assert all(set(q["evidence"]) >= {"returns", "stopper", "hidden_stoppers"} for q in r.queries)
        assert any(q["reexamines"] for q in r.queries)


def test_without_reexamination_the_cleared_grass_hides_the_rock() -> None:
    """The same scene and seed with the rule off: the old answer lifts the rock's cells."""
    r = _run(2, "navigation.reexamine_cleared=false")
    assert r.collisions
    assert not any(q["reexamines"] for q in r.queries)
