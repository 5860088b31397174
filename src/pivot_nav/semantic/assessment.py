"""The assessor's answer and the strict parser of the model's JSON."""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from pivot_nav.semantic.errors import AssessmentError

__all__ = ["Assessment", "parse_answer"]

_FENCE = re.compile(r"^```[A-Za-z0-9_-]*[ \t]*\n(?P<body>.*?)\n?```$", re.DOTALL)
_EXCERPT = 300


@dataclass(frozen=True)
class Assessment:
    """Three scores in [0, 1] (higher = harder) with their provenance.

    Attributes:
        power, vibration, slip: the model's power-consumption, vibration and wheel-slip scores.
        reasoning: the model's brief explanation.
        raw: the raw response text the scores were parsed from.
        model: model name reported by the endpoint (or the assessor's label).
        latency_s: wall time of the successful request (s); of the original request when cached.
        usage: token usage as reported by the endpoint.
        request_id: the endpoint's request id, when it sent one.
        cached: True when the answer came from the on-disk cache without an HTTP call.
        simulated: True when no real model produced it (the simulator's assessor).
        request_hash: content hash of the request (model, prompt, images, options).
        attempts: HTTP attempts made for this answer (0 when cached or replayed).
        evidence: what a simulated assessor drew the answer from (JSON-ready; None for a real
            model). Opaque here: the navigator passes it through to its records unread.
    """

    power: float
    vibration: float
    slip: float
    reasoning: str
    raw: str
    model: str
    latency_s: float
    usage: dict[str, Any] = field(default_factory=dict)
    request_id: str | None = None
    cached: bool = False
    simulated: bool = False
    request_hash: str | None = None
    attempts: int = 0
    evidence: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        for name in ("power", "vibration", "slip"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or not 0.0 <= v <= 1.0:
                raise AssessmentError(f"{name} score must be a number in [0, 1], got {v!r}", raw=self.raw)
            object.__setattr__(self, name, float(v))

    @property
    def scores(self) -> dict[str, float]:
        """``{"power": .., "vibration": .., "slip": ..}``."""
        return {"power": self.power, "vibration": self.vibration, "slip": self.slip}

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        return asdict(self)

    def with_(self, **changes: Any) -> Assessment:
        """A copy with fields changed (e.g. ``cached=True``)."""
        return replace(self, **changes)


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name}")


def _excerpt(text: str) -> str:
    flat = " ".join(text.split())
    return flat if len(flat) <= _EXCERPT else flat[:_EXCERPT] + "..."


def parse_answer(text: str | None) -> tuple[float, float, float, str]:
    """Parse the model's answer into ``(power, vibration, slip, reasoning)``.

    Accepted: one JSON object, optionally inside one markdown code fence, with the keys
    ``"vibration score"``, ``"power consumption score"``, ``"wheel slip score"`` (numbers in
    [0, 1]; booleans, strings, NaN and infinities are not numbers) and ``"reasoning"`` (a string).
    Extra keys are ignored. Anything else raises; a score is never guessed.

    Raises:
        AssessmentError: empty, non-JSON, not an object, missing key, wrong type, out of range.
            ``.raw`` holds the text.
    """
    if text is None or not text.strip():
        raise AssessmentError("the model returned no text", raw=text)
    body = text.strip()
    fence = _FENCE.match(body)
    if fence:
        body = fence.group("body").strip()
    try:
        obj = json.loads(body, parse_constant=_reject_constant)
    except (json.JSONDecodeError, ValueError) as exc:
        raise AssessmentError(
            f"the answer is not strict JSON ({exc}); got: {_excerpt(text)!r}", raw=text
        ) from None
    if not isinstance(obj, dict):
        raise AssessmentError(f"the answer must be a JSON object, got {type(obj).__name__}", raw=text)
    missing = [
        k
        for k in ("vibration score", "power consumption score", "wheel slip score", "reasoning")
        if k not in obj
    ]
    if missing:
        raise AssessmentError(f"the answer lacks key(s) {missing}; it has {sorted(obj)}", raw=text)
    values: dict[str, float] = {}
    for key in ("power consumption score", "vibration score", "wheel slip score"):
        v = obj[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise AssessmentError(f"{key!r} must be a number in [0, 1], got {v!r}", raw=text)
        if not math.isfinite(v) or not 0.0 <= float(v) <= 1.0:
            raise AssessmentError(f"{key!r} must be in [0, 1], got {v!r}", raw=text)
        values[key] = float(v)
    reasoning = obj["reasoning"]
    if not isinstance(reasoning, str):
        raise AssessmentError(f"'reasoning' must be a string, got {type(reasoning).__name__}", raw=text)
    return (
        values["power consumption score"],
        values["vibration score"],
        values["wheel slip score"],
        reasoning,
    )
