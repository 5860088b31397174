"""Simulated VLM: stoppers inside a ROI are no-go, traversable vegetation is clear or caution."""

from __future__ import annotations

import numpy as np
import pytest

from pivot_nav import semantic
from pivot_nav.config import PivotConfig
from pivot_nav.sim.scenario import make_test_scenario
from pivot_nav.sim.vlm import material_scores, region_scores

# Robot 3 m before the feature (at s = 20 m on a straight path along +x from the origin);
# ROI 1.5..4.5 m ahead, 3 m wide: 9 m^2, the feature covers a few per cent of it.
_POSE = (17.0, 0.0, 0.0)
_ROI = np.array([[1.5, -1.5], [4.5, -1.5], [4.5, 1.5], [1.5, 1.5]])


def _classes(kind: str, *, queries: int = 200, seed: int = 0, **vlm: float) -> dict[str, int]:
    import pivot_nav.sim  # noqa: F401  (registers "sim")
    from pivot_nav.cloud import PointCloud

    sc = make_test_scenario(kind, seed)
    cfg = PivotConfig()
    for k, v in vlm.items():
        setattr(cfg.sim.vlm, k, v)
    assessor = semantic.make_assessor("sim", cfg.semantic, world=sc.world, sim_cfg=cfg.sim, seed=seed)
    query = semantic.Query(cloud=PointCloud(xyz=np.zeros((4, 3), np.float32)), roi_polygon=_ROI, pose=_POSE)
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


def test_small_stopper_share_below_thresholds_is_ignored() -> None:
    sc = make_test_scenario("manikin", 0)
    cfg = PivotConfig().sim.vlm
    cfg.noise = 0.0
    cfg.noise_relative = (0.0, 0.0, 0.0)
    cfg.confusion_rate = 0.0
    rng = np.random.default_rng(0)
    roi = np.array([[19.5, -2.0], [22.0, -2.0], [22.0, 2.0], [19.5, 2.0]])
    p, v, s, material = region_scores(sc.world, roi, rng, cfg)
    assert material == "manikin" and min(p, v, s) > 0.95
    cfg.stopper_min_cells = 1000
    cfg.stopper_fraction = 0.5
    p, v, s, material = region_scores(sc.world, roi, rng, cfg)
    # Concrete under the ROI: the stopper is ignored, not averaged in.
    assert material == "concrete"
    assert (p, v, s) == pytest.approx(
        tuple(material_scores(sc.world.materials)[sc.world.materials.id("concrete")])
    )
    assert p == pytest.approx(0.015 / 0.28)


def test_uphill_grade_adds_to_power_and_slip() -> None:
    from pivot_nav.sim.world import WorldBuilder

    b = WorldBuilder((-10.0, -10.0, 10.0, 10.0), resolution=0.1, ground_material="asphalt")
    b.set_ground_height(lambda x, y: 0.1 * x)
    world = b.build()
    cfg = PivotConfig().sim.vlm
    cfg.noise, cfg.noise_relative, cfg.confusion_rate = 0.0, (0.0, 0.0, 0.0), 0.0
    roi = np.array([[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]])
    rng = np.random.default_rng(0)
    flat = region_scores(world, roi, rng, cfg)
    up = region_scores(world, roi, rng, cfg, heading=0.0, slope_slip_gain=0.5)
    down = region_scores(world, roi, rng, cfg, heading=np.pi)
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
    from pivot_nav.cloud import PointCloud

    sc = make_test_scenario("tall-grass", 0)
    answers = {}
    for length, noise in ((4.0, None), (0.0, None), (4.0, 0.0)):
        cfg = PivotConfig()
        cfg.sim.vlm.noise_length_m = length
        cfg.sim.vlm.noise = noise
        cfg.sim.vlm.confusion_rate = 0.0
        a = semantic.make_assessor("sim", cfg.semantic, world=sc.world, sim_cfg=cfg.sim, seed=0)
        q = semantic.Query(cloud=PointCloud(xyz=np.zeros((4, 3), np.float32)), roi_polygon=_ROI, pose=_POSE)
        got = [a.assess(q) for _ in range(20)]
        answers[length, noise] = np.array([[x.power, x.vibration, x.slip] for x in got])
    assert np.ptp(answers[4.0, None], axis=0).max() == 0.0  # asked 20 times, answered alike
    assert np.ptp(answers[0.0, None], axis=0).max() > 0.02  # independent draws
    # The repeated answer still carries the score noise: it is not the noise-free one.
    assert np.abs(answers[4.0, None][0] - answers[4.0, 0.0][0]).max() > 0.005
