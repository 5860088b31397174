"""A real OpenAI-compatible HTTP server on 127.0.0.1 for tests.

It serves ``POST /v1/responses`` (Responses API) and ``POST /v1/chat/completions`` (Chat
Completions), records every request and answers from a script of :class:`Reply` objects
(the last reply repeats when the script runs out). Usage::

    with FakeVLM() as vlm:
        vlm.script(Reply.status(429, headers={"Retry-After": "0.2"}), Reply.answer(GOOD))
        cfg = SemanticConfig(base_url=vlm.url, ...)
        ...
        assert len(vlm.requests) == 2
        vlm.requests[0].images  # data URIs of the images in the request
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

__all__ = ["GOOD_ANSWER", "FakeVLM", "Recorded", "Reply"]

GOOD_ANSWER = {
    "vibration score": 0.3,
    "power consumption score": 0.4,
    "wheel slip score": 0.2,
    "reasoning": "Short grass over firm ground.",
}


@dataclass
class Reply:
    """One scripted answer.

    ``text`` is the model's output text, wrapped by the server in the response shape of the
    endpoint that was called; ``body`` replaces the whole body instead (error pages, raw JSON).
    """

    status_code: int = 200
    text: str | None = None
    body: str | None = None
    headers: dict[str, str] = field(default_factory=dict)
    delay_s: float = 0.0
    content_type: str = "application/json"
    refusal: str | None = None
    model: str | None = None

    @classmethod
    def answer(cls, obj: dict[str, Any] | str, *, delay_s: float = 0.0) -> Reply:
        """A 200 answer whose output text is ``obj`` (dumped to JSON when a dict)."""
        text = obj if isinstance(obj, str) else json.dumps(obj)
        return cls(text=text, delay_s=delay_s)

    @classmethod
    def status(cls, code: int, *, headers: dict[str, str] | None = None, delay_s: float = 0.0) -> Reply:
        """An error status with an OpenAI-style JSON error body."""
        body = json.dumps({"error": {"message": f"scripted status {code}", "type": "server_error"}})
        return cls(status_code=code, body=body, headers=dict(headers or {}), delay_s=delay_s)

    @classmethod
    def html(cls, code: int = 200) -> Reply:
        """An HTML error page, as a misconfigured proxy returns."""
        page = "<html><head><title>Bad Gateway</title></head><body><h1>502 Bad Gateway</h1></body></html>"
        return cls(status_code=code, body=page, content_type="text/html")

    @classmethod
    def refuse(cls, message: str = "I'm sorry, but I can't help with that.") -> Reply:
        """A structured refusal (Responses ``refusal`` part / Chat ``message.refusal``)."""
        return cls(refusal=message)


@dataclass
class Recorded:
    """One request the server received."""

    path: str
    headers: dict[str, str]
    body: dict[str, Any]
    raw: bytes

    @property
    def messages(self) -> list[dict[str, Any]]:
        """The conversation turns (``input`` or ``messages``)."""
        turns = self.body.get("input", self.body.get("messages", []))
        return list(turns) if isinstance(turns, list) else [{"role": "user", "content": turns}]

    def _parts(self) -> list[dict[str, Any]]:
        parts: list[dict[str, Any]] = []
        for turn in self.messages:
            content = turn.get("content", [])
            if isinstance(content, str):
                parts.append({"type": "text", "text": content})
            else:
                parts.extend(content)
        return parts

    @property
    def texts(self) -> list[str]:
        """Every text part of every turn."""
        return [p["text"] for p in self._parts() if p.get("type") in ("input_text", "text")]

    @property
    def images(self) -> list[str]:
        """Every image part's data URI, in order."""
        out: list[str] = []
        for p in self._parts():
            if p.get("type") == "input_image":
                out.append(p["image_url"])
            elif p.get("type") == "image_url":
                out.append(p["image_url"]["url"])
        return out


