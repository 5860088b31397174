"""Streaming grounding: IMU samples spilled to an unlinked file, the vibration spectrum block by block."""

from __future__ import annotations

import os
import pickle
import tempfile

import numpy as np
import pytest

from pivot_nav.config import GroundingConfig
from pivot_nav.grounding import ClockJumpError, Series, Signals, measure, read_signals
from pivot_nav.grounding.spill import SpilledSeries, SpillWriter
from pivot_nav.grounding.synthetic import Patch, synthetic_drive, write_signals_bag

PATCHES = [Patch(10, 300, 0.4, 0.1), Patch(10, 600, 1.6, 0.25), Patch(10, 450, 0.8, 0.05)]


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> object:
    drive: Signals = synthetic_drive(PATCHES, noise=0.05, seed=3)
    return write_signals_bag(drive, tmp_path_factory.mktemp("spill") / "drive_mcap", storage="mcap")


@pytest.mark.parametrize("gravity", ["auto", "lowpass"])
def test_spilled_blockwise_grounding_equals_the_whole_drive_in_memory(bag, gravity: str) -> None:
    whole = GroundingConfig(spill_imu=False, block_s=1e6, gravity=gravity)
    ref = measure(read_signals(bag, whole), whole)
    assert ref.vibration_info is not None and ref.vibration_info.gravity.startswith(
        "orientation" if gravity == "auto" else "lowpass"
    )
    # 2 s blocks: about 20 blocks over the drive, each read from the spilled file.
    for cfg in (GroundingConfig(gravity=gravity), GroundingConfig(gravity=gravity, block_s=2.0)):
        sig = read_signals(bag, cfg)
        assert isinstance(sig.imu, SpilledSeries)
        got = measure(sig, cfg)
        np.testing.assert_array_equal(got.windows.t_start, ref.windows.t_start)
        np.testing.assert_allclose(got.metrics.as_array(), ref.metrics.as_array(), rtol=1e-9, atol=0)
    assert len(ref.windows) == 15
    # The metric still separates the patches (the test is not comparing two zeros).
    vib = ref.metrics.vibration
    d = ref.windows.d_start
    assert np.median(vib[(d > 11) & (d < 18)]) > 2 * np.median(vib[d < 8])


def test_spill_file_is_unlinked_and_pickles_as_values(bag, tmp_path, monkeypatch) -> None:
    spill_dir = tmp_path / "spill"
    spill_dir.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(spill_dir))
    sig = read_signals(bag)
    imu = sig.imu
    assert isinstance(imu, SpilledSeries) and len(imu) > 5000
    assert os.listdir(spill_dir) == []  # nothing named on disk, even while the file is in use
    copy = pickle.loads(pickle.dumps(imu))
    assert type(copy) is Series and copy.columns == imu.columns
    np.testing.assert_array_equal(copy.values, imu.values)
    np.testing.assert_array_equal(imu.rows(100, 200).values, np.asarray(imu.values[100:200]))


def _series_pair(t: np.ndarray, v: np.ndarray, cols: tuple[str, ...]) -> tuple[Series, SpilledSeries]:
    w = SpillWriter(cols)
    w.append(v[: len(v) // 2])
    w.append(v[len(v) // 2 :])
    return Series(t, v, cols), w.series(t)


def test_spilled_cleaning_drops_sorts_and_dedups_like_the_in_memory_series() -> None:
    rng = np.random.default_rng(5)
    n = 600_000  # more than one rewrite block
    t = np.arange(n) * 0.005
    t[[10, 11]] = t[[11, 10]]  # a small reordering
    t[500] = t[499]  # a duplicated stamp
    t[700] = np.nan  # a dropped zero stamp
    v = rng.normal(size=(n, 7))
    v[300, 1] = np.nan
    cols = ("ax", "ay", "az", "qx", "qy", "qz", "qw")
    mem, spilled = _series_pair(t, v, cols)
    want, want_notes = mem.cleaned("imu", 0.5)
    got, got_notes = spilled.cleaned("imu", 0.5)
    assert isinstance(got, SpilledSeries)
    assert got_notes == want_notes and len(want_notes) == 3
    assert len(got) == n - 3  # a NaN value, a NaN time, a duplicate (the swapped pair is sorted)
    np.testing.assert_array_equal(got.t, want.t)
    np.testing.assert_array_equal(np.asarray(got.values), want.values)
    # An all-NaN optional quaternion is dropped and the series stays spilled.
    v2 = v.copy()
    v2[:, 3:] = np.nan
    mem2, sp2 = _series_pair(np.arange(n) * 0.005, v2, cols)
    got2, _ = sp2.cleaned("imu", 0.5)
    assert isinstance(got2, SpilledSeries) and got2.columns == ("ax", "ay", "az")
    assert got2.columns == mem2.cleaned("imu", 0.5)[0].columns
    # A clock jump is refused with the same message.
    t3 = np.arange(1000) * 0.005
    t3[600:] -= 2.0
    mem3, sp3 = _series_pair(t3, rng.normal(size=(1000, 7)), cols)
    with pytest.raises(ClockJumpError) as e_mem:
        mem3.cleaned("imu", 0.5)
    with pytest.raises(ClockJumpError) as e_sp:
        sp3.cleaned("imu", 0.5)
    assert str(e_sp.value) == str(e_mem.value) and "sample 600" in str(e_sp.value)
