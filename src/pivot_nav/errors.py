"""Typed errors shared by every part of pivot-nav.

Library code raises these with a message a user can act on: what was wrong, which file,
topic or field, and what is accepted. Only the CLI turns them into exit codes.
"""

from __future__ import annotations

__all__ = [
    "BagError",
    "CloudError",
    "ConfigError",
    "CostmapError",
    "PivotError",
]


class PivotError(Exception):
    """Base class of every error pivot-nav raises on purpose."""


class ConfigError(PivotError, ValueError):
    """A configuration file or override is invalid."""


class CloudError(PivotError, ValueError):
    """A point-cloud file or message cannot be read or is malformed."""


class BagError(PivotError, ValueError):
    """A ROS bag cannot be opened, or a topic or message type is missing."""


class CostmapError(PivotError, ValueError):
    """A costmap file or layer is malformed, or a query falls outside its contract."""
