"""``pivot assess``, the API-key hygiene of a whole run, parsing, fusion and the registry."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from fakevlm import GOOD_ANSWER, FakeVLM, Reply
from pivot_nav.cli.main import build_app
from pivot_nav.config import SemanticConfig
from pivot_nav.errors import ConfigError
from pivot_nav.semantic import (
    PAPER_WEIGHTS,
    Assessment,
    AssessmentError,
    CalibrationError,
    available_assessors,
    classify,
    fuse,
    load_weights,
    make_assessor,
    parse_answer,
    register_assessor,
)

KEY = "sk-test-CLILEAKCHECK-fedcba9876543210"
ROI = "2,-1.5;6,-1.5;6,1.5;2,1.5"
SMALL = [
    "--set",
    "semantic.render_width=256",
    "--set",
    "semantic.intensity_columns=256",
    "--set",
    "semantic.intensity_min_height=32",
]


@pytest.fixture
def cloud_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(3)
    xy = rng.uniform(-10, 10, size=(4000, 2))
    pts = np.column_stack([xy, -1.0 + 0.1 * np.sin(xy[:, 0]), rng.uniform(0, 300, 4000)]).astype(np.float32)
    p = tmp_path / "scan.npy"
    np.save(p, pts)
    return p


def invoke(args: list[str]) -> Any:
    return CliRunner().invoke(build_app(), args)


def test_dry_run_renders_and_sizes_without_sending(
    cloud_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    views = tmp_path / "views"
    res = invoke(
        ["assess", str(cloud_file), "--roi", ROI, "--dry-run", "--views-dir", str(views), "--json", *SMALL]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["dry_run"] is True
    assert len(out["image_bytes"]) == 5 and out["request_bytes"] > sum(out["image_bytes"])
    assert out["roi_points"] > 50
    assert sorted(p.name for p in views.iterdir()) == [
        "1_intensity.png",
        "2_intensity_roi.png",
        "3_top.png",
        "4_forward.png",
        "5_left.png",
    ]
    assert (Path(out["run_dir"]) / "request.json").is_file()


def test_assess_against_a_live_server_then_from_the_cache(
    cloud_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    record = tmp_path / "log" / "answers.jsonl"
    with FakeVLM() as vlm:
        args = [
            "assess",
            str(cloud_file),
            "--roi",
            ROI,
            "--base-url",
            vlm.url,
            "--cache-dir",
            str(tmp_path / "cache"),
            "--views-dir",
            str(tmp_path / "views"),
            "--set",
            f"semantic.record_path={record}",
            "--json",
            *SMALL,
        ]
        first = invoke(args)
        assert first.exit_code == 0, first.output
        a = json.loads(first.stdout)
        assert a["scores"] == {"power": 0.4, "vibration": 0.3, "slip": 0.2}
        assert a["tau"] == pytest.approx(0.37 * 0.4 + 0.34 * 0.3 + 0.29 * 0.2)
        # tau 0.308: above the default clear threshold (0.246), at or below the no-go one (0.828).
        assert a["class"] == "caution" and a["cached"] is False
        second = invoke(args)
        assert json.loads(second.stdout)["cached"] is True
        assert len(vlm.requests) == 1
        assert vlm.requests[0].headers["authorization"] == f"Bearer {KEY}"  # the key was used ...
        vlm.set_default(Reply.status(500))
        failed = invoke([*args, "--no-cache", "--retries", "0"])
        assert failed.exit_code == 3
        assert json.loads(failed.stdout)["error"]["type"] == "AssessmentError"
    # ... and it is in no file the runs wrote: run dirs, cache, recordings, views.
    written = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(written) > 15
    for p in written:
        assert KEY.encode() not in p.read_bytes(), p


def test_calibration_weights_change_tau(
    cloud_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    cal = tmp_path / "calibration.yaml"
    cal.write_text("weights: {power: 1.0, vibration: 0.0, slip: 0.0}\nr: {power: 0.9}\n")
    with FakeVLM(default=Reply.answer({**GOOD_ANSWER, "power consumption score": 0.9})) as vlm:
        res = invoke(
            [
                *("assess", str(cloud_file), "--roi", ROI, "--base-url", vlm.url, "--no-cache"),
                *("--calibration", str(cal), "--json", *SMALL),
            ]
        )
    out = json.loads(res.stdout)
    assert out["tau"] == pytest.approx(0.9) and out["class"] == "no-go"


def test_bad_input_exits_2(cloud_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert invoke(["assess", str(cloud_file), "--roi", "1,2;3,4", "--dry-run"]).exit_code == 2
    assert invoke(["assess", str(cloud_file), "--roi", "a,b;c,d;e,f", "--dry-run"]).exit_code == 2
    assert invoke(["assess", str(tmp_path / "none.npy"), "--roi", ROI, "--dry-run"]).exit_code == 2
    argv = ["assess", str(cloud_file), "--roi", ROI, "--api", "soap", "--dry-run", "--json"]
    res = CliRunner().invoke(build_app(), argv, env={"COLUMNS": "300"})
    assert res.exit_code == 2 and "'soap' is not one of 'responses', 'chat'" in res.output  # the parser's
    res = invoke(
        ["assess", str(cloud_file), "--roi", ROI, "--set", "semantic.api=soap", "--dry-run", "--json"]
    )
    assert res.exit_code == 2 and json.loads(res.stdout)["error"]["type"] == "ConfigError"
    # The simulated VLM needs a simulated world; a recorded scan has none.
    res = invoke(["assess", str(cloud_file), "--roi", ROI, "--assessor", "sim", "--json"])
    err = json.loads(res.stdout)["error"]
    assert res.exit_code == 2 and err["type"] == "ConfigError" and "openai or replay" in err["message"]


# --- parsing, fusion, registry ----------------------------------------------------------


def test_parse_answer_known_values() -> None:
    text = json.dumps({**GOOD_ANSWER, "extra": 1})
    assert parse_answer(text) == (0.4, 0.3, 0.2, GOOD_ANSWER["reasoning"])
    assert parse_answer("```\n" + text + "\n```")[0] == 0.4
    assert parse_answer(json.dumps({**GOOD_ANSWER, "vibration score": 1}))[1] == 1.0
    for bad in ["", "[]", '{"vibration score": "0.3"}', json.dumps({**GOOD_ANSWER, "reasoning": 3})]:
        with pytest.raises(AssessmentError):
            parse_answer(bad)
    with pytest.raises(AssessmentError):
        parse_answer(json.dumps({**GOOD_ANSWER, "wheel slip score": -0.01}))
    with pytest.raises(AssessmentError):
        parse_answer("Here you go: " + text)


def test_fuse_and_classify() -> None:
    a = Assessment(power=1.0, vibration=0.0, slip=0.0, reasoning="", raw="", model="m", latency_s=0)
    assert fuse(a) == pytest.approx(0.37)
    b = Assessment(power=0.5, vibration=0.5, slip=0.5, reasoning="", raw="", model="m", latency_s=0)
    assert fuse(b) == pytest.approx(0.5)
    assert fuse(a, (2.0, 1.0, 1.0)) == pytest.approx(0.5)  # weights are normalised
    assert PAPER_WEIGHTS == (0.37, 0.34, 0.29)
    cfg = SemanticConfig(clear_max_tau=0.4, caution_max_tau=0.6)
    assert [classify(t, cfg) for t in (0.0, 0.4, 0.41, 0.6, 0.61, float("nan"))] == [
        "clear",
        "clear",
        "caution",
        "caution",
        "no-go",
        "no-go",
    ]
    with pytest.raises(CalibrationError):
        fuse(a, (-1.0, 1.0, 1.0))
    with pytest.raises(AssessmentError):
        Assessment(power=1.2, vibration=0, slip=0, reasoning="", raw="", model="m", latency_s=0)


def test_load_weights(tmp_path: Path) -> None:
    p = tmp_path / "cal.yaml"
    p.write_text("weights:\n  power: 0.5\n  vibration: 0.3\n  slip: 0.2\nn: 40\n")
    assert load_weights(p) == (0.5, 0.3, 0.2)
    p.write_text("r: 0.5\n")
    with pytest.raises(CalibrationError, match="weights"):
        load_weights(p)
    with pytest.raises(CalibrationError, match="does not exist"):
        load_weights(tmp_path / "missing.yaml")


def test_registry_takes_backends_with_kwargs() -> None:
    assert {"openai", "replay"} <= set(available_assessors())

    class Stub:
        name = "stub"
        simulated = True

        def __init__(self, cfg: SemanticConfig, world: object) -> None:
            self.cfg, self.world = cfg, world

        def assess(self, query: Any) -> Assessment:
            raise AssessmentError("stub")

    register_assessor("stub-test", lambda cfg, **kw: Stub(cfg, **kw))
    made = make_assessor("stub-test", SemanticConfig(model="x"), world="W")
    assert isinstance(made, Stub) and made.world == "W" and made.cfg.model == "x"
    if "sim" not in available_assessors():
        with pytest.raises(ConfigError, match=r"pivot_nav\.sim"):
            make_assessor("sim", SemanticConfig())
    with pytest.raises(ConfigError, match="available"):
        make_assessor("nope", SemanticConfig())
