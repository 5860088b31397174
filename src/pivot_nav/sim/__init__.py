"""Field simulator: 2.5-D mixed-terrain world, Ouster-like LiDAR, Warthog response, ROS 2 bag logs.

Physics (:mod:`~pivot_nav.sim.world`, :mod:`~pivot_nav.sim.lidar`, :mod:`~pivot_nav.sim.robot`),
task (:mod:`~pivot_nav.sim.scenario`) and environment (:mod:`~pivot_nav.sim.env`), all seeded.
Importing this package registers the simulated VLM as assessor ``"sim"`` in
:mod:`pivot_nav.semantic` when that part is installed.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "MATERIALS": "materials",
    "MaterialTable": "materials",
    "BagRecorder": "recorder",
    "MemoryRecorder": "recorder",
    "NullRecorder": "recorder",
    "Lidar": "lidar",
    "Obstacle": "scenario",
    "Scenario": "scenario",
    "Segment": "scenario",
    "make_route": "scenario",
    "make_test_scenario": "scenario",
    "Robot": "robot",
    "SimAssessor": "vlm",
    "SimEnvironment": "env",
    "StepResult": "env",
    "World": "world",
    "WorldBuilder": "world",
    "WorldObject": "world",
    "run_teach": "teach",
}
"""The names this package exports lazily, and the module of each."""

__all__ = sorted([*_LAZY, "register_sim_assessor"])


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'pivot_nav.sim' has no attribute {name!r}")
    return getattr(importlib.import_module(f"pivot_nav.sim.{module}"), name)


def register_sim_assessor() -> bool:
    """Register the simulated VLM as ``"sim"`` in the semantic registry; False when unavailable."""
    try:
        semantic = importlib.import_module("pivot_nav.semantic")
    except ImportError:
        return False
    register = getattr(semantic, "register_assessor", None)
    if register is None:
        return False
    from pivot_nav.sim.vlm import sim_assessor_factory

    register("sim", sim_assessor_factory)
    return True


register_sim_assessor()
