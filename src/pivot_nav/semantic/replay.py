"""The ``replay`` assessor: answers from a JSONL of recorded responses keyed by request hash.

Record with ``semantic.record_path`` on a live run (each answer becomes one line
``{"key", "raw", "model", "usage", "request_id", "latency_s"}``), then re-run the experiment
with ``semantic.assessor: replay`` and ``semantic.replay_path`` pointing at that file: the same
scans and config give the same request hashes, hence the same answers, without the API.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pivot_nav.config import SemanticConfig
from pivot_nav.errors import ConfigError
from pivot_nav.semantic.assessment import Assessment
from pivot_nav.semantic.cache import assessment_from_record
from pivot_nav.semantic.errors import AssessmentError
from pivot_nav.semantic.query import Query
from pivot_nav.semantic.request import PreparedRequest, prepare_request

__all__ = ["ReplayAssessor", "load_records"]


def load_records(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a recording: request hash -> record (a later line for the same hash wins).

    Raises:
        ConfigError: the file is missing, or a line is not a JSON object with ``key`` and ``raw``.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"replay file {p} does not exist (record one with semantic.record_path)")
    records: dict[str, dict[str, Any]] = {}
    for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"replay file {p} line {n} is not JSON: {exc}") from None
        if not isinstance(rec, dict) or not isinstance(rec.get("key"), str) or "raw" not in rec:
            raise ConfigError(f"replay file {p} line {n} needs the fields 'key' and 'raw'")
        records[rec["key"]] = rec
    return records


class ReplayAssessor:
    """Answers each query with the recorded answer of the identical request."""

    name = "replay"
    simulated = False

    def __init__(self, cfg: SemanticConfig | None = None, *, path: str | Path | None = None) -> None:
        self.cfg = cfg or SemanticConfig()
        source = path if path is not None else self.cfg.replay_path
        if source is None:
            raise ConfigError("the replay assessor needs semantic.replay_path (a JSONL recording)")
        self.path = Path(source)
        self.records = load_records(self.path)

    def prepare(self, query: Query) -> PreparedRequest:
        """Render the views and build the request whose hash is looked up."""
        return prepare_request(query, self.cfg)

    def assess(self, query: Query) -> Assessment:
        """The recorded answer for this query's request."""
        return self.assess_prepared(self.prepare(query))

    def assess_prepared(self, req: PreparedRequest) -> Assessment:
        """The recorded answer for ``req`` (AssessmentError when none was recorded)."""
        rec = self.records.get(req.key)
        if rec is None:
            raise AssessmentError(
                f"no recorded answer for request {req.key[:16]} in {self.path} "
                f"({len(self.records)} recorded); the scan, ROI and semantic config must match the recording"
            )
        return assessment_from_record(rec, source=str(self.path), cached=False)


def _factory(cfg: SemanticConfig, **kwargs: Any) -> ReplayAssessor:
    return ReplayAssessor(cfg, **kwargs)
