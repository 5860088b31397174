"""The openai and replay assessors against a real OpenAI-compatible server on 127.0.0.1."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fakevlm import GOOD_ANSWER, FakeVLM, Reply
from pivot_nav.cloud import PointCloud
from pivot_nav.config import SemanticConfig
from pivot_nav.errors import ConfigError
from pivot_nav.semantic import (
    AnswerCache,
    AssessmentError,
    AssessorTimeout,
    OpenAIAssessor,
    Query,
    RateLimiter,
    ReplayAssessor,
    assess_batch,
    make_assessor,
)

KEY = "sk-test-PIVOTLEAKCHECK-0123456789abcdef"

PAPER_PROMPT = (
    "Role. You are an expert in analyzing terrain traversability for robot navigation.\n"
    "Inputs. You are given five images: (1) a raw Ouster LiDAR-intensity image; (2) a LiDAR-intensity "
    "image with a cyan-masked region of interest; and (3-5) three renderings of the 3D LiDAR point "
    "cloud. The cyan mask in image 2 and the cyan points in images 3-5 correspond to the same region "
    "of interest, which should be the focus of the assessment. In the point-cloud renderings, the axes "
    "indicate the robot pose (red=+x forward, green=+y left, and blue=+z upward).\n"
    "Task. Given an unmodified Clearpath Warthog, assign three scores from 0 to 1 that summarize the "
    "expected vibration, power consumption, and wheel slip in the region of interest; a higher score "
    "indicates greater expected vibration, power consumption, and wheel slip. Provide a brief reason. "
    "Do not write code or perform numerical image analysis; base the assessment only on the visual "
    "and spatial properties of the images.\n"
    'Output. Respond using strict JSON only in the form {"vibration score": 0.0, "power consumption '
    'score": 0.0, "wheel slip score": 0.0, "reasoning": "short explanation"}.'
)


def scan(seed: int = 0, n: int = 3000) -> PointCloud:
    """A small unorganised scan: a ground disc with a bump ahead."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-10, 10, size=(n, 2))
    z = -1.0 + 0.5 * np.exp(-((xy[:, 0] - 4) ** 2 + xy[:, 1] ** 2))
    return PointCloud.from_columns(np.column_stack([xy, z]), intensity=rng.uniform(0, 500, n))


def query(seed: int = 0) -> Query:
    return Query(scan(seed), roi_polygon=np.array([[2.0, -1.5], [6.0, -1.5], [6.0, 1.5], [2.0, 1.5]]))


class Clock:
    """A fake monotonic clock that ``sleep`` advances (no real waiting)."""

    def __init__(self) -> None:
        self.t = 1000.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.t += s


@pytest.fixture
def vlm() -> Any:
    with FakeVLM() as server:
        yield server


