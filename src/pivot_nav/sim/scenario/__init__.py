"""The task: the paper's 1277 m route (building, grass, woods, parking lot) and small test scenes.

Each segment is generated from a description of its terrain (one module per segment:
:mod:`.building`, :mod:`.grass`, :mod:`.woods`, :mod:`.parking`), drawn per seed; doors, fences,
walls, passages, stoppers and vegetation fields come from the shared :mod:`.builders`;
:mod:`.route` chains the segments; :mod:`.registry` names every scene (:func:`make_scene`).
Obstacles on the path carry the ground truth the evaluation needs: whether the robot could
really drive through them. Stoppers (closed door, fallen branch, manikin) are absent during the
teach drive (:meth:`Scenario.teach_world`).
"""

from __future__ import annotations

from pivot_nav.sim.scenario.base import Obstacle, Scenario, Segment
from pivot_nav.sim.scenario.registry import SCENES, make_scene
from pivot_nav.sim.scenario.route import SEGMENTS, make_route
from pivot_nav.sim.scenario.scenes import TEST_KINDS, make_test_scenario

__all__ = [
    "SCENES",
    "SEGMENTS",
    "TEST_KINDS",
    "Obstacle",
    "Scenario",
    "Segment",
    "make_route",
    "make_scene",
    "make_test_scenario",
]
