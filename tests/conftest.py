"""Shared fixtures: the public sample recordings (skipped when absent) and a seeded RNG."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def sample_data_root() -> Path | None:
    """``$PIVOT_SAMPLE_DATA`` if set, else ``../shared/data`` beside the repository."""
    env = os.environ.get("PIVOT_SAMPLE_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


@pytest.fixture
def sample_data() -> Path:
    """Root of the sample recordings; skips the test when they are not on this machine."""
    root = sample_data_root()
    if root is None:
        pytest.skip("sample data not found: set PIVOT_SAMPLE_DATA or provide ../shared/data")
    return root


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator (tests never use the global RNG)."""
    return np.random.default_rng(12345)
