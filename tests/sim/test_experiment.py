"""``pivot sim``'s outputs: results.json, table.md, runs.csv and the route map from real trials; the
full route (slow)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pivot_nav.config import PivotConfig, apply_overrides
from pivot_nav.config.profiles import profile_overrides
from pivot_nav.sim.report import write_outputs
from pivot_nav.sim.runs import StudyError
from pivot_nav.sim.study import StudySpec, run_study


@pytest.fixture(scope="module")
def cfg() -> PivotConfig:
    return apply_overrides(PivotConfig(), profile_overrides("fast"))


def test_experiment_outputs_on_a_short_scenario(cfg: PivotConfig, tmp_path) -> None:
    seen: list[tuple[float, int]] = []
    res = run_study(
        cfg, StudySpec(seeds=(0,), segment="tall-grass"), progress=lambda d, n: seen.append((d, n))
    )
    doc = res.results()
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
    # Runs done of runs in all, growing within a run too (in this process), ending at 2 of 2.
    done = [d for d, _ in seen]
    assert done == sorted(done) and seen[-1] == (2, 2) and any(0 < d < 1 for d in done)
    paths = write_outputs(tmp_path, res)
    assert json.loads(paths["results"].read_text())["segments"] == json.loads(json.dumps(doc))["segments"]
    table = paths["table"].read_text()
    assert "| tall-grass | 40 | Geometry |" in table and "| Complete Route | 40 | Geometry |" in table
    assert paths["map"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_experiment_rejects_bad_arguments() -> None:
    with pytest.raises(StudyError, match="lidar"):
        StudySpec(methods=("lidar",))
    with pytest.raises(StudyError, match="segment"):
        StudySpec(segment="desert")
    with pytest.raises(StudyError, match="trials"):
        StudySpec(trials=0)
    with pytest.raises(StudyError, match="seed"):
        StudySpec(seeds=())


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
    # In this process: under `make test`'s two pytest workers a local cluster adds nothing but
    # two more processes, each compiling the kernels from a cold cache.
    res = run_study(cfg, StudySpec(seeds=(0,)))
    doc = res.results()
    seg = doc["segments"]
    geo, piv = seg["complete"]["geometry"], seg["complete"]["pivot"]
    assert doc["vlm"] == "simulated"
    assert piv["autonomy_mean"] > geo["autonomy_mean"]
    # Tall grass is traversable: every geometry-only stop in the meadow is a false positive.
    assert seg["grass"]["geometry"]["fp"] > 0 and seg["grass"]["geometry"]["tp"] == 0
    for block in seg.values():
        for m in ("geometry", "pivot"):
            assert block[m]["tp"] + block[m]["fp"] == block[m]["interventions"]
    for rec in res.records:
        assert not any(iv.collision and iv.true_positive for iv in rec.result.interventions)
    # Nothing in the parking lot needs the VLM.
    assert (
        abs(seg["parking-lot"]["geometry"]["autonomy_mean"] - seg["parking-lot"]["pivot"]["autonomy_mean"])
        <= 1.0
    )


def test_many_seeds_one_world_each_with_a_csv_of_every_run(cfg: PivotConfig, tmp_path) -> None:
    import csv

    res = run_study(cfg, StudySpec(seeds=(3, 5), methods=("geometry",), trials=2, segment="door"))
    doc = res.results()
    assert doc["seeds"] == [3, 5] and doc["trials"] == 4 and doc["trials_per_seed"] == 2
    assert doc["vlm"] == "none (geometry only)"
    # Where the time went: per trial and per tick, averaged over the four geometry runs.
    comp = doc["compute"]["geometry"]
    assert comp["trials"] == 4 and comp["ticks_mean"] == np.mean([r.result.ticks for r in res.records])
    assert set(comp["per_tick_ms"]) == {"scan", "costmap", "plan", "views", "assessor", "sim"}
    assert comp["per_tick_ms"]["scan"] > 0 and comp["per_tick_ms"]["views"] == 0
    assert comp["scans_mean"] > 0 and comp["wall_s_mean"] > 0
    jobs = [(r.job.world_seed, r.job.env_seed) for r in res.records]
    assert jobs == [(3, 3), (3, 1003), (5, 5), (5, 1005)]
    assert [r.result.seed for r in res.records] == [e for _, e in jobs]
    paths = write_outputs(tmp_path, res)
    with paths["runs"].open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 2  # four runs, one segment plus the complete route
    assert {(r["seed"], r["trial"]) for r in rows} == {("3", "0"), ("3", "1"), ("5", "0"), ("5", "1")}
    # A closed door is really non-traversable: every geometry takeover there is a TP.
    assert all(r["tp"] == r["interventions"] and r["fp"] == "0" and r["error"] == "" for r in rows)
    assert paths["table"].read_text().startswith("VLM: none (geometry only); world seeds 3, 5;")


def test_jobs_that_differ_only_in_the_vlm_share_a_world_and_two_are_kept(monkeypatch) -> None:
    import pivot_nav.sim.runs as runs

    monkeypatch.setattr(runs, "_SCENES", {})
    base = PivotConfig()
    door = runs.scene_of("door", 0, base)
    assert runs.scene_of("door", 0, apply_overrides(base, ["sim.vlm.stopper_miss_rate=0.5"])) is door
    assert runs.scene_of("door", 0, apply_overrides(base, ["semantic.caution_max_tau=0.9"])) is door
    finer = runs.scene_of("door", 0, apply_overrides(base, ["sim.cell_size=0.2"]))
    assert finer is not door and finer.world.resolution == pytest.approx(0.2)
    runs.scene_of("wall", 0, base)  # a third world: the first one built goes
    assert len(runs._SCENES) == 2 and runs.scene_of("door", 0, base) is not door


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
