"""Content-addressed answer cache and JSONL recordings.

An entry is ``<dir>/<key[:2]>/<key>.json`` holding the raw answer text and its metadata
(model, usage, request id, latency), keyed by :func:`~pivot_nav.semantic.request.request_hash`.
Nothing else is stored: no headers, no API key.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
from pathlib import Path
from typing import Any

from pivot_nav.config import SemanticConfig
from pivot_nav.semantic.assessment import Assessment, parse_answer
from pivot_nav.semantic.errors import AssessmentError

__all__ = ["AnswerCache", "append_record", "assessment_from_record", "default_cache_dir", "record_of"]


def default_cache_dir() -> Path:
    """The user cache directory of pivot-nav (platformdirs), subfolder ``vlm``."""
    import platformdirs

    return Path(platformdirs.user_cache_dir("pivot-nav")) / "vlm"


def record_of(assessment: Assessment, key: str) -> dict[str, Any]:
    """The JSON record stored for an answer (cache entry and replay line alike)."""
    return {
        "key": key,
        "raw": assessment.raw,
        "model": assessment.model,
        "usage": assessment.usage,
        "request_id": assessment.request_id,
        "latency_s": assessment.latency_s,
    }


def assessment_from_record(record: dict[str, Any], *, source: str, cached: bool) -> Assessment:
    """Re-parse a stored record into an :class:`Assessment` (the raw text is the truth)."""
    raw = record.get("raw")
    if not isinstance(raw, str):
        raise AssessmentError(f"record in {source} has no raw answer text")
    power, vibration, slip, reasoning = parse_answer(raw)
    return Assessment(
        power=power,
        vibration=vibration,
        slip=slip,
        reasoning=reasoning,
        raw=raw,
        model=str(record.get("model", "")),
        latency_s=float(record.get("latency_s", 0.0)),
        usage=dict(record.get("usage") or {}),
        request_id=record.get("request_id"),
        cached=cached,
        request_hash=str(record.get("key", "")) or None,
    )


class AnswerCache:
    """Answers on disk keyed by request hash; safe across threads and processes."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    @classmethod
    def from_config(cls, cfg: SemanticConfig) -> AnswerCache | None:
        """The cache ``cfg`` asks for (None when ``cfg.cache`` is off)."""
        if not cfg.cache:
            return None
        return cls(cfg.cache_dir if cfg.cache_dir else default_cache_dir())

    def path(self, key: str) -> Path:
        """File of the entry ``key``."""
        return self.directory / key[:2] / f"{key}.json"

    def get(self, key: str) -> Assessment | None:
        """The cached assessment (``cached=True``) or None; a corrupt entry counts as a miss."""
        p = self.path(key)
        try:
            record = json.loads(p.read_text(encoding="utf-8"))
            return assessment_from_record(record, source=str(p), cached=True)
        except (OSError, ValueError, AssessmentError):
            return None

    def put(self, key: str, assessment: Assessment) -> Path:
        """Store an answer atomically (write a temp file, then rename)."""
        p = self.path(key)
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".tmp-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(record_of(assessment, key), fh)
        os.replace(tmp, p)
        return p


_record_lock = threading.Lock()


def append_record(path: str | Path, assessment: Assessment, key: str) -> None:
    """Append one answer as a JSON line (the replay assessor's input)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps(record_of(assessment, key)) + "\n"
    with _record_lock, p.open("a", encoding="utf-8") as fh:
        fh.write(line)
