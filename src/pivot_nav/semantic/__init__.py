"""Semantic terrain assessment (paper section III-B): views, prompt, assessors, cache, fusion.

When the planner finds no path, the navigator builds a :class:`Query` (robot-frame scan + ROI),
asks an :class:`Assessor` from the registry for an :class:`Assessment` (power, vibration, slip
in [0, 1]) and fuses it into tau with :func:`fuse`; :func:`classify` maps tau to clear /
caution / no-go. In a control loop an :class:`AsyncAssessor` is submitted the query and
answers later through a :class:`PendingAnswer` (:func:`as_async` wraps a blocking one).
Every failure is an :class:`AssessmentError` (timeouts: :class:`AssessorTimeout`).
"""

from __future__ import annotations

from pivot_nav.semantic.assessment import Assessment, parse_answer
from pivot_nav.semantic.batch import RateLimiter, assess_batch
from pivot_nav.semantic.cache import AnswerCache, default_cache_dir
from pivot_nav.semantic.errors import AssessmentError, AssessorTimeout, CalibrationError, QueryError
from pivot_nav.semantic.fusion import PAPER_WEIGHTS, classify, fuse, load_weights
from pivot_nav.semantic.openai_assessor import OpenAIAssessor, RetryPolicy
from pivot_nav.semantic.openai_assessor import _factory as _openai_factory
from pivot_nav.semantic.pending import (
    AnswerAt,
    AsyncAssessor,
    FutureAnswer,
    PendingAnswer,
    ThreadedAssessor,
    as_async,
)
from pivot_nav.semantic.prompt import PROMPT_TEMPLATE, SCORE_KEYS, build_prompt
from pivot_nav.semantic.query import Query
from pivot_nav.semantic.registry import (
    Assessor,
    AssessorFactory,
    available_assessors,
    make_assessor,
    register_assessor,
)
from pivot_nav.semantic.replay import ReplayAssessor, load_records
from pivot_nav.semantic.replay import _factory as _replay_factory
from pivot_nav.semantic.request import PreparedRequest, prepare_request, request_hash
from pivot_nav.semantic.views import Camera, Views, render_views

__all__ = [
    "PAPER_WEIGHTS",
    "PROMPT_TEMPLATE",
    "SCORE_KEYS",
    "AnswerAt",
    "AnswerCache",
    "Assessment",
    "AssessmentError",
    "Assessor",
    "AssessorFactory",
    "AssessorTimeout",
    "AsyncAssessor",
    "CalibrationError",
    "Camera",
    "FutureAnswer",
    "OpenAIAssessor",
    "PendingAnswer",
    "PreparedRequest",
    "Query",
    "QueryError",
    "RateLimiter",
    "ReplayAssessor",
    "RetryPolicy",
    "ThreadedAssessor",
    "Views",
    "as_async",
    "assess_batch",
    "available_assessors",
    "build_prompt",
    "classify",
    "default_cache_dir",
    "fuse",
    "load_records",
    "load_weights",
    "make_assessor",
    "parse_answer",
    "prepare_request",
    "register_assessor",
    "render_views",
    "request_hash",
]

register_assessor("openai", _openai_factory)
register_assessor("replay", _replay_factory)
