"""TaughtPath: (p, q) <-> (x, y) transforms, projection with a hint, CSV input, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pivot_nav.planning import PlanningError, TaughtPath


def _arc(radius: float, angle: float = np.pi) -> TaughtPath:
    th = np.linspace(0.0, angle, 400)
    return TaughtPath.from_points(np.c_[radius * np.sin(th), radius * (1 - np.cos(th))])


def _s_path() -> TaughtPath:
    s = np.linspace(0.0, 40.0, 800)
    return TaughtPath.from_points(np.c_[s, 4.0 * np.sin(s / 6.0)])


PATHS = {
    "straight": TaughtPath.from_points([[0.0, 0.0], [30.0, 0.0]]),
    "r5": _arc(5.0),
    "r12": _arc(12.0),
    "r30": _arc(30.0, 1.0),
    "s": _s_path(),
}


@pytest.mark.parametrize("name", sorted(PATHS))
def test_round_trip_within_a_millimetre(name: str, rng: np.random.Generator) -> None:
    path = PATHS[name]
    p = rng.uniform(0.0, path.length, 3000)
    q = rng.uniform(-2.5, 2.5, 3000)
    xy = path.to_xy(p, q)
    pq = path.to_pq(xy)
    back = path.to_xy(pq[:, 0], pq[:, 1])
    assert np.abs(back - xy).max() < 1e-3
    assert np.abs(pq[:, 0] - p).max() < 1e-3
    assert np.abs(pq[:, 1] - q).max() < 1e-3


@settings(max_examples=60, deadline=None)
@given(
    radius=st.floats(5.0, 30.0),
    f=st.floats(0.0, 1.0),
    q=st.floats(-2.5, 2.5),
)
def test_round_trip_property_on_arcs(radius: float, f: float, q: float) -> None:
    path = _arc(radius, 2.0)
    p = f * path.length
    xy = path.to_xy(p, q)
    pq = path.to_pq(xy)
    assert np.hypot(*(path.to_xy(pq[:, 0], pq[:, 1]) - xy)[0]) < 1e-3
    assert abs(pq[0, 1] - q) < 1e-3


@settings(max_examples=60, deadline=None)
@given(x=st.floats(0.5, 39.5), dy=st.floats(-2.0, 2.0))
def test_world_to_pq_to_world_on_s_path(x: float, dy: float) -> None:
    path = PATHS["s"]
    xy = np.array([[x, 4.0 * np.sin(x / 6.0) + dy]])
    pq = path.to_pq(xy)
    assert np.hypot(*(path.to_xy(pq[:, 0], pq[:, 1]) - xy)[0]) < 1e-3


def test_q_is_left_positive() -> None:
    path = PATHS["straight"]
    assert path.to_pq([[5.0, 1.0]])[0].tolist() == pytest.approx([5.0, 1.0])
    assert path.to_pq([[5.0, -1.0]])[0].tolist() == pytest.approx([5.0, -1.0])
    # A left turn (counter-clockwise arc): the centre of the circle is to the left.
    arc = PATHS["r12"]
    assert arc.to_pq([[0.0, 12.0]])[0, 1] > 0
    assert arc.pose_at(0.0) == pytest.approx((0.0, 0.0, 0.0), abs=0.02)
    assert arc.length == pytest.approx(np.pi * 12.0, rel=1e-3)


def test_projection_with_hint_resolves_a_hairpin() -> None:
    # Out along y = 0, back along y = 1: a point at (5, 0.4) is closest to the first leg,
    # but a robot known to be on the way back projects onto the return leg.
    pts = np.r_[np.c_[np.linspace(0, 10, 50), np.zeros(50)], np.c_[np.linspace(10, 0, 50), np.ones(50)]]
    path = TaughtPath.from_points(pts)
    p_out, q_out = path.project(5.0, 0.4)
    assert p_out == pytest.approx(5.0, abs=0.05)
    assert q_out == pytest.approx(0.4, abs=1e-3)
    p_back, q_back = path.project(5.0, 0.6, last_p=15.0)
    assert p_back == pytest.approx(16.0, abs=0.1)
    assert q_back == pytest.approx(0.4, abs=0.02)


def test_offsets_beyond_the_turning_radius_do_not_fold() -> None:
    path = _arc(1.0, np.pi)  # radius 1 m, left turn: +q is the inside
    lim = path.lateral_limits(np.linspace(0.5, 2.5, 50))[:, 0]
    assert lim.max() <= 0.8 + 1e-6
    p = np.linspace(0.0, path.length, 400)
    xy = path.to_xy(p, 2.0)  # far inside the bend
    step = np.diff(xy, axis=0)
    tangent = np.c_[np.cos(path.heading(p[:-1])), np.sin(path.heading(p[:-1]))]
    assert (np.einsum("ij,ij->i", step, tangent) >= -1e-9).all()


def test_csv_with_and_without_header(tmp_path) -> None:
    a = tmp_path / "a.csv"
    a.write_text("x,y,yaw\n0,0,0\n5,0,0\n10,0,0\n")
    b = tmp_path / "b.csv"
    b.write_text("0,0\n0,4\n")
    assert TaughtPath.from_csv(a).length == pytest.approx(10.0)
    assert TaughtPath.from_csv(b).pose_at(2.0) == pytest.approx((0.0, 2.0, np.pi / 2), abs=1e-6)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        ([[1.0, 1.0], [1.0, 1.0]], "two distinct"),
        ([[0.0, 0.0], [np.nan, 1.0]], "NaN"),
        ([[0.0, 0.0], [np.inf, 1.0]], "NaN or infinite"),
        ([1.0, 2.0, 3.0], "shaped"),
    ],
)
def test_bad_paths_raise(points: list, match: str) -> None:
    with pytest.raises(PlanningError, match=match):
        TaughtPath.from_points(points)


def test_bad_csv_raises(tmp_path) -> None:
    with pytest.raises(PlanningError, match="does not exist"):
        TaughtPath.from_csv(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y\n0,zero\n")
    with pytest.raises(PlanningError, match="non-numeric"):
        TaughtPath.from_csv(bad)
