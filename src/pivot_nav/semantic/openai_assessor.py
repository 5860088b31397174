"""The ``openai`` assessor: any OpenAI-compatible endpoint through the official SDK.

Responses API by default (``api: responses``), Chat Completions with ``api: chat`` (what vLLM,
llama.cpp server and Ollama speak). The API key is read only from the environment variable
``cfg.api_key_env``; it is handed to the SDK client and nowhere else (not logged, cached,
recorded or put in an error message).

Retries are done here, not by the SDK (``max_retries=0``), so that attempts and the total
deadline are counted in one place: 429, 5xx, timeouts and connection errors are retried up to
``cfg.retries`` times; the delay is ``Retry-After`` when the server sends one, else
``min(backoff_max_s, backoff_base_s * 2**(k-1))`` times a jitter factor in [0.5, 1) drawn from a
generator seeded with ``cfg.seed``. Each attempt's timeout is ``min(timeout_s, time left)``;
when the deadline ``deadline_s`` would pass the query fails with :class:`AssessorTimeout`.
A malformed answer is not retried: it raises :class:`AssessmentError` with the raw text.
"""

from __future__ import annotations

import asyncio
import contextlib
import email.utils
import math
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from pivot_nav.config import SemanticConfig
from pivot_nav.errors import ConfigError
from pivot_nav.semantic.assessment import Assessment, parse_answer
from pivot_nav.semantic.cache import AnswerCache, append_record
from pivot_nav.semantic.errors import AssessmentError, AssessorTimeout
from pivot_nav.semantic.pending import FutureAnswer
from pivot_nav.semantic.query import Query
from pivot_nav.semantic.request import PreparedRequest, prepare_request

__all__ = ["OpenAIAssessor", "RetryPolicy"]

_DEFAULT: Any = object()
_NO_KEY_PLACEHOLDER = "not-needed"  # self-hosted endpoints ignore the key


class RetryPolicy:
    """Exponential backoff with seeded jitter, overridden by a server's ``Retry-After``."""

    def __init__(self, cfg: SemanticConfig, rng: np.random.Generator | None = None) -> None:
        self.base = cfg.backoff_base_s
        self.cap = cfg.backoff_max_s
        self.rng = rng if rng is not None else np.random.default_rng(cfg.seed)

    def delay(self, retry: int, retry_after: float | None) -> float:
        """Seconds to wait before retry number ``retry`` (1-based)."""
        if retry_after is not None:
            return max(0.0, retry_after)
        backoff = min(self.cap, self.base * 2.0 ** (retry - 1))
        return float(backoff * self.rng.uniform(0.5, 1.0))


def _retry_after(headers: Any) -> float | None:
    """Seconds from ``retry-after-ms`` / ``Retry-After`` (seconds or an HTTP date), if any."""
    if headers is None:
        return None
    ms = headers.get("retry-after-ms")
    if ms is not None:
        try:
            return float(ms) / 1000.0
        except ValueError:
            pass
    value = headers.get("retry-after")
    if value is None:
        return None
    try:
        return float(value)
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(value)
        except (TypeError, ValueError):
            return None
        return max(0.0, when.timestamp() - time.time())


