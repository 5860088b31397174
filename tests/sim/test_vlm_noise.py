"""The simulated VLM's score noise, solved for the R^2 its window predictions have over a route."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app
from pivot_nav.config import ConfigError, PivotConfig, load_config
from pivot_nav.config.sim import DEFAULT_SCORE_NOISE, PAPER_SCORE_R2
from pivot_nav.sim.scenario import make_route
from pivot_nav.sim.teach import teach_predictions
from pivot_nav.sim.vlm_noise import (
    RouteParts,
    _resampled,
    noise_for_r2,
    route_parts,
    route_predictions,
    route_r2,
)


def _synthetic(n: int = 4000, seed: int = 0) -> RouteParts:
    rng = np.random.default_rng(seed)
    truth = rng.uniform(0.2, 0.8, (n, 3))
    return RouteParts(truth=truth, base=truth.copy(), z=rng.standard_normal((n, 3)))


def test_noise_for_r2_gives_the_target_r2_and_the_closed_form_without_clipping() -> None:
    parts = _synthetic()
    sigma = noise_for_r2(parts, (0.8, 0.6, 0.4))
    assert np.allclose(route_r2(parts, sigma), (0.8, 0.6, 0.4), atol=2e-3)
    # Away from the clip at 0 and 1 the answer is the formula sd(true) sqrt(1/R^2 - 1).
    sd = parts.truth.std(axis=0)
    formula = sd * np.sqrt(1.0 / np.array([0.8, 0.6, 0.4]) - 1.0)
    assert np.allclose(sigma, formula, rtol=0.08), (sigma, formula)
    # R^2 falls as the noise grows.
    r = [route_r2(parts, (s, s, s))[0] for s in (0.0, 0.05, 0.1, 0.2)]
    assert r[0] == pytest.approx(1.0) and all(a > b for a, b in itertools.pairwise(r))


def test_a_target_the_confusions_already_miss_gets_no_noise() -> None:
    parts = _synthetic()
    confused = parts.base.copy()
    confused[::3] = 1.0 - confused[::3]  # a third of the answers describe other terrain
    parts = RouteParts(truth=parts.truth, base=confused, z=parts.z)
    base_r2 = route_r2(parts, (0.0, 0.0, 0.0))
    assert np.all(base_r2 < 0.5)
    sigma = noise_for_r2(parts, (0.9, 0.9, base_r2[2] / 2))
    assert sigma[0] == 0.0 and sigma[1] == 0.0 and sigma[2] > 0
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        noise_for_r2(parts, (0.0, 0.5, 0.5))
    with pytest.raises(ValueError, match="at least 3 windows"):
        noise_for_r2(
            RouteParts(truth=np.zeros((2, 3)), base=np.zeros((2, 3)), z=np.zeros((2, 3))), (0.5,) * 3
        )


def test_route_parts_take_the_teach_answers_apart_exactly() -> None:
    """The parts give the answers teach_predictions gives, noise and confusions included."""
    cfg = PivotConfig()
    sc = make_route(3, "woods", cfg)
    parts = route_parts(sc, cfg, seed=3)
    traj, dist = _resampled(np.asarray(sc.taught_path, dtype=np.float64))
    answers = np.array([row[1:] for row in teach_predictions(sc.teach_world(), traj, dist, cfg, seed=3)])
    # Windows the scan before them shows (almost) nothing of are answered no-go (no evidence)
    # and left out, as stoppers are: a few behind dense brush or a bend, never more.
    blind = answers.min(axis=1) > 0.85
    assert 0 <= parts.skipped == int(blind.sum()) <= 0.05 * answers.shape[0]
    assert parts.windows == int((~blind).sum()) > 100
    assert np.allclose(route_predictions(parts, cfg.sim.vlm.noise_per_score), answers[~blind], atol=1e-12)
    # Noise-free, unconfused answers are the truth.
    clean = cfg.model_copy(deep=True)
    clean.sim.vlm.noise = 0.0
    clean.sim.vlm.confusion_rate = 0.0
    truth = np.array([row[1:] for row in teach_predictions(sc.teach_world(), traj, dist, clean, seed=3)])
    assert np.allclose(parts.truth, truth[~blind], atol=1e-12)
    # Some answers are confusions: their base is not the truth.
    assert 0 < int(np.any(parts.base != parts.truth, axis=1).sum()) < parts.windows // 4


def _route_parts_of(seed: int) -> RouteParts:
    cfg = PivotConfig()
    return route_parts(make_route(seed, "all", cfg), cfg, seed=seed)


@pytest.mark.slow
def test_the_default_noise_gives_the_papers_r2_over_the_route() -> None:
    """The default is what `pivot vlm-noise --seeds 0-9` derives (re-derive it when this fails)."""
    cfg = PivotConfig()
    assert tuple(cfg.sim.vlm.score_r2) == PAPER_SCORE_R2
    assert cfg.sim.vlm.noise_per_score == DEFAULT_SCORE_NOISE
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # Ten worlds, each on its own: two processes halve the test's time on two cores.
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        parts = RouteParts.concat(list(pool.map(_route_parts_of, range(10))))
    assert parts.windows > 6000
    r2 = route_r2(parts, DEFAULT_SCORE_NOISE)
    assert np.allclose(r2, PAPER_SCORE_R2, atol=3e-3), r2
    # The materials-spread formula (noise null) errs much noisier on vibration and slip.
    from pivot_nav.sim.vlm import score_noise

    formula_cfg = cfg.sim.vlm.model_copy(update={"noise": None})
    formula = score_noise(formula_cfg, make_route(0, "all", cfg).teach_world().materials, mass=cfg.robot.mass)
    r2_formula = route_r2(parts, formula)
    assert r2_formula[1] < PAPER_SCORE_R2[1] - 0.1 and r2_formula[2] < PAPER_SCORE_R2[2] - 0.2, r2_formula


def test_another_r2_with_the_default_noise_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"sim\.vlm\.noise"):
        load_config(None, ["sim.vlm.score_r2=[0.5,0.5,0.5]"])
    cfg = load_config(None, ["sim.vlm.score_r2=[0.5,0.5,0.5]", "sim.vlm.noise=null"])
    assert cfg.sim.vlm.noise is None and cfg.sim.vlm.score_r2 == (0.5, 0.5, 0.5)
    cfg = load_config(None, ["sim.vlm.score_r2=[0.5,0.5,0.5]", "sim.vlm.noise=[0.2,0.2,0.2]"])
    assert cfg.sim.vlm.noise_per_score == (0.2, 0.2, 0.2)


def test_cli_vlm_noise_solves_checks_and_writes(tmp_path: Path) -> None:
    runner = CliRunner()
    app = build_app()
    out = tmp_path / "vn"
    r = runner.invoke(
        app,
        [
            "vlm-noise",
            "--r2",
            "0.6,0.5,0.4",
            "--seeds",
            "0",
            "--check",
            "1",
            "--segment",
            "woods",
            "--json",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    assert res == json.loads((out / "noise.json").read_text())
    assert res["target_r2"] == [0.6, 0.5, 0.4] and res["seeds"] == [0] and res["windows"] > 100
    for k in range(3):
        if res["noise"][k] > 0:
            assert res["r2"][k] == pytest.approx(res["target_r2"][k], abs=2e-3)
        else:
            assert any(("power", "vibration", "slip")[k] in n for n in res["notes"])
    assert res["check"]["seeds"] == [1] and len(res["check"]["r2"]) == 3
    assert res["configured_noise"] == pytest.approx(list(DEFAULT_SCORE_NOISE), abs=1e-4)
    assert (out / "config.yaml").exists()
    bad = runner.invoke(
        app, ["vlm-noise", "--r2", "0.6,1.5,0.4", "--seeds", "0", "--out", str(tmp_path / "b")]
    )
    assert bad.exit_code == 2 and "(0, 1]" in bad.output
    bad = runner.invoke(app, ["vlm-noise", "--seeds", "0", "--segment", "moon", "--out", str(tmp_path / "c")])
    assert bad.exit_code == 2 and "moon" in bad.output
