"""Batch mode for offline grounding: many queries with a concurrency and a rate limit.

Requests are rendered first (CPU work, in this thread), then sent concurrently: an assessor
with ``aassess_prepared`` (the openai one) on one async client; any other assessor's ``assess``
in a thread pool. At most ``concurrency`` requests are in flight and at most
``requests_per_minute`` start in any 60 s window. Results keep the order of the queries; a
query that fails gives its typed error in its place.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import Awaitable, Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pivot_nav.config import SemanticConfig
from pivot_nav.errors import PivotError
from pivot_nav.semantic.assessment import Assessment
from pivot_nav.semantic.query import Query
from pivot_nav.semantic.registry import Assessor
from pivot_nav.semantic.request import PreparedRequest

__all__ = ["RateLimiter", "assess_batch"]

BatchResult = Assessment | PivotError


class RateLimiter:
    """Sliding window: at most ``per_minute`` acquisitions in any 60 s (None: unlimited)."""

    def __init__(
        self,
        per_minute: float | None,
        *,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
    ) -> None:
        self.capacity = None if per_minute is None else max(1, int(per_minute))
        self.clock = clock
        self.sleep = sleep
        self.starts: deque[float] = deque()

    async def acquire(self) -> None:
        """Wait until one more request may start."""
        if self.capacity is None:
            return
        while True:
            now = self.clock()
            while self.starts and self.starts[0] <= now - 60.0:
                self.starts.popleft()
            if len(self.starts) < self.capacity:
                self.starts.append(now)
                return
            await self.sleep(self.starts[0] + 60.0 - now)


def assess_batch(
    assessor: Assessor,
    queries: Sequence[Query | PreparedRequest],
    *,
    cfg: SemanticConfig | None = None,
    concurrency: int | None = None,
    requests_per_minute: float | None = -1.0,
    progress: bool = False,
) -> list[BatchResult]:
    """Assess every query; return an Assessment or the PivotError it raised, in order.

    Args:
        assessor: any registered assessor.
        queries: queries, or requests already prepared with ``assessor.prepare``.
        cfg: source of the default limits (``concurrency``, ``requests_per_minute``).
        concurrency: requests in flight at once.
        requests_per_minute: start-rate limit; -1 takes ``cfg``'s, None means unlimited.
        progress: show a rich progress bar on stderr.
    """
    cfg = cfg or getattr(assessor, "cfg", None) or SemanticConfig()
    conc = concurrency or cfg.concurrency
    rpm = cfg.requests_per_minute if requests_per_minute == -1.0 else requests_per_minute
    return asyncio.run(_run(assessor, list(queries), conc, rpm, progress))


async def _run(
    assessor: Assessor,
    items: list[Query | PreparedRequest],
    concurrency: int,
    rpm: float | None,
    progress: bool,
) -> list[BatchResult]:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        disable=not progress,
    )
    results: list[BatchResult | None] = [None] * len(items)
    prepare = getattr(assessor, "prepare", None)
    native = getattr(assessor, "aassess_prepared", None)
    with bar:
        prepared: list[Any] = list(items)
        if prepare is not None:
            t_render = bar.add_task("rendering views", total=len(items))
            for i, item in enumerate(items):
                if isinstance(item, Query):
                    try:
                        prepared[i] = prepare(item)
                    except PivotError as exc:
                        results[i] = exc
                bar.advance(t_render)
        t_send = bar.add_task(f"assessing ({assessor.name})", total=len(items))
        limiter = RateLimiter(rpm)
        gate = asyncio.Semaphore(concurrency)
        pool = ThreadPoolExecutor(max_workers=concurrency) if native is None else None
        client = assessor.async_client() if native is not None else None  # type: ignore[attr-defined]
        loop = asyncio.get_running_loop()

        async def one(i: int) -> None:
            if results[i] is not None:
                bar.advance(t_send)
                return
            item = prepared[i]
            async with gate:
                await limiter.acquire()
                try:
                    if native is not None:
                        results[i] = await native(item, client)
                    elif isinstance(item, PreparedRequest):
                        fn = getattr(assessor, "assess_prepared")  # noqa: B009
                        results[i] = await loop.run_in_executor(pool, fn, item)
                    else:
                        results[i] = await loop.run_in_executor(pool, assessor.assess, item)
                except PivotError as exc:
                    results[i] = exc
            bar.advance(t_send)

        try:
            await asyncio.gather(*(one(i) for i in range(len(items))))
        finally:
            if client is not None:
                await client.close()
            if pool is not None:
                pool.shutdown(wait=True)
    return [r for r in results if r is not None]