class OpenAIAssessor:
    """Assessor backed by an OpenAI-compatible endpoint (see the module docstring).

    Args:
        cfg: the semantic config (endpoint, model, retries, cache, ...).
        cache: an :class:`AnswerCache`, None for no cache, or the default from ``cfg``.
        sleep: called with the seconds to wait between retries (tests record it).
        clock: monotonic clock in seconds.
        rng: generator of the retry jitter (default: seeded with ``cfg.seed``).

    Raises:
        ConfigError: the key's environment variable is unset and no ``base_url`` is configured.
    """

    name = "openai"
    simulated = False

    def __init__(
        self,
        cfg: SemanticConfig | None = None,
        *,
        cache: AnswerCache | None = _DEFAULT,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.cfg = cfg or SemanticConfig()
        self.cache = AnswerCache.from_config(self.cfg) if cache is _DEFAULT else cache
        self._sleep = sleep
        self._clock = clock
        self._policy = RetryPolicy(self.cfg, rng)
        self._secret = self._read_key()
        self._client: Any = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._loop_thread: threading.Thread | None = None
        self._aclient: Any = None

    def __repr__(self) -> str:
        return (
            f"OpenAIAssessor(model={self.cfg.model!r}, api={self.cfg.api!r}, base_url={self.cfg.base_url!r})"
        )

    def _read_key(self) -> str:
        key = os.environ.get(self.cfg.api_key_env, "")
        if key:
            return key
        if self.cfg.base_url:
            return _NO_KEY_PLACEHOLDER
        raise ConfigError(
            f"the openai assessor needs an API key in the environment variable {self.cfg.api_key_env} "
            "(or set semantic.base_url to a self-hosted endpoint that needs none)"
        )

    def _scrub(self, text: str) -> str:
        return text.replace(self._secret, "[redacted]") if self._secret else text

    def _client_kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = {"api_key": self._secret, "max_retries": 0, "timeout": self.cfg.timeout_s}
        if self.cfg.base_url:
            kw["base_url"] = self.cfg.base_url
        return kw

    def client(self) -> Any:
        """The synchronous SDK client (created on first use)."""
        if self._client is None:
            import openai

            self._client = openai.OpenAI(**self._client_kwargs())
        return self._client

    def async_client(self) -> Any:
        """A new asynchronous SDK client (close it with ``await client.close()``)."""
        import openai

        return openai.AsyncOpenAI(**self._client_kwargs())

    # --- the query -------------------------------------------------------------------

    def prepare(self, query: Query) -> PreparedRequest:
        """Render the views and build the request (no network)."""
        return prepare_request(query, self.cfg)

    def assess(self, query: Query) -> Assessment:
        """Assess one query: cache, else a self-contained request with retries."""
        return self.assess_prepared(self.prepare(query))

    def assess_prepared(self, req: PreparedRequest) -> Assessment:
        """Assess a prepared request synchronously."""
        hit = self._from_cache(req)
        if hit is not None:
            return hit
        deadline = self._clock() + self.cfg.deadline_s
        attempts = 0
        while True:
            timeout = self._attempt_timeout(deadline, attempts)
            attempts += 1
            t0 = self._clock()
            try:
                resp = self._send(self.client(), req, timeout)
            except Exception as exc:
                wait = self._on_failure(exc, attempts, deadline)
                self._sleep(wait)
                continue
            return self._finish(req, resp, self._clock() - t0, attempts)

    async def aassess_prepared(self, req: PreparedRequest, client: Any) -> Assessment:
        """Assess a prepared request with an :meth:`async_client` (batch mode)."""
        hit = self._from_cache(req)
        if hit is not None:
            return hit
        deadline = self._clock() + self.cfg.deadline_s
        attempts = 0
        while True:
            timeout = self._attempt_timeout(deadline, attempts)
            attempts += 1
            t0 = self._clock()
            try:
                resp = await self._send(client, req, timeout)
            except Exception as exc:
                wait = self._on_failure(exc, attempts, deadline)
                await asyncio.sleep(wait)
                continue
            return self._finish(req, resp, self._clock() - t0, attempts)

    # --- background queries (the navigator never waits) -------------------------------

    def submit(self, query: Query, *, now_s: float) -> FutureAnswer:
        """Render and send ``query`` in the background; returns a handle at once.

        The views are rendered on a worker thread and the request runs on this assessor's own
        event loop (one daemon thread, one :meth:`async_client`), so many queries can be in
        flight while the caller's control loop keeps its rate.
        """
        loop = self._background_loop()
        return FutureAnswer(asyncio.run_coroutine_threadsafe(self._aassess(query), loop))

    async def _aassess(self, query: Query) -> Assessment:
        loop = asyncio.get_running_loop()
        req = await loop.run_in_executor(None, self.prepare, query)
        if self._aclient is None:
            self._aclient = self.async_client()
        return await self.aassess_prepared(req, self._aclient)

    def _background_loop(self) -> asyncio.AbstractEventLoop:
        if self._loop is None:
            loop = asyncio.new_event_loop()
            thread = threading.Thread(target=loop.run_forever, name="openai-assessor", daemon=True)
            thread.start()
            self._loop, self._loop_thread = loop, thread
        return self._loop

    def close(self) -> None:
        """Stop the background loop (requests in flight are abandoned)."""
        loop = self._loop
        if loop is None:
            return
        if self._aclient is not None:
            client, self._aclient = self._aclient, None
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(client.close(), loop).result(timeout=2.0)
        loop.call_soon_threadsafe(loop.stop)
        if self._loop_thread is not None:
            self._loop_thread.join(timeout=2.0)
        self._loop = self._loop_thread = None

    # --- pieces shared by the two loops ----------------------------------------------

    def _from_cache(self, req: PreparedRequest) -> Assessment | None:
        if self.cache is None:
            return None
        hit = self.cache.get(req.key)
        if hit is not None and self.cfg.record_path:
            append_record(self.cfg.record_path, hit, req.key)
        return hit

    def _attempt_timeout(self, deadline: float, attempts: int) -> float:
        remaining = deadline - self._clock()
        if remaining <= 0:
            raise AssessorTimeout(
                f"the query deadline of {self.cfg.deadline_s:g} s passed after {attempts} attempt(s)",
                attempts=attempts,
            )
        return min(self.cfg.timeout_s, remaining)

    def _send(self, client: Any, req: PreparedRequest, timeout: float) -> Any:
        """Post the request (returns the SDK's response, or a coroutine for an async client)."""
        c = client.with_options(timeout=timeout)
        if self.cfg.api == "chat":
            kw: dict[str, Any] = {"model": req.model, "messages": req.chat_messages()}
            if req.reasoning_effort:
                kw["reasoning_effort"] = req.reasoning_effort
            if self.cfg.max_output_tokens:
                kw["max_completion_tokens"] = self.cfg.max_output_tokens
            return c.chat.completions.create(**kw)
        kw = {"model": req.model, "input": req.responses_input()}
        if req.reasoning_effort:
            kw["reasoning"] = {"effort": req.reasoning_effort}
        if self.cfg.max_output_tokens:
            kw["max_output_tokens"] = self.cfg.max_output_tokens
        return c.responses.create(**kw)

    def _on_failure(self, exc: Exception, attempts: int, deadline: float) -> float:
        """Seconds to wait before the next attempt, or raise the typed error."""
        import openai

        where = self.cfg.base_url or "the OpenAI API"
        timeout = isinstance(exc, openai.APITimeoutError)
        status = exc.status_code if isinstance(exc, openai.APIStatusError) else None
        retryable = (
            timeout
            or isinstance(exc, openai.APIConnectionError)
            or (status is not None and (status == 429 or status >= 500))
        )
        if isinstance(exc, openai.APIStatusError):
            body = self._scrub(" ".join(exc.response.text.split())[:300])
            what = f"HTTP {status} from {where}: {body}"
        elif timeout:
            what = f"no answer from {where} within the {self.cfg.timeout_s:g} s request timeout"
        elif isinstance(exc, openai.APIConnectionError):
            what = f"cannot connect to {where}"
        elif isinstance(exc, openai.OpenAIError):
            what = f"request to {where} failed: {self._scrub(str(exc))}"
        else:
            raise exc
        if not retryable:
            raise AssessmentError(what, attempts=attempts) from None
        if attempts > self.cfg.retries:
            kind = AssessorTimeout if timeout else AssessmentError
            raise kind(f"{what} (gave up after {attempts} attempt(s))", attempts=attempts) from None
        headers = exc.response.headers if isinstance(exc, openai.APIStatusError) else None
        wait = self._policy.delay(attempts, _retry_after(headers))
        if self._clock() + wait >= deadline:
            raise AssessorTimeout(
                f"{what}; the next retry (in {wait:.2f} s) would pass the {self.cfg.deadline_s:g} s deadline",
                attempts=attempts,
            ) from None
        return wait

    def _extract(self, resp: Any) -> tuple[str | None, str | None]:
        """(output text, refusal text) of a Responses or Chat Completions response."""
        if self.cfg.api == "chat":
            choices = getattr(resp, "choices", None)
            if not choices:
                return None, None
            message = choices[0].message
            return getattr(message, "content", None), getattr(message, "refusal", None)
        texts: list[str] = []
        refusals: list[str] = []
        for item in getattr(resp, "output", None) or []:
            if getattr(item, "type", None) != "message":
                continue
            for part in getattr(item, "content", None) or []:
                kind = getattr(part, "type", None)
                if kind == "output_text":
                    texts.append(part.text)
                elif kind == "refusal":
                    refusals.append(part.refusal)
        return ("".join(texts) if texts else None), ("".join(refusals) if refusals else None)

    def _finish(self, req: PreparedRequest, resp: Any, latency: float, attempts: int) -> Assessment:
        where = self.cfg.base_url or "the OpenAI API"
        if isinstance(resp, str) or not hasattr(resp, "model"):
            raw = resp if isinstance(resp, str) else None
            raise AssessmentError(
                f"{where} did not answer with an OpenAI JSON response (an HTML page or proxy error?)",
                raw=raw,
                attempts=attempts,
            )
        text, refusal = self._extract(resp)
        if refusal and not (text and text.strip()):
            raise AssessmentError(f"the model refused: {refusal[:300]}", raw=refusal, attempts=attempts)
        try:
            power, vibration, slip, reasoning = parse_answer(text)
        except AssessmentError as exc:
            exc.attempts = attempts
            raise
        usage_obj = getattr(resp, "usage", None)
        usage = usage_obj.model_dump(exclude_none=True) if usage_obj is not None else {}
        request_id = getattr(resp, "_request_id", None) or getattr(resp, "id", None)
        assert text is not None
        out = Assessment(
            power=power,
            vibration=vibration,
            slip=slip,
            reasoning=reasoning,
            raw=text,
            model=str(resp.model or req.model),
            latency_s=float(latency) if math.isfinite(latency) else 0.0,
            usage=usage,
            request_id=request_id,
            request_hash=req.key,
            attempts=attempts,
        )
        if self.cache is not None:
            self.cache.put(req.key, out)
        if self.cfg.record_path:
            append_record(self.cfg.record_path, out, req.key)
        return out


def _factory(cfg: SemanticConfig, **kwargs: Any) -> OpenAIAssessor:
    return OpenAIAssessor(cfg, **kwargs)
