"""pivot-nav: PIVOT, physically informed vision-language off-road traversability.

A LiDAR scan becomes a geometric costmap that a curvilinear BIT* (C-BIT*) planner plans on;
only when that planner finds no path is a vision-language model asked about the blocked
region, and its physically grounded score revises the costmap before a human is called.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
