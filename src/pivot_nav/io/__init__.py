"""Bags (rosbags), logs and run directories."""

from __future__ import annotations

from pivot_nav.io.bags import (
    BagWriter,
    TopicInfo,
    default_typestore,
    find_topic,
    is_bag,
    list_topics,
    open_bag,
)
from pivot_nav.io.rundir import RunDir, provenance, write_provenance

__all__ = [
    "BagWriter",
    "RunDir",
    "TopicInfo",
    "default_typestore",
    "find_topic",
    "is_bag",
    "list_topics",
    "open_bag",
    "provenance",
    "write_provenance",
]
