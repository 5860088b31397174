"""A cleared region does not hide what appears inside it later (``navigation.reexamine_cleared``).

The scene: a band of tall grass across the path with a 0.45 m rock 3.5 m into it. From afar the
grass hides the rock; the grass is answered traversable. Lethal cells that a later scan shows inside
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
        # The grass was answered traversable first (clear or caution: tall grass sits near the
        # clear threshold), with no return on the rock...
        first = r.queries[0]
        assert first["class"] in ("clear", "caution") and "rock" not in first["evidence"]["returns"]
        # ...and the rock, once the scan shows it, stops the robot: a true positive at a no-go.
        stops = [iv for iv in r.interventions if not iv.collision]
        assert stops and all(iv.true_positive for iv in stops), (seed, r.interventions)
        assert any(q["class"] == "no-go" and q["evidence"]["stopper"] == "rock" for q in r.queries)
        # Every query record carries its evidence and why it was asked. The grass answers carried
        # over to more of the grass (propagation), but not to the rock: the rock's cells were
        # asked about, as new solid evidence or as cells beyond what an answer was shown.
        assert all(set(q["evidence"]) >= {"returns", "stopper", "hidden_stoppers"} for q in r.queries)
        assert r.metrics.segments["complete"].vlm_propagated >= 1
        carried = r.carried_over()  # the records (trials.json) and the route map show them
        assert (
            len([c for c in carried if c["kind"] == "propagate"])
            == r.metrics.segments["complete"].vlm_propagated
        )
        assert all(c["class"] in ("clear", "caution") and len(c["centroid"]) == 2 for c in carried)
        rock = [q for q in r.queries if q["evidence"]["stopper"] == "rock"]
        assert all(q["reexamines"] or "solid" in q["why"] or "beyond" in q["why"] for q in rock), rock


def test_without_reexamination_the_cleared_grass_hides_the_rock() -> None:
    """The same scene and seed with the rule off (and propagation, which stands on it): the old
    answer lifts the rock's cells."""
    r = _run(2, "navigation.reexamine_cleared=false", "navigation.propagate.enabled=false",
             "semantic.reuse.enabled=false")  # fmt: skip
    assert r.collisions
    assert not any(q["reexamines"] for q in r.queries)


def test_a_clear_answer_lifts_only_the_lethal_cells_it_saw() -> None:
    import numpy as np

    from pivot_nav.costmap import Costmap
    from pivot_nav.navigation import AssessmentRecord, revise_costmap
    from pivot_nav.navigation.revision import fresh_lethal

    cm = Costmap.empty(size_x=10.0, size_y=2.0, resolution=0.2, center=(5.0, 0.0), cost=0.2)
    then = [(0.1 + 0.2 * i, -0.1) for i in range(5)]  # lethal when asked: x 0-1 m
    later = [(3.1 + 0.2 * i, 0.1) for i in range(4)]  # lethal only on the later scan: x 3-3.8 m
    for x, y in then + later:
        i, j = cm.world_to_cell(np.array([[x, y]]))
        cm.lethal[i, j], cm.cost[i, j] = True, 1.0
    ys, xs = np.mgrid[-0.9:1.0:0.2, 0.1:5.0:0.2]
    rec = AssessmentRecord(
        region_id="r1", cls="clear", tau=0.3, cells_xy=np.column_stack([xs.ravel(), ys.ravel()]),
        resolution=0.2, polygon=np.array([[0.0, -1.0], [5.0, -1.0], [5.0, 1.0], [0.0, 1.0]]),
        lethal_then_xy=np.array(then),
    )  # fmt: skip
    assert int(fresh_lethal(cm, rec).sum()) == 4
    assert int(fresh_lethal(cm, rec, min_cells=5).sum()) == 0  # below the alignment tolerance
    out, _ = revise_costmap(cm, [rec], reexamine=True, reexamine_min_cells=3)
    lethal_xy = cm.cell_to_world(*np.nonzero(out.lethal))
    assert len(lethal_xy) == 4 and (lethal_xy[:, 0] > 3.0).all()  # the new cells stay lethal
    assert not revise_costmap(cm, [rec], reexamine=False)[0].lethal.any()  # the old rule lifts all
    # A cell one over from one seen lethal is the same obstacle on a shifted grid: not new.
    shifted = AssessmentRecord(
        region_id="r2", cls="clear", tau=0.3, cells_xy=rec.cells_xy, resolution=0.2, polygon=rec.polygon,
        lethal_then_xy=np.array(then + [(x + 0.2, y) for x, y in later]),
    )  # fmt: skip
    assert not revise_costmap(cm, [shifted], reexamine=True)[0].lethal.any()
    # A no-go answer keeps every lethal cell, new or not; a record without the snapshot is as before.
    nogo = AssessmentRecord(region_id="r3", cls="no-go", tau=0.9, cells_xy=rec.cells_xy, resolution=0.2,
                            polygon=rec.polygon, lethal_then_xy=np.array(then))  # fmt: skip
    assert revise_costmap(cm, [nogo], reexamine=True)[0].lethal.sum() == 9
    old = AssessmentRecord(region_id="r4", cls="clear", tau=0.3, cells_xy=rec.cells_xy, resolution=0.2,
                           polygon=rec.polygon)  # fmt: skip
    assert not revise_costmap(cm, [old], reexamine=True)[0].lethal.any()
