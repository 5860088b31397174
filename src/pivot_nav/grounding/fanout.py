"""One task per bag, in this process or on a Dask cluster; failures are named, the rest still count.

``map_bags(fn, bags)`` calls ``fn(bag)`` for every bag and returns, in input order, its result
or a :class:`BagFailure` (the exception's type and message). ``workers=1`` (the default) runs
them here, one by one; with ``workers=N > 1`` a local ``dask.distributed`` cluster of N
single-threaded worker processes on 127.0.0.1 runs the tasks;
with ``scheduler="tcp://HOST:PORT"`` an existing cluster does. ``fn`` must be picklable
(a module-level function or an instance of a module-level class).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

from pivot_nav.errors import ConfigError

__all__ = ["QUIET_WORKERS", "BagFailure", "BagOutcome", "dask_client", "map_bags"]

T = TypeVar("T")


@dataclass(frozen=True)
class BagFailure:
    """A bag whose task failed: the bag, the error type and its message."""

    bag: str
    error: str
    message: str

    def __str__(self) -> str:
        return f"{self.bag}: {self.error}: {self.message}"


@dataclass(frozen=True)
class BagOutcome(Generic[T]):
    """The result of one bag's task, or its failure."""

    bag: str
    result: T | None
    failure: BagFailure | None


class _Guarded(Generic[T]):
    """Runs ``fn(bag)`` and turns an exception into a :class:`BagFailure` (picklable)."""

    def __init__(self, fn: Callable[[Path], T]) -> None:
        self.fn = fn

    def __call__(self, bag: str) -> BagOutcome[T]:
        try:
            return BagOutcome(bag, self.fn(Path(bag)), None)
        except Exception as exc:  # one bad bag must not stop the others: its reason is reported
            return BagOutcome(bag, None, BagFailure(bag, type(exc).__name__, str(exc)))


QUIET_WORKERS = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings of a local cluster's workers, for tasks that compute rather than hold data.
Dask starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``, which hands freed memory back to
the system at once and turns off glibc's adaptive mmap threshold, so every large temporary
array is mapped and faulted in afresh: a closed-loop trial took 30 times the page faults and a
third more CPU than in a plain process. Dask's sampling profiler and event-loop watchdogs
(every 10-500 ms) take the Python lock from the task; they run at 1-5 s here, the profiler not
at all."""


@contextmanager
def dask_client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A ``dask.distributed`` client: of an existing cluster (``scheduler``), else of a new local one.

    The local cluster has ``workers`` single-threaded worker processes on 127.0.0.1, no
    dashboard and :data:`QUIET_WORKERS`; it is closed with the client on exit.

    Raises:
        ConfigError: dask.distributed is not installed, or no scheduler answers at ``scheduler``.
    """
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "--workers/--scheduler need dask.distributed: pip install 'dask[distributed]'"
        ) from None
    if scheduler is not None:
        try:
            client, cluster = Client(scheduler, timeout="20s"), None
        except (OSError, ValueError) as exc:
            raise ConfigError(
                f"no Dask scheduler answers at {scheduler!r} ({exc}); start one with `dask scheduler` "
                "and give its address, e.g. tcp://10.0.0.5:8786"
            ) from None
    else:
        import dask

        with dask.config.set(QUIET_WORKERS):
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, silence_logs=logging.ERROR,
                scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # its HTTP server: any free port
            )  # fmt: skip
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def map_bags(
    fn: Callable[[Path], T],
    bags: Sequence[str | Path],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[BagOutcome[T]]:
    """``fn(bag)`` for every bag, one task each; results and failures in input order.

    Args:
        fn: the per-bag task (picklable for Dask).
        bags: bag paths.
        workers: worker processes: 1 (and no ``scheduler``) runs here, one by one; N > 1 a local
            Dask cluster of N.
        scheduler: address of an existing Dask scheduler (``tcp://HOST:PORT``).
        progress: called as ``progress(done, total)`` as tasks finish.

    Raises:
        ConfigError: ``workers`` < 1, Dask is asked for but not installed, or both ``workers`` > 1
            and ``scheduler``.
    """
    names = [str(b) for b in bags]
    guarded = _Guarded(fn)
    if workers < 1:
        raise ConfigError(f"workers must be >= 1 (1 runs here), got {workers}")
    if workers > 1 and scheduler:
        raise ConfigError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    if workers == 1 and scheduler is None:
        out = []
        for k, b in enumerate(names):
            out.append(guarded(b))
            if progress is not None:
                progress(k + 1, len(names))
        return out
    with dask_client(workers, scheduler) as client:
        from dask.distributed import as_completed

        futures = client.map(guarded, names, pure=False)
        for done, _ in enumerate(as_completed(futures), start=1):
            if progress is not None:
                progress(done, len(names))
        results: list[BagOutcome[T]] = client.gather(futures)
        return results
