"""The costmap grid shared by every part: layers, transforms, Nav2 export, PNG."""

from __future__ import annotations

from pivot_nav.costmap.costmap import FEATURE_LAYERS, RAY_LAYERS, Costmap, nav2_translate
from pivot_nav.costmap.polygon import as_polygon, points_in_polygon
from pivot_nav.costmap.render import render_costmap, render_solid_factor

__all__ = [
    "FEATURE_LAYERS",
    "RAY_LAYERS",
    "Costmap",
    "as_polygon",
    "nav2_translate",
    "points_in_polygon",
    "render_costmap",
    "render_solid_factor",
]
