"""Simulated VLM: it answers from the ROI's LiDAR returns; stoppers it sees are no-go, traversable
vegetation is clear or caution, what it was shown no return of it cannot name."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from pivot_nav import semantic
from pivot_nav.config import PivotConfig
from pivot_nav.sim.scenario import make_test_scenario
from pivot_nav.sim.teach import WindowScans
from pivot_nav.sim.vlm import (
    RoiReturns,
    SimAssessor,
    evidence_scores,
    material_scores,
    recognition_probability,
)

# Robot 3 m before the feature (at s = 20 m on a straight path along +x from the origin);
# ROI 1.5..4.5 m ahead, 3 m wide: 9 m^2, the feature covers a few per cent of it.
_POSE = (17.0, 0.0, 0.0)
_ROI = np.array([[1.5, -1.5], [4.5, -1.5], [4.5, 1.5], [1.5, 1.5]])


def _scan_query(sc, pose, roi_robot, cfg: PivotConfig | None = None) -> semantic.Query:
    """A query about ``roi_robot`` (robot frame at ``pose``) from a real simulated scan at ``pose``."""
    from pivot_nav.transforms import from_frame2d

    cfg = cfg or PivotConfig()
    path = np.asarray(sc.taught_path, dtype=np.float64)
    scans = WindowScans(sc.world, path, np.arange(len(path), dtype=np.float64), cfg, seed=0)
    return scans.query_from(pose, from_frame2d(roi_robot, pose))


def _classes(kind: str, *, queries: int = 200, seed: int = 0, **vlm: float) -> dict[str, int]:
    import pivot_nav.sim  # noqa: F401  (registers "sim")

    sc = make_test_scenario(kind, seed)
    cfg = PivotConfig()
    for k, v in vlm.items():
        setattr(cfg.sim.vlm, k, v)
    assessor = semantic.make_assessor("sim", cfg.semantic, world=sc.world, sim_cfg=cfg.sim, seed=seed)
    query = _scan_query(sc, _POSE, _ROI, cfg)
    out = {"clear": 0, "caution": 0, "no-go": 0}
    for _ in range(queries):
        a = assessor.assess(query)
        assert a.simulated and 0.0 <= min(a.power, a.vibration, a.slip) <= 1.0
        out[semantic.classify(semantic.fuse(a), cfg.semantic)] += 1
    return out


@pytest.mark.parametrize("kind", ["door", "branch", "manikin"])
def test_stoppers_in_the_roi_are_no_go(kind: str) -> None:
    sc = make_test_scenario(kind, 0)
    # The feature is a small share of the ROI: an area average would call it clear.
    world_roi = _ROI + np.array(_POSE[:2])
    mats = sc.world.material_at(sc.world.cell_centers_in(world_roi))
    share = float((~sc.world.materials.traversable[mats]).mean())
    assert 0.005 < share < 0.2, share
    assert not sc.is_traversable_region(world_roi)
    counts = _classes(kind)
    assert counts["no-go"] >= 190, counts


def test_stopper_miss_rate_lets_some_through() -> None:
    counts = _classes("door", stopper_miss_rate=0.5)
    assert 60 <= counts["no-go"] <= 140, counts


@pytest.mark.parametrize("kind", ["tall-grass", "brush"])
def test_traversable_vegetation_is_clear_or_caution(kind: str) -> None:
    counts = _classes(kind)
    assert counts["clear"] + counts["caution"] >= 180, counts


def _returns(counts: dict[str, int], world) -> RoiReturns:
    """Returns of the given materials scattered over a ROI 2-5 m ahead, on level ground."""
    ids = [np.full(n, world.materials.id(m), dtype=np.intp) for m, n in counts.items()]
    mid = np.concatenate(ids) if ids else np.zeros(0, dtype=np.intp)
    rng = np.random.default_rng(5)
    xyz = np.column_stack(
        [rng.uniform(2.0, 5.0, mid.size), rng.uniform(-1.0, 1.0, mid.size), np.zeros(mid.size)]
    )
    return RoiReturns(mid, xyz)


def test_a_stopper_with_no_return_in_the_roi_is_never_recognised() -> None:
    """The manikin stands under the ROI, but the returns shown are all concrete: never named."""
    sc = make_test_scenario("manikin", 0)
    cfg = PivotConfig().sim.vlm
    world_roi = _ROI + np.array(_POSE[:2])
    assert not sc.is_traversable_region(world_roi)  # the world holds a stopper there
    rng = np.random.default_rng(0)
    seen = _returns({"concrete": 400}, sc.world)
    answers = [evidence_scores(sc.world, seen, rng, cfg)[3] for _ in range(3000)]
    assert answers.count("concrete") >= 2800 and "manikin" not in answers
    # The assessor on a real scan that the grass hides the rock from: never "rock", and the
    # evidence says a stopper lay under the ROI with no return on it.
    sc = make_test_scenario("rock-in-grass", 0, length=34.0, feature_at=15.0)
    roi = np.array([[15.0, -2.0], [22.0, -2.0], [22.0, 2.0], [15.0, 2.0]])
    rock = sc.world.materials.id("rock")
    # Scans from 15-25 m before the grass: the first whose ROI returns hold none on the rock.
    starts = (-10.0, -7.5, -5.0, -2.5, 0.0)
    queries = [_scan_query(sc, (x, 0.0, 0.0), roi - np.array([x, 0.0])) for x in starts]
    hidden = [q for q in queries if not (RoiReturns.of(q).material == rock).any()]
    assert hidden, "the grass hid the rock from none of the scans"
    q = hidden[0]
    assert len(RoiReturns.of(q)) > 50
    a = SimAssessor(sc.world, PivotConfig().sim.vlm, seed=1)
    got = [a.assess(q) for _ in range(300)]
    assert all(x.evidence["stopper"] is None and x.evidence["answer"] != "rock" for x in got)
    assert all(x.evidence["hidden_stoppers"] == ["rock-0"] for x in got)
    assert all(semantic.classify(semantic.fuse(x), PivotConfig().semantic) != "no-go" for x in got)


def test_recognition_rises_with_evidence() -> None:
    sc = make_test_scenario("branch", 0)
    cfg = PivotConfig().sim.vlm
    rng = np.random.default_rng(11)
    k = cfg.stopper_evidence_points
    rates = []
    for n in (0, 1, 3, 10, 30):
        seen = _returns({"leaf-litter": 300, "fallen-branch": n}, sc.world)
        names = [evidence_scores(sc.world, seen, rng, cfg)[3] for _ in range(4000)]
        rate = names.count("fallen-branch") / len(names)
        rates.append(rate)
        assert abs(rate - (1.0 - np.exp(-n / k))) < 0.025, (n, rate)
    assert rates[0] == 0.0 and all(b > a for a, b in itertools.pairwise(rates))
    assert float(recognition_probability(0, k)) == 0.0
    # stopper_miss_rate on top: half of what is recognised is overlooked.
    cfg.stopper_miss_rate = 0.5
    seen = _returns({"leaf-litter": 300, "fallen-branch": 30}, sc.world)
    names = [evidence_scores(sc.world, seen, rng, cfg)[3] for _ in range(4000)]
    assert abs(names.count("fallen-branch") / 4000 - 0.5 * (1.0 - np.exp(-3.0))) < 0.025


def test_an_almost_empty_roi_is_no_go_never_clear() -> None:
    sc = make_test_scenario("tall-grass", 0)
    cfg = PivotConfig()
    rng = np.random.default_rng(2)
    for counts in ({}, {"short-grass": 1}, {"short-grass": 2}):
        ev: dict = {}
        p, v, s, name = evidence_scores(sc.world, _returns(counts, sc.world), rng, cfg.sim.vlm, evidence=ev)
        assert name == "no-evidence" and ev["answer"] == "no-evidence"
        a = semantic.Assessment(power=p, vibration=v, slip=s, reasoning="", raw="", model="m", latency_s=0.0)
        assert semantic.classify(semantic.fuse(a), cfg.semantic) == "no-go"
    assert (
        evidence_scores(sc.world, _returns({"short-grass": 3}, sc.world), rng, cfg.sim.vlm)[3]
        == "short-grass"
    )


def test_traversable_answer_is_the_return_weighted_mix() -> None:
    sc = make_test_scenario("tall-grass", 0)
    cfg = PivotConfig().sim.vlm
    cfg.noise, cfg.noise_relative, cfg.confusion_rate = 0.0, (0.0, 0.0, 0.0), 0.0
    table = material_scores(sc.world.materials)
    mats = sc.world.materials
    ev: dict = {}
    seen = _returns({"short-grass": 300, "tall-grass": 100}, sc.world)
    p, v, s, name = evidence_scores(sc.world, seen, np.random.default_rng(0), cfg, evidence=ev)
    want = (3 * table[mats.id("short-grass")] + table[mats.id("tall-grass")]) / 4
    assert (p, v, s) == pytest.approx(tuple(want)) and name == "short-grass"
    assert ev["returns"] == {"short-grass": 300, "tall-grass": 100} and ev["stopper"] is None


def test_uphill_grade_adds_to_power_and_slip() -> None:
    from pivot_nav.sim.world import WorldBuilder

    b = WorldBuilder((-10.0, -10.0, 10.0, 10.0), resolution=0.1, ground_material="asphalt")
    b.set_ground_height(lambda x, y: 0.1 * x)
    world = b.build()
    cfg = PivotConfig().sim.vlm
    cfg.noise, cfg.noise_relative, cfg.confusion_rate = 0.0, (0.0, 0.0, 0.0), 0.0
    rng = np.random.default_rng(0)
    # Ground returns on the plane the scan would show (robot frame at x = 0, heading +x).
    xy = rng.uniform(-1.0, 1.0, (300, 2)) + np.array([2.0, 0.0])
    ids = np.full(300, world.materials.id("asphalt"), dtype=np.intp)
    flat_ret = RoiReturns(ids, np.column_stack([xy, np.zeros(300)]))
    slope_ret = RoiReturns(ids, np.column_stack([xy, 0.1 * xy[:, 0]]))
    flat = evidence_scores(world, flat_ret, rng, cfg)
    up = evidence_scores(world, slope_ret, rng, cfg, heading=0.0, slope_slip_gain=0.5)
    down = evidence_scores(world, slope_ret, rng, cfg, heading=np.pi)
    assert up[0] - flat[0] == pytest.approx(0.1 / 0.28, abs=1e-3)
    assert up[2] - flat[2] == pytest.approx(0.5 * 0.1 / 0.35, abs=1e-3)
    assert up[1] == pytest.approx(flat[1])
    # Downhill: no grade resistance to pay, power clipped at zero, slip unchanged.
    assert down[0] == 0.0 and down[2] == pytest.approx(flat[2])


def test_error_field_has_unit_variance_and_a_correlation_length() -> None:
    from pivot_nav.sim.vlm import ErrorField

    field = ErrorField(seed=3, length_m=4.0)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-300.0, 300.0, (4000, 2))
    z = np.array([field.at(p) for p in pts])
    assert z.shape == (4000, ErrorField.CHANNELS)
    assert np.abs(z.mean(axis=0)).max() < 0.1 and np.abs(z.std(axis=0) - 1.0).max() < 0.1
    # Squared-exponential correlation: ~0.97 at 1 m, ~0.61 at one length, ~0 at four lengths.
    for d, lo, hi in ((1.0, 0.9, 1.0), (4.0, 0.45, 0.75), (16.0, -0.1, 0.1)):
        near = np.array([field.at(p + np.array([d, 0.0])) for p in pts])
        r = np.mean([np.corrcoef(z[:, c], near[:, c])[0, 1] for c in range(3)])
        assert lo <= r <= hi, (d, r)
    # Seeded: the same seed gives the same field, another seed another.
    assert np.allclose(ErrorField(seed=3, length_m=4.0).at((1.0, 2.0)), field.at((1.0, 2.0)))
    assert not np.allclose(ErrorField(seed=4, length_m=4.0).at((1.0, 2.0)), field.at((1.0, 2.0)))


def test_the_same_terrain_is_answered_with_the_same_error() -> None:
    """With the error field the noise belongs to the ground; with noise_length_m 0 to the draw."""
    import pivot_nav.sim  # noqa: F401  (registers "sim")

    sc = make_test_scenario("tall-grass", 0)
    answers = {}
    for length, noise in ((4.0, None), (0.0, None), (4.0, 0.0)):
        cfg = PivotConfig()
        cfg.sim.vlm.noise_length_m = length
        cfg.sim.vlm.noise = noise
        cfg.sim.vlm.confusion_rate = 0.0
        a = semantic.make_assessor("sim", cfg.semantic, world=sc.world, sim_cfg=cfg.sim, seed=0)
        q = _scan_query(sc, _POSE, _ROI, cfg)
        got = [a.assess(q) for _ in range(20)]
        answers[length, noise] = np.array([[x.power, x.vibration, x.slip] for x in got])
    assert np.ptp(answers[4.0, None], axis=0).max() == 0.0  # asked 20 times, answered alike
    assert np.ptp(answers[0.0, None], axis=0).max() > 0.02  # independent draws
    # The repeated answer still carries the score noise: it is not the noise-free one.
    assert np.abs(answers[4.0, None][0] - answers[4.0, 0.0][0]).max() > 0.005
