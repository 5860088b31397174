"""Typed errors of the terrain assessment."""

from __future__ import annotations

from pivot_nav.errors import PivotError

__all__ = ["TerrainError"]


class TerrainError(PivotError, ValueError):
    """The input of a terrain assessment (cloud, pose, config) is unusable."""
