"""Asynchronous assessor calls: a query is submitted and answered later, never waited for.

A robot's control loop cannot stop for a VLM round trip (seconds). An :class:`AsyncAssessor`
takes a query and returns a :class:`PendingAnswer` at once; the caller polls it with the time
of its own clock (wall clock on a robot, the simulator's clock in simulation) and reads the
answer, or the error, once it is ready.

- :class:`FutureAnswer` wraps a ``concurrent.futures.Future`` (a request running on a worker
  thread or an event loop); it is ready when the future is done, whatever the clock says.
- :class:`AnswerAt` is an answer (or error) already known that becomes visible at a given time
  of the caller's clock: how a simulated VLM's latency is honoured on the simulator's clock.
- :class:`ThreadedAssessor` makes any blocking :class:`~pivot_nav.semantic.registry.Assessor`
  asynchronous on a small thread pool.
"""

from __future__ import annotations

import concurrent.futures as cf
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from pivot_nav.semantic.assessment import Assessment
from pivot_nav.semantic.errors import AssessorTimeout
from pivot_nav.semantic.query import Query

__all__ = [
    "AnswerAt",
    "AsyncAssessor",
    "FutureAnswer",
    "PendingAnswer",
    "ThreadedAssessor",
    "as_async",
]


class PendingAnswer(Protocol):
    """The handle of a submitted query."""

    def ready(self, now_s: float) -> bool:
        """Whether the answer (or its error) is available at time ``now_s`` of the caller's clock."""
        ...

    def result(self) -> Assessment:
        """The answer; raises the assessor's error (``AssessmentError``, ``AssessorTimeout``, ...).

        Only valid once :meth:`ready` is true.
        """
        ...

    def cancel(self) -> None:
        """Give up on the answer (best effort: a request already sent may still complete)."""
        ...


@runtime_checkable
class AsyncAssessor(Protocol):
    """An assessor that answers in the background."""

    name: str
    simulated: bool

    def submit(self, query: Query, *, now_s: float) -> PendingAnswer:
        """Start assessing ``query`` at time ``now_s`` of the caller's clock; returns at once."""
        ...


@dataclass
class AnswerAt:
    """An answer (or an error) that becomes available at ``ready_s`` on the caller's clock.

    ``ready_s = inf`` never becomes ready (an endpoint that never answers): the caller's
    deadline decides.
    """

    ready_s: float
    answer: Assessment | None = None
    error: BaseException | None = None
    cancelled: bool = False

    def ready(self, now_s: float) -> bool:
        """True from ``ready_s`` on."""
        return not self.cancelled and float(now_s) >= self.ready_s

    def result(self) -> Assessment:
        """The answer, or the error raised."""
        if self.error is not None:
            raise self.error
        if self.answer is None:
            raise AssessorTimeout("the answer was cancelled or never arrived")
        return self.answer

    def cancel(self) -> None:
        """Mark as cancelled (it never becomes ready)."""
        self.cancelled = True


@dataclass
class FutureAnswer:
    """A query running in a ``concurrent.futures.Future``."""

    future: cf.Future[Assessment]

    def ready(self, now_s: float) -> bool:
        """True when the request has finished (answer or error), at any clock time."""
        return self.future.done()

    def result(self) -> Assessment:
        """The answer, or the error the request raised."""
        if self.future.cancelled():
            raise AssessorTimeout("the query was cancelled before it was answered")
        return self.future.result(timeout=0)

    def cancel(self) -> None:
        """Cancel a request not started yet (a running one completes and is ignored)."""
        self.future.cancel()


class ThreadedAssessor:
    """A blocking assessor run on a thread pool of ``max_workers`` (one request per worker).

    Args:
        inner: any object with ``name``, ``simulated`` and ``assess(query) -> Assessment``.
        max_workers: concurrent requests.
    """

    def __init__(self, inner: Any, *, max_workers: int = 2) -> None:
        self.inner = inner
        self.name = str(inner.name)
        self.simulated = bool(inner.simulated)
        self._pool = cf.ThreadPoolExecutor(
            max_workers=max(1, int(max_workers)), thread_name_prefix="assessor"
        )

    def submit(self, query: Query, *, now_s: float) -> PendingAnswer:
        """Run ``inner.assess(query)`` on a worker thread."""
        return FutureAnswer(self._pool.submit(self.inner.assess, query))

    def close(self) -> None:
        """Stop the pool (queued requests are dropped, running ones finish)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


def as_async(assessor: Any, *, max_workers: int = 2) -> AsyncAssessor:
    """``assessor`` itself when it answers asynchronously, else a :class:`ThreadedAssessor` around it."""
    if isinstance(assessor, AsyncAssessor):
        return assessor
    return ThreadedAssessor(assessor, max_workers=max_workers)