@pytest.fixture(autouse=True)
def api_key(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENAI_API_KEY", KEY)


def cfg_for(vlm: FakeVLM, tmp_path: Path, **kw: Any) -> SemanticConfig:
    base: dict[str, Any] = {
        "base_url": vlm.url,
        "timeout_s": 2.0,
        "retries": 2,
        "cache": False,
        "cache_dir": str(tmp_path / "cache"),
        "render_width": 256,
        "intensity_rings": 32,
        "intensity_columns": 256,
        "intensity_min_height": 32,
    }
    base.update(kw)
    return SemanticConfig(**base)


@pytest.mark.parametrize("api", ["responses", "chat"])
def test_request_holds_the_prompt_and_five_images_only(vlm: FakeVLM, tmp_path: Path, api: str) -> None:
    cfg = cfg_for(vlm, tmp_path, api=api)
    a = OpenAIAssessor(cfg).assess(query())
    assert len(vlm.requests) == 1
    req = vlm.requests[0]
    assert req.path == ("/v1/responses" if api == "responses" else "/v1/chat/completions")
    assert len(req.messages) == 1 and req.messages[0]["role"] == "user"  # no history
    assert req.texts == [PAPER_PROMPT]
    assert len(req.images) == 5
    assert all(uri.startswith("data:image/png;base64,") for uri in req.images)
    assert req.headers.get("authorization") == f"Bearer {KEY}"
    assert (a.power, a.vibration, a.slip) == (0.4, 0.3, 0.2)
    assert a.reasoning == GOOD_ANSWER["reasoning"]
    assert a.request_id == "req_fake_1"
    assert a.attempts == 1 and not a.cached and not a.simulated
    assert a.usage["total_tokens"] == 1560
    assert a.model == "gpt-5"


def test_platform_and_sensor_come_from_config(vlm: FakeVLM, tmp_path: Path) -> None:
    cfg = cfg_for(vlm, tmp_path, platform="a Clearpath Husky", sensor="Velodyne")
    OpenAIAssessor(cfg).assess(query())
    text = vlm.requests[0].texts[0]
    assert text == PAPER_PROMPT.replace("an unmodified Clearpath Warthog", "a Clearpath Husky").replace(
        "Ouster", "Velodyne"
    )


def test_fenced_json_parses(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.script(Reply.answer("```json\n" + json.dumps(GOOD_ANSWER) + "\n```"))
    a = OpenAIAssessor(cfg_for(vlm, tmp_path)).assess(query())
    assert a.scores == {"power": 0.4, "vibration": 0.3, "slip": 0.2}


BAD_ANSWERS = {
    "missing key": json.dumps({k: v for k, v in GOOD_ANSWER.items() if k != "wheel slip score"}),
    "value 1.7": json.dumps({**GOOD_ANSWER, "vibration score": 1.7}),
    "string NaN": json.dumps({**GOOD_ANSWER, "power consumption score": "NaN"}),
    "bare NaN": json.dumps(GOOD_ANSWER).replace("0.4", "NaN"),
    "text refusal": "I'm sorry, but I can't assess this terrain.",
    "boolean": json.dumps({**GOOD_ANSWER, "wheel slip score": True}),
}


@pytest.mark.parametrize("api", ["responses", "chat"])
@pytest.mark.parametrize("case", sorted(BAD_ANSWERS))
def test_invalid_answers_raise_with_raw_text(vlm: FakeVLM, tmp_path: Path, case: str, api: str) -> None:
    vlm.script(Reply.answer(BAD_ANSWERS[case]))
    with pytest.raises(AssessmentError) as err:
        OpenAIAssessor(cfg_for(vlm, tmp_path, api=api)).assess(query())
    assert err.value.raw == BAD_ANSWERS[case]
    assert not isinstance(err.value, AssessorTimeout)
    assert len(vlm.requests) == 1  # a bad answer is not retried


@pytest.mark.parametrize("api", ["responses", "chat"])
def test_structured_refusal_is_rejected(vlm: FakeVLM, tmp_path: Path, api: str) -> None:
    vlm.script(Reply.refuse("I can't help with that."))
    with pytest.raises(AssessmentError, match="refused") as err:
        OpenAIAssessor(cfg_for(vlm, tmp_path, api=api)).assess(query())
    assert err.value.raw == "I can't help with that."


def test_html_pages_are_rejected(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.script(Reply.html(200))
    with pytest.raises(AssessmentError, match="HTML") as err:
        OpenAIAssessor(cfg_for(vlm, tmp_path)).assess(query())
    assert err.value.raw is not None and "<html>" in err.value.raw
    clock = Clock()
    vlm.requests.clear()
    vlm.script(Reply.html(502), Reply.html(502), Reply.html(502))
    with pytest.raises(AssessmentError, match="HTTP 502") as err:
        OpenAIAssessor(cfg_for(vlm, tmp_path), sleep=clock.sleep, clock=clock).assess(query())
    assert err.value.attempts == 3 and len(vlm.requests) == 3


def test_429_with_retry_after_then_success(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.script(Reply.status(429, headers={"Retry-After": "0.25"}), Reply.answer(GOOD_ANSWER))
    clock = Clock()
    a = OpenAIAssessor(cfg_for(vlm, tmp_path), sleep=clock.sleep, clock=clock).assess(query())
    assert a.attempts == 2 and len(vlm.requests) == 2
    assert clock.sleeps == [0.25]


def test_three_500s_give_up_after_the_configured_retries(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.set_default(Reply.status(500))
    clock = Clock()
    cfg = cfg_for(vlm, tmp_path, retries=2, backoff_base_s=1.0, seed=7)
    with pytest.raises(AssessmentError, match="HTTP 500") as err:
        OpenAIAssessor(cfg, sleep=clock.sleep, clock=clock).assess(query())
    assert not isinstance(err.value, AssessorTimeout)
    assert err.value.attempts == 3 and len(vlm.requests) == 3
    # Exponential backoff with jitter in [0.5, 1): 1 s then 2 s nominal, seeded.
    assert len(clock.sleeps) == 2
    assert 0.5 <= clock.sleeps[0] < 1.0 and 1.0 <= clock.sleeps[1] < 2.0
    again = Clock()
    with pytest.raises(AssessmentError):
        OpenAIAssessor(cfg, sleep=again.sleep, clock=again).assess(query())
    assert again.sleeps == clock.sleeps  # same seed, same jitter


def test_deadline_stops_retries_with_a_timeout(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.set_default(Reply.status(503))
    clock = Clock()
    cfg = cfg_for(vlm, tmp_path, retries=10, backoff_base_s=2.0, deadline_s=5.0)
    with pytest.raises(AssessorTimeout, match="deadline"):
        OpenAIAssessor(cfg, sleep=clock.sleep, clock=clock).assess(query())
    assert sum(clock.sleeps) < 5.0
    assert len(vlm.requests) == len(clock.sleeps) + 1


def test_slow_reply_times_out_long_before_the_reply(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.script(Reply.answer(GOOD_ANSWER, delay_s=5.0))
    assessor = OpenAIAssessor(cfg_for(vlm, tmp_path, timeout_s=0.4, retries=0))
    req = assessor.prepare(query())
    t0 = time.monotonic()
    with pytest.raises(AssessorTimeout) as err:
        assessor.assess_prepared(req)
    elapsed = time.monotonic() - t0
    # Within three timeouts (a loaded machine schedules the client late), far below the 5 s reply.
    assert 0.4 <= elapsed < 3 * 0.4
    assert err.value.attempts == 1


def test_connection_refused_is_an_assessment_error(tmp_path: Path) -> None:
    cfg = SemanticConfig(base_url="http://127.0.0.1:9/v1", retries=0, cache=False, render_width=128)
    with pytest.raises(AssessmentError, match="cannot connect"):
        OpenAIAssessor(cfg).assess(query())


def test_second_identical_query_is_a_cache_hit(vlm: FakeVLM, tmp_path: Path) -> None:
    cfg = cfg_for(vlm, tmp_path, cache=True)
    first = OpenAIAssessor(cfg).assess(query())
    second = OpenAIAssessor(cfg).assess(query())
    assert len(vlm.requests) == 1
    assert second.cached and not first.cached
    assert second.scores == first.scores and second.request_id == first.request_id
    assert AnswerCache(tmp_path / "cache").get(first.request_hash or "") is not None
    # A different model is a different request.
    OpenAIAssessor(cfg_for(vlm, tmp_path, cache=True, model="other")).assess(query())
    assert len(vlm.requests) == 2
    # No cache: always sent.
    OpenAIAssessor(cfg_for(vlm, tmp_path, cache=False)).assess(query())
    assert len(vlm.requests) == 3


def test_missing_key_without_base_url_is_a_config_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENAI_API_KEY")
    with pytest.raises(ConfigError, match="OPENAI_API_KEY"):
        make_assessor("openai", SemanticConfig())
    monkeypatch.setenv("MY_VLM_KEY", KEY)
    a = make_assessor("openai", SemanticConfig(api_key_env="MY_VLM_KEY"))
    assert KEY not in repr(a)


def test_record_then_replay_without_http(vlm: FakeVLM, tmp_path: Path) -> None:
    rec = tmp_path / "answers.jsonl"
    cfg = cfg_for(vlm, tmp_path, record_path=str(rec))
    live = [OpenAIAssessor(cfg).assess(query(seed)) for seed in (1, 2)]
    assert len(rec.read_text().splitlines()) == 2
    n = len(vlm.requests)
    replay = make_assessor("replay", cfg_for(vlm, tmp_path, replay_path=str(rec)))
    assert isinstance(replay, ReplayAssessor)
    again = [replay.assess(query(seed)) for seed in (1, 2)]
    assert [a.scores for a in again] == [a.scores for a in live]
    assert len(vlm.requests) == n
    with pytest.raises(AssessmentError, match="no recorded answer"):
        replay.assess(query(3))


def test_batch_respects_concurrency(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.set_default(Reply.answer(GOOD_ANSWER, delay_s=0.15))
    vlm.script(Reply.answer(BAD_ANSWERS["value 1.7"], delay_s=0.15))
    cfg = cfg_for(vlm, tmp_path, concurrency=3)
    queries = [query(seed) for seed in range(9)]
    out = assess_batch(OpenAIAssessor(cfg), queries)
    assert len(out) == 9 and len(vlm.requests) == 9
    assert sum(isinstance(r, AssessmentError) for r in out) == 1
    assert sum(getattr(r, "power", None) == 0.4 for r in out) == 8
    assert vlm.max_in_flight == 3


def test_batch_with_a_thread_backed_assessor(tmp_path: Path) -> None:
    class Fixed:
        name = "fixed"
        simulated = True

        def assess(self, q: Query) -> Any:
            from pivot_nav.semantic import Assessment

            return Assessment(0.1, 0.2, 0.3, "r", "{}", "fixed (simulated)", 0.0, simulated=True)

    out = assess_batch(Fixed(), [query(s) for s in range(4)], cfg=SemanticConfig(concurrency=2))
    assert [getattr(r, "slip", None) for r in out] == [0.3] * 4


def test_rate_limiter_window() -> None:
    import asyncio

    clock = Clock()

    async def fake_sleep(s: float) -> None:
        clock.sleep(s)

    async def run() -> None:
        lim = RateLimiter(3, clock=clock, sleep=fake_sleep)
        for _ in range(3):
            await lim.acquire()
            clock.t += 1.0
        await lim.acquire()  # the 4th start waits until the first leaves the 60 s window

    asyncio.run(run())
    assert clock.sleeps == [pytest.approx(57.0)]
    assert math.isclose(clock.t, 1060.0)


def test_submit_returns_at_once_and_the_answer_arrives_in_the_background(
    vlm: FakeVLM, tmp_path: Path
) -> None:
    vlm.script(Reply.answer(GOOD_ANSWER, delay_s=2.0))
    # The reply's 2 s delay well inside the request timeout: one request, however busy the machine.
    a = OpenAIAssessor(cfg_for(vlm, tmp_path, timeout_s=10.0))
    try:
        t0 = time.perf_counter()
        handle = a.submit(query(), now_s=0.0)
        assert time.perf_counter() - t0 < 1.0  # views and request run in the background
        assert not handle.ready(0.0)
        deadline = time.monotonic() + 10.0
        while not handle.ready(0.0) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert time.perf_counter() - t0 >= 2.0
        ans = handle.result()
        assert not ans.simulated and 0.0 <= ans.power <= 1.0 and len(vlm.requests) == 1
    finally:
        a.close()


def test_submitted_garbage_is_an_error_from_the_handle(vlm: FakeVLM, tmp_path: Path) -> None:
    vlm.script(Reply.answer("Sure! The terrain looks fine."))
    a = OpenAIAssessor(cfg_for(vlm, tmp_path))
    try:
        handle = a.submit(query(), now_s=0.0)
        deadline = time.monotonic() + 10.0
        while not handle.ready(0.0) and time.monotonic() < deadline:
            time.sleep(0.05)
        with pytest.raises(AssessmentError):
            handle.result()
    finally:
        a.close()
