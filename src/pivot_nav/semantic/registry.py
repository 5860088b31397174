"""The assessor Protocol and the registry of backends keyed by name.

Built in: ``"openai"`` (any OpenAI-compatible endpoint) and ``"replay"`` (recorded answers).
Other parts register their own, e.g. ``pivot_nav.sim`` registers ``"sim"`` when imported::

    register_assessor("sim", lambda cfg, **kw: SimAssessor(cfg, world=kw["world"]))
    assessor = make_assessor("sim", cfg, world=world)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

from pivot_nav.config import SemanticConfig
from pivot_nav.errors import ConfigError
from pivot_nav.semantic.assessment import Assessment
from pivot_nav.semantic.query import Query

__all__ = ["Assessor", "AssessorFactory", "available_assessors", "make_assessor", "register_assessor"]


@runtime_checkable
class Assessor(Protocol):
    """Answers one query with three scores.

    ``assess`` raises :class:`~pivot_nav.semantic.errors.AssessmentError` on an invalid or
    failed answer and :class:`~pivot_nav.semantic.errors.AssessorTimeout` on a timeout; it never
    returns a guessed score.
    """

    name: str
    simulated: bool

    def assess(self, query: Query) -> Assessment:
        """Assess the ROI of ``query``."""
        ...


#: ``factory(cfg, **kwargs) -> Assessor``; kwargs are backend specific (``world=`` for "sim").
AssessorFactory = Callable[..., Assessor]

_REGISTRY: dict[str, AssessorFactory] = {}


def register_assessor(name: str, factory: AssessorFactory) -> None:
    """Register ``factory`` under ``name`` (a later registration of the same name replaces it)."""
    if not name or not isinstance(name, str):
        raise ConfigError(f"an assessor name must be a non-empty string, got {name!r}")
    _REGISTRY[name] = factory


def available_assessors() -> list[str]:
    """Registered assessor names, sorted."""
    return sorted(_REGISTRY)


def make_assessor(name: str, cfg: SemanticConfig | None = None, **kwargs: Any) -> Assessor:
    """Build the assessor registered as ``name`` from ``cfg`` and backend-specific ``kwargs``.

    Raises:
        ConfigError: no assessor has that name (the message lists those that exist).
    """
    factory = _REGISTRY.get(name)
    if factory is None:
        hint = " ('sim' is registered by importing pivot_nav.sim)" if name == "sim" else ""
        raise ConfigError(
            f"unknown assessor {name!r}{hint}; available: {', '.join(available_assessors()) or 'none'}"
        )
    return factory(cfg or SemanticConfig(), **kwargs)