class FakeVLM:
    """Threaded HTTP server on a free port of 127.0.0.1 speaking the two OpenAI endpoints."""

    def __init__(self, default: Reply | None = None) -> None:
        self.requests: list[Recorded] = []
        self._script: list[Reply] = []
        self._default = default or Reply.answer(GOOD_ANSWER)
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._server: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self._count = 0
        self._inflight = 0
        #: When set, answers every request from its body (replies then do not depend on the
        #: order concurrent clients' requests arrive in).
        self.responder: Callable[[dict[str, Any]], Reply] | None = None
        #: Most requests the server was handling at the same moment.
        self.max_in_flight = 0

    @property
    def url(self) -> str:
        """Base URL to give the SDK (``http://127.0.0.1:PORT/v1``)."""
        if self._server is None:
            raise RuntimeError("FakeVLM is not started")
        return f"http://127.0.0.1:{self._server.server_address[1]}/v1"

    def script(self, *replies: Reply) -> FakeVLM:
        """Queue replies, answered in order; after the last, ``default`` answers."""
        with self._lock:
            self._script.extend(replies)
        return self

    def set_default(self, reply: Reply) -> None:
        """Change the reply given when the script is empty."""
        with self._lock:
            self._default = reply

    def start(self) -> FakeVLM:
        """Bind a free port and serve in a daemon thread."""
        fake = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, format: str, *args: Any) -> None:
                return

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", "0"))
                raw = self.rfile.read(length)
                try:
                    body = json.loads(raw or b"{}")
                except json.JSONDecodeError:
                    body = {}
                reply = fake._record(self.path, {k.lower(): v for k, v in self.headers.items()}, body, raw)
                try:
                    if reply.delay_s > 0 and fake._stopping.wait(reply.delay_s):
                        return
                    self._answer(reply, body)
                finally:
                    with fake._lock:
                        fake._inflight -= 1

            def _answer(self, reply: Reply, body: dict[str, Any]) -> None:
                known = self.path.rstrip("/").endswith(("/responses", "/chat/completions"))
                status = reply.status_code if known else 404
                payload = fake._render(self.path, body, reply).encode()
                try:
                    self.send_response(status)
                    self.send_header("Content-Type", reply.content_type)
                    self.send_header("Content-Length", str(len(payload)))
                    self.send_header("x-request-id", f"req_fake_{len(fake.requests)}")
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    return

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(
            target=self._server.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving and wake delayed handlers."""
        self._stopping.set()
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._server = None

    def __enter__(self) -> FakeVLM:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _record(self, path: str, headers: dict[str, str], body: dict[str, Any], raw: bytes) -> Reply:
        with self._lock:
            self.requests.append(Recorded(path=path, headers=headers, body=body, raw=raw))
            self._count += 1
            self._inflight += 1
            self.max_in_flight = max(self.max_in_flight, self._inflight)
            if self.responder is not None:
                return self.responder(body)
            return self._script.pop(0) if self._script else self._default

    def _render(self, path: str, body: dict[str, Any], reply: Reply) -> str:
        if reply.body is not None:
            return reply.body
        model = reply.model or str(body.get("model", "fake"))
        n = self._count
        if path.rstrip("/").endswith("/chat/completions"):
            message: dict[str, Any] = {"role": "assistant", "content": reply.text, "refusal": reply.refusal}
            return json.dumps(
                {
                    "id": f"chatcmpl-{n}",
                    "object": "chat.completion",
                    "created": 0,
                    "model": model,
                    "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
                    "usage": {"prompt_tokens": 1500, "completion_tokens": 60, "total_tokens": 1560},
                }
            )
        if path.rstrip("/").endswith("/responses"):
            if reply.refusal is not None:
                part: dict[str, Any] = {"type": "refusal", "refusal": reply.refusal}
            else:
                part = {"type": "output_text", "text": reply.text or "", "annotations": []}
            return json.dumps(
                {
                    "id": f"resp_{n}",
                    "object": "response",
                    "created_at": 0,
                    "model": model,
                    "status": "completed",
                    "output": [
                        {
                            "type": "message",
                            "id": f"msg_{n}",
                            "status": "completed",
                            "role": "assistant",
                            "content": [part],
                        }
                    ],
                    "parallel_tool_calls": False,
                    "tool_choice": "auto",
                    "tools": [],
                    "usage": {
                        "input_tokens": 1500,
                        "output_tokens": 60,
                        "total_tokens": 1560,
                        "input_tokens_details": {"cached_tokens": 0},
                        "output_tokens_details": {"reasoning_tokens": 20},
                    },
                }
            )
        return json.dumps({"error": {"message": f"unknown path {path}"}})
