"""``map_bags``: --workers 1 runs here, N > 1 a local Dask cluster of N processes; failures named."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from pivot_nav.errors import ConfigError
from pivot_nav.grounding.fanout import map_bags


class _Pid:
    """The process a task ran in, and the bag's name (picklable)."""

    def __call__(self, bag: Path) -> tuple[int, str]:
        if Path(bag).name == "bad":
            raise ValueError("unreadable")
        return os.getpid(), Path(bag).name


def test_one_worker_runs_every_bag_here_in_order() -> None:
    seen: list[tuple[int, int]] = []
    out = map_bags(_Pid(), ["a", "bad", "c"], progress=lambda d, n: seen.append((d, n)))
    assert [o.result for o in out] == [(os.getpid(), "a"), None, (os.getpid(), "c")]
    assert out[1].failure is not None and str(out[1].failure) == "bad: ValueError: unreadable"
    assert seen == [(1, 3), (2, 3), (3, 3)]
    assert map_bags(_Pid(), ["a"], workers=1) == map_bags(_Pid(), ["a"])


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"workers": 0}, "workers must be >= 1"),
        ({"workers": -2}, "workers must be >= 1"),
        ({"workers": 2, "scheduler": "tcp://127.0.0.1:1"}, "not both"),
    ],
)
def test_bad_worker_settings_are_config_errors(kwargs: dict[str, object], needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        map_bags(_Pid(), ["a"], **kwargs)  # type: ignore[arg-type]


def test_two_workers_are_a_local_dask_cluster_of_two_processes() -> None:
    pytest.importorskip("dask.distributed")
    out = map_bags(_Pid(), ["a", "b", "bad", "d"], workers=2)
    assert [o.result[1] if o.result else None for o in out] == ["a", "b", None, "d"]
    pids = {o.result[0] for o in out if o.result}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert out[2].failure is not None and out[2].failure.error == "ValueError"
