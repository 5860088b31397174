"""The one ``json.dumps(default=...)`` of the package: numpy values, enums and paths as JSON."""

from __future__ import annotations

import enum
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["json_default"]


def json_default(o: Any) -> Any:
    """``json.dumps`` fallback: numpy scalars and arrays, enums (their value) and paths (str).

    Raises:
        TypeError: anything else (as ``json.dumps`` would).
    """
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, enum.Enum):
        return o.value
    if isinstance(o, PurePath):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
