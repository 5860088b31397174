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
    """Under pytest-xdist, share the cores and the first compile between the workers.

    - Each worker's numba threads are its share of the cores. The simulator's ray marcher is a
      numba ``prange``; with its default of one thread per core in every worker, two workers on
      two cores ran four threads that spun on each other. An explicit ``NUMBA_NUM_THREADS``
      stands, and subprocesses (CLI runs, Dask workers) inherit it.
    - When the numba cache is cold (the first run after a clone), the controller says so before
      the workers start, and each of the first two compiles one share of the kernels
      (:func:`_compile_share`).
    """
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    if workers > 1 and "NUMBA_NUM_THREADS" not in os.environ:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        os.environ["NUMBA_NUM_THREADS"] = str(max(1, cores // workers))
    if hasattr(config, "workerinput"):
        worker = os.environ.get("PYTEST_XDIST_WORKER", "")
        if os.environ.get(_COLD) == "1" and worker.startswith("gw"):
            _compile_share(int(worker[2:]))
    elif _xdist_workers(config) > 1 and _numba_cache_is_cold():
        os.environ[_COLD] = "1"  # the workers, spawned after this, inherit it


_COLD = "PIVOT_TESTS_COLD_NUMBA_CACHE"


def _xdist_workers(config: pytest.Config) -> int:
    try:
        return int(config.getoption("numprocesses", 0) or 0)
    except (TypeError, ValueError):
        return 0


def _numba_cache_is_cold() -> bool:
    import pivot_nav

    return not any(Path(pivot_nav.__file__).parent.rglob("*.nbi"))


def _compile_share(k: int) -> None:
    """On the first run after a clone, compile one share of the numba kernels per worker.

    Each kernel compiles on its first call and is cached on disk (``cache=True``). Left to the
    tests, every worker compiles the kernels it meets, and at the start they all meet the same
    ones: about 55 s of compiling in each. Here worker 1 compiles the planner's kernels (about
    25 s), and worker 0 the simulator's, the costmap's and the local map's (about 30 s), and then
    runs a navigator tick, whose planner kernels worker 1 has cached by then. Other workers
    compile nothing here.
    """
    import numpy as np

    from pivot_nav.config import PivotConfig

    cfg = PivotConfig()
    if k == 0:
        from pivot_nav.navigation.warmup import warm_up_kernels, warm_up_scan
        from pivot_nav.sim.env import SimEnvironment
        from pivot_nav.sim.scenario import make_scene
        from pivot_nav.terrain import LocalMap, assess_geometry

        env = SimEnvironment(make_scene("door", 0, cfg), cfg, seed=0)
        env.scan(record=False)
        env.step(0.5, 0.0, 0.1)
        cloud, pose = warm_up_scan()
        # Two updates: the second has remembered points, so the clearing kernels run too.
        local = LocalMap(cfg.geometry, robot=cfg.robot)
        local.update(cloud, pose, t_s=0.0)
        local.update(cloud, pose, t_s=0.1)
        assess_geometry(cloud, pose, cfg.geometry)
        warm_up_kernels(cfg)
    elif k == 1:
        from pivot_nav.costmap import Costmap
        from pivot_nav.planning import CBitStar, TaughtPath

        n = 100
        free = np.zeros((n, n), bool)
        zero = np.zeros((n, n), np.float32)
        costmap = Costmap(cost=zero, lethal=free, unknown=free, origin=(-10.0, -10.0), resolution=0.2)
        path = TaughtPath.from_points(np.c_[np.linspace(0.0, 10.0, 21), np.zeros(21)])
        CBitStar(path, cfg.planner, robot=cfg.robot).plan((0.0, 0.0, 0.0), costmap)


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
