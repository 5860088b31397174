"""Load (or, on the first run after an install, compile) the kernels a navigator tick calls.

numba compiles each kernel on its first call and caches it on disk. On a robot that first call
must not be the first scan: compiling the costmap and planner kernels takes tens of seconds, so a
node started cold would miss its first ticks. :func:`warm_up_kernels` runs them once on a small
synthetic scene before the node starts.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from pivot_nav.config import PivotConfig

__all__ = ["warm_up_kernels", "warm_up_scan"]


def warm_up_scan() -> tuple[Any, Any]:
    """The small synthetic scan of the warm-up (16 x 256, a 1 m box 4 m ahead) and its sensor
    pose: what :func:`warm_up_kernels` ticks on, for anything else that has kernels to load."""
    from pivot_nav.terrain.synthetic import SceneBox, SyntheticScene, synthetic_scan

    scene = SyntheticScene(boxes=(SceneBox(center=(4.0, 1.5), size=(1.0, 1.0, 1.0)),))
    return synthetic_scan(scene, rng=np.random.default_rng(0), rings=16, columns=256), scene.sensor_pose


def warm_up_kernels(cfg: PivotConfig) -> float:
    """Run one geometry-only navigator tick (costmap, planner, tracker) on a small synthetic scan.

    Args:
        cfg: configuration (the warm-up navigator is built from it as a robot's would be).

    Returns:
        Wall time taken (s): about a second with the kernels cached, tens of seconds the first
        time after an install.
    """
    from pivot_nav.navigation._kernels import box_clusters
    from pivot_nav.navigation.clock import ManualClock
    from pivot_nav.navigation.navigator import Navigator
    from pivot_nav.planning import TaughtPath

    t0 = time.perf_counter()
    cloud, pose = warm_up_scan()
    path = TaughtPath.from_points(np.c_[np.linspace(0.0, 10.0, 21), np.zeros(21)])
    nav = Navigator(path, cfg, semantic=False, clock=ManualClock(0.0))
    try:
        nav.tick(cloud, (0.0, 0.0, 0.0), pose, t_s=0.0)
    finally:
        nav.close()
    box = np.zeros((1, 2))
    box_clusters(box, box + 1.0, 1.0)  # the semantic level's region grouping
    return time.perf_counter() - t0
