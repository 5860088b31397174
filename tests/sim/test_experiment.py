"""Experiments: results.json, table.md and the route map from real trials; the full route (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.experiment import ExperimentError, build_scenario, run_experiment, write_outputs


@pytest.fixture(scope="module")
def cfg() -> PivotConfig:
    return apply_overrides(PivotConfig(), profile_overrides("fast"))


def test_experiment_outputs_on_a_short_scenario(cfg: PivotConfig, tmp_path) -> None:
    seen: list[tuple[int, float]] = []
    exp = run_experiment(
        cfg, trials=1, seed=0, workers=1, test_kind="tall-grass", progress=lambda j, p, n: seen.append((j, p))
    )
    doc = exp.results
    assert doc["trials"] == 1 and doc["vlm_queries"] >= 1
    # The results.json shape the issue fixes.
    assert {"route_m", "trials", "vlm_queries", "wall_s", "segments"} <= set(doc)
    method_keys = {
        "autonomy_mean", "autonomy_std", "interventions", "tp", "fp", "mdbi_m",
        "time_min_mean", "time_min_std", "collisions", "vlm_wait_s", "caution_s", "vlm_queries",
    }  # fmt: skip
    for name, block in doc["segments"].items():
        assert {"distance_m", "geometry", "pivot"} <= set(block), name
        assert method_keys <= set(block["geometry"]) and method_keys <= set(block["pivot"]), name
    seg = doc["segments"]["tall-grass"]
    assert seg["geometry"]["fp"] == 1 and seg["geometry"]["tp"] == 0
    assert seg["pivot"]["interventions"] == 0 and seg["pivot"]["mdbi_m"] is None
    assert seg["pivot"]["autonomy_mean"] == pytest.approx(100.0)
    assert (
        doc["segments"]["complete"]["pivot"]["autonomy_mean"]
        > doc["segments"]["complete"]["geometry"]["autonomy_mean"]
    )
    assert {j for j, _ in seen} == {0, 1}
    scenario = build_scenario(seed=0, segment="all", cfg_json=cfg.model_dump_json(), test_kind="tall-grass")
    paths = write_outputs(tmp_path, exp, scenario)
    assert json.loads(paths["results"].read_text()) == json.loads(json.dumps(doc))
    table = paths["table"].read_text()
    assert "| tall-grass | 40 | Geometry |" in table and "| Complete Route | 40 | Geometry |" in table
    assert paths["map"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_experiment_rejects_bad_arguments(cfg: PivotConfig) -> None:
    with pytest.raises(ExperimentError, match="unknown method"):
        run_experiment(cfg, methods=["lidar"], trials=1)
    with pytest.raises(ExperimentError, match="segment"):
        run_experiment(cfg, trials=1, segment="desert")
    with pytest.raises(ExperimentError, match="trials"):
        run_experiment(cfg, trials=0)


def test_openai_assessor_against_fake_server(cfg: PivotConfig, tmp_path) -> None:
    from fakevlm import GOOD_ANSWER, FakeVLM, Reply
    from pivot_nav.sim.scenario import make_test_scenario
    from pivot_nav.sim.trial import make_trial_assessor, run_trial

    with FakeVLM() as vlm:
        vlm.script(Reply.answer(GOOD_ANSWER))
        c = cfg.model_copy(deep=True)
        c.semantic.base_url = vlm.url
        c.semantic.api_key_env = "PIVOT_TEST_FAKE_KEY"
        c.semantic.cache_dir = str(tmp_path / "cache")  # a fresh answer cache: the server is asked
        import os

        os.environ["PIVOT_TEST_FAKE_KEY"] = "sk-test"
        sc = make_test_scenario("tall-grass", 0)
        r = run_trial(sc, "pivot", 0, cfg=c, assessor=make_trial_assessor(sc, c, name="openai"))
    # one request per query (a region seen much deeper is asked again once), five images each
    assert len(vlm.requests) == len(r.queries) >= 1 and all(len(q.images) == 5 for q in vlm.requests)
    q = r.queries[0]
    # tau 0.308: above the default clear threshold (0.246), at or below the no-go one (0.828).
    assert q["class"] == "caution" and not q["simulated"]
    assert q["tau"] == pytest.approx(0.37 * 0.4 + 0.34 * 0.3 + 0.29 * 0.2)
    assert r.completed and r.interventions == []


@pytest.mark.slow
def test_full_route_one_trial_per_method(cfg: PivotConfig) -> None:
    exp = run_experiment(cfg, trials=1, seed=0, workers=2)
    seg = exp.results["segments"]
    geo, piv = seg["complete"]["geometry"], seg["complete"]["pivot"]
    assert exp.results["vlm"] == "simulated"
    assert piv["autonomy_mean"] > geo["autonomy_mean"]
    # Tall grass is traversable: every geometry-only stop in the meadow is a false positive.
    assert seg["grass"]["geometry"]["fp"] > 0 and seg["grass"]["geometry"]["tp"] == 0
    for block in seg.values():
        for m in ("geometry", "pivot"):
            assert block[m]["tp"] + block[m]["fp"] == block[m]["interventions"]
    for t in exp.trials:
        assert not any(iv.collision and iv.true_positive for iv in t.interventions)
    # Nothing in the parking lot needs the VLM.
    assert (
        abs(seg["parking-lot"]["geometry"]["autonomy_mean"] - seg["parking-lot"]["pivot"]["autonomy_mean"])
        <= 1.0
    )


def test_many_seeds_one_world_each_with_a_csv_of_every_run(cfg: PivotConfig, tmp_path) -> None:
    import csv

    exp = run_experiment(cfg, methods=["geometry"], trials=2, seeds=[3, 5], workers=1, test_kind="door")
    doc = exp.results
    assert doc["seeds"] == [3, 5] and doc["trials"] == 4 and doc["trials_per_seed"] == 2
    assert doc["vlm"] == "none (geometry only)"
    # Where the time went: per trial and per tick, averaged over the four geometry runs.
    comp = doc["compute"]["geometry"]
    assert comp["trials"] == 4 and comp["ticks_mean"] == np.mean([t.ticks for t in exp.trials])
    assert set(comp["per_tick_ms"]) == {"scan", "costmap", "plan", "views", "assessor", "sim"}
    assert comp["per_tick_ms"]["scan"] > 0 and comp["per_tick_ms"]["views"] == 0
    assert comp["scans_mean"] > 0 and comp["wall_s_mean"] > 0
    assert [(j["scenario_seed"], j["seed"]) for j in exp.jobs] == [(3, 3), (3, 1003), (5, 5), (5, 1005)]
    scenario = build_scenario(seed=3, segment="all", cfg_json=cfg.model_dump_json(), test_kind="door")
    paths = write_outputs(tmp_path, exp, scenario)
    with paths["runs"].open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 2  # four runs, one segment plus the complete route
    assert {(r["seed"], r["trial"]) for r in rows} == {("3", "0"), ("3", "1"), ("5", "0"), ("5", "1")}
    # A closed door is really non-traversable: every geometry takeover there is a TP.
    assert all(r["tp"] == r["interventions"] and r["fp"] == "0" for r in rows)
    assert paths["table"].read_text().startswith("VLM: none (geometry only); world seeds 3, 5;")
    with pytest.raises(ExperimentError, match="seed"):
        run_experiment(cfg, seeds=[], trials=1)


def test_workers_share_a_built_world_through_the_runs_private_directory(tmp_path, monkeypatch) -> None:
    import contextlib
    from pathlib import Path

    import pivot_nav.sim.experiment as ex
    import pivot_nav.sim.scenario as scenario_pkg
    from pivot_nav.config import PivotConfig

    cfg_json = PivotConfig().model_dump_json()
    monkeypatch.setattr(ex, "_SCENARIOS", {})
    built = ex.build_scenario(seed=4, segment="parking-lot", cfg_json=cfg_json, share_dir=str(tmp_path))
    files = list(tmp_path.glob("world-*.pkl"))
    assert len(files) == 1 and not list(tmp_path.glob("*.tmp*"))

    def no_build(*_a, **_k):
        raise AssertionError("the shared world should have been read, not built")

    # Another worker: nothing cached in its process, the route builder unavailable.
    monkeypatch.setattr(ex, "_SCENARIOS", {})
    monkeypatch.setattr(scenario_pkg, "make_route", no_build)
    read = ex.build_scenario(seed=4, segment="parking-lot", cfg_json=cfg_json, share_dir=str(tmp_path))
    assert read is not built
    for k in ("ground_z", "ground_mat", "obj_top", "obj_mat"):
        np.testing.assert_array_equal(getattr(read.world, k), getattr(built.world, k))
    assert read.stoppers == built.stoppers and np.array_equal(read.taught_path, built.taught_path)
    # A damaged file is not trusted: the world is built again.
    files[0].write_bytes(b"not a pickle")
    monkeypatch.undo()  # the route builder back
    monkeypatch.setattr(ex, "_SCENARIOS", {})
    again = ex.build_scenario(seed=4, segment="parking-lot", cfg_json=cfg_json, share_dir=str(tmp_path))
    np.testing.assert_array_equal(again.world.obj_mat, built.world.obj_mat)
    # A run whose jobs each have their own world shares nothing.
    jobs = [{"scenario_seed": s, "segment": "all"} for s in (0, 1)]
    with contextlib.ExitStack() as stack:
        assert ex.share_worlds(jobs, stack) is jobs
        shared = ex.share_worlds([*jobs, {"scenario_seed": 0, "segment": "all"}], stack)
        d = shared[0]["share_dir"]
        assert all(j["share_dir"] == d for j in shared) and Path(d).is_dir()
    assert not Path(d).exists()


def test_route_map_labels_the_queries_that_matter_and_keeps_labels_apart() -> None:
    """A drive through brush asks every metre or two: every label would cover the others. The
    failed and no-go answers are labelled first, then caution and clear, each only where no
    label is within the gap; queries outside the panel get none."""
    from pivot_nav.sim.routemap import query_labels

    clear = [{"centroid": [float(x), 0.0], "class": "clear", "tau": 0.3} for x in range(0, 40, 1)]
    nogo = {"centroid": [20.5, 0.5], "class": "no-go", "tau": 0.9}
    failed = {"centroid": [30.2, 0.0], "class": "no-go", "failed": True}
    caution = {"centroid": [11.0, 0.0], "class": "caution", "tau": 0.6}
    far = {"centroid": [200.0, 0.0], "class": "no-go", "tau": 0.95}
    labels = query_labels([*clear, nogo, caution, failed, far], (0.0, 40.0, -5.0, 5.0), gap_m=6.0)
    assert labels[:3] == [failed, nogo, caution] and far not in labels
    xy = np.array([q["centroid"] for q in labels])
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(len(xy), 1)].min() >= 6.0
    assert 5 <= len(labels) <= 8  # about one per 6 m of the 40 m stretch
