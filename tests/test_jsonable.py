"""The package's one JSON fallback."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pivot_nav.jsonable import json_default
from pivot_nav.sim.kinds import Method


def test_numpy_enums_and_paths_become_json_and_anything_else_is_refused() -> None:
    obj = {"n": np.int64(3), "x": np.float32(0.5), "a": np.arange(3), "m": Method.PIVOT, "p": Path("runs/a")}
    assert json.loads(json.dumps(obj, default=json_default)) == {
        "n": 3, "x": 0.5, "a": [0, 1, 2], "m": "pivot", "p": "runs/a",
    }  # fmt: skip
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        json.dumps({"o": object()}, default=json_default)
