"""A prepared request: the prompt, the five encoded views and their content hash."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any

from pivot_nav.config import SemanticConfig
from pivot_nav.semantic.prompt import build_prompt
from pivot_nav.semantic.query import Query
from pivot_nav.semantic.views import Views, render_views

__all__ = ["PreparedRequest", "prepare_request", "request_hash"]


def request_hash(
    *, model: str, prompt: str, images: list[bytes], detail: str, reasoning_effort: str | None
) -> str:
    """SHA-256 over the model, prompt, image bytes and the options that change the answer."""
    h = hashlib.sha256()
    head = {"model": model, "prompt": prompt, "detail": detail, "reasoning_effort": reasoning_effort}
    h.update(json.dumps(head, sort_keys=True).encode())
    for img in images:
        h.update(hashlib.sha256(img).digest())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class PreparedRequest:
    """Everything sent for one query, built once (no history, no earlier turns)."""

    prompt: str
    views: Views
    model: str
    detail: str
    reasoning_effort: str | None
    key: str
    region_id: str | None = None

    def responses_input(self) -> list[dict[str, Any]]:
        """One user turn for the Responses API: the prompt, then images 1 to 5."""
        content: list[dict[str, Any]] = [{"type": "input_text", "text": self.prompt}]
        content += [
            {"type": "input_image", "image_url": uri, "detail": self.detail} for uri in self.views.data_uris()
        ]
        return [{"role": "user", "content": content}]

    def chat_messages(self) -> list[dict[str, Any]]:
        """One user message for Chat Completions: the prompt, then images 1 to 5."""
        content: list[dict[str, Any]] = [{"type": "text", "text": self.prompt}]
        content += [
            {"type": "image_url", "image_url": {"url": uri, "detail": self.detail}}
            for uri in self.views.data_uris()
        ]
        return [{"role": "user", "content": content}]

    def payload_bytes(self, api: str = "responses") -> int:
        """Size of the JSON body that would be posted (bytes)."""
        body: dict[str, Any] = {"model": self.model}
        if api == "chat":
            body["messages"] = self.chat_messages()
        else:
            body["input"] = self.responses_input()
        return len(json.dumps(body).encode())


def prepare_request(query: Query, cfg: SemanticConfig | None = None) -> PreparedRequest:
    """Render the views of ``query`` and build the request for ``cfg``."""
    cfg = cfg or SemanticConfig()
    views = render_views(query, cfg)
    prompt = build_prompt(cfg)
    key = request_hash(
        model=cfg.model,
        prompt=prompt,
        images=views.encoded,
        detail=cfg.image_detail,
        reasoning_effort=cfg.reasoning_effort,
    )
    return PreparedRequest(
        prompt=prompt,
        views=views,
        model=cfg.model,
        detail=cfg.image_detail,
        reasoning_effort=cfg.reasoning_effort,
        key=key,
        region_id=query.region_id,
    )
