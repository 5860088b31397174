"""Shared fixtures (the public sample recordings, skipped when absent; a seeded RNG) and the tiers.

Tiers, as markers set here from where a test lives and what it uses (``make test-fast`` runs the
unit tier: ``-m "not closed_loop and not ros and not real_data and not slow"``):

- ``ros``: talks over real DDS or needs the ROS 2 messages (``test_ros_*``);
- ``real_data``: reads the public sample recordings (the ``sample_data`` fixture or marker);
- ``closed_loop``: drives the simulator (trials, teach drives, studies);
- ``slow``: the longest of those (marked in the test itself).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def sample_data_root() -> Path | None:
    """``$PIVOT_SAMPLE_DATA`` if set, else ``../shared/data`` beside the repository."""
    env = os.environ.get("PIVOT_SAMPLE_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


_CLOSED_LOOP_MODULES = frozenset(
    {
        "test_calibration",
        "test_evaluation_operator",
        "test_experiment",
        "test_localmap",
        "test_navigator_closed_loop",
        "test_reexamine_closed_loop",
        "test_runs",
        "test_scenario_config",
        "test_sim_route",
        "test_sim_vlm",
        "test_sim_vlm_closed_loop",
        "test_study",
        "test_vlm_noise",
    }
)


def pytest_configure(config: pytest.Config) -> None:
    """Under pytest-xdist, give each worker its share of the cores for numba's threads.

    The simulator's ray marcher is a numba ``prange``; with its default of one thread per core in
    every worker, two workers on two cores run four threads that spin-wait on each other (a
    closed-loop trial took a third more CPU). Runs before any test module imports numba; an
    explicit ``NUMBA_NUM_THREADS`` is left as it is. Subprocesses (CLI runs, Dask workers)
    inherit it.
    """
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    if workers > 1 and "NUMBA_NUM_THREADS" not in os.environ:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        os.environ["NUMBA_NUM_THREADS"] = str(max(1, cores // workers))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Put each test in its tier (see the module docstring); the ``slow`` ones run first, so that
    with two pytest workers (``make test``) the longest start while the short ones fill the other."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1] if item.module is not None else ""
        if module.startswith("test_ros_"):
            item.add_marker(pytest.mark.ros)
        if module in _CLOSED_LOOP_MODULES:
            item.add_marker(pytest.mark.closed_loop)
        if "sample_data" in getattr(item, "fixturenames", ()) or item.get_closest_marker("sample_data"):
            item.add_marker(pytest.mark.real_data)


@pytest.fixture
def sample_data() -> Path:
    """Root of the sample recordings; skips the test when they are not on this machine."""
    root = sample_data_root()
    if root is None:
        pytest.skip("sample data not found: set PIVOT_SAMPLE_DATA or provide ../shared/data")
    return root


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator (tests never use the global RNG)."""
    return np.random.default_rng(12345)
