"""Costmap grid conventions, lookups, inflation, persistence and Nav2 exports."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pivot_nav.costmap import Costmap, nav2_translate, points_in_polygon, render_costmap
from pivot_nav.errors import CostmapError


def _map() -> Costmap:
    cm = Costmap.empty(size_x=4.0, size_y=2.0, resolution=0.5, center=(10.0, -5.0))
    cm.cost[:] = np.linspace(0, 1, cm.cost.size, dtype=np.float32).reshape(cm.shape)
    return cm


def test_origin_is_lower_left_and_rows_run_along_y() -> None:
    cm = _map()
    assert cm.shape == (4, 8)  # rows along y (2 m / 0.5), columns along x (4 m / 0.5)
    assert cm.origin == pytest.approx((8.0, -6.0))
    i, j = cm.world_to_cell(np.array([[8.01, -5.99], [11.99, -4.01], [9.3, -5.2]]))
    np.testing.assert_array_equal(i, [0, 3, 1])
    np.testing.assert_array_equal(j, [0, 7, 2])
    centres = cm.cell_to_world(i, j)
    np.testing.assert_allclose(centres, [[8.25, -5.75], [11.75, -4.25], [9.25, -5.25]])
    assert cm.extent == pytest.approx((8.0, 12.0, -6.0, -4.0))


def test_lookup_outside_is_unknown() -> None:
    cm = _map()
    cm.lethal[1, 2] = True
    out = cm.lookup(np.array([[9.3, -5.2], [100.0, 0.0]]))
    assert out["lethal"].tolist() == [True, False]
    assert out["unknown"].tolist() == [False, True]
    assert out["cost"][0] == pytest.approx(cm.cost[1, 2])
    assert np.isnan(out["cost"][1])


def test_inflation_marks_a_disk_as_inscribed() -> None:
    cm = Costmap.empty(size_x=10.0, size_y=10.0, resolution=0.1)
    cm.lethal[50, 50] = True
    inflated = cm.inflate(0.69)
    # cells within 6.9 cells of (50, 50): the disk of integer offsets with dx^2 + dy^2 <= 47.61
    yy, xx = np.mgrid[-7:8, -7:8]
    expected = int(((xx**2 + yy**2) <= 47.61).sum())
    assert int(inflated.lethal.sum()) == expected
    assert inflated.inscribed.sum() == expected - 1
    assert not inflated.inscribed[50, 50]
    assert inflated.lethal[50, 56] and not inflated.lethal[50, 57]
    assert not cm.lethal[50, 51]  # the original is unchanged
    values = inflated.to_costmap_2d()
    assert values[50, 50] == 254 and values[50, 53] == 253
    with pytest.raises(CostmapError):
        cm.inflate(-1.0)


def test_nav2_translation_matches_the_published_table() -> None:
    table = nav2_translate(np.arange(256, dtype=np.uint8))
    assert table[0] == 0 and table[253] == 99 and table[254] == 100 and table[255] == -1
    c = np.arange(1, 253)
    np.testing.assert_array_equal(table[1:253], 1 + (97 * (c - 1)) // 251)
    assert table[1] == 1 and table[252] == 98
    assert np.all(np.diff(table[1:253].astype(int)) >= 0)


def test_exports_from_layers() -> None:
    cm = Costmap.empty(size_x=1.0, size_y=0.2, resolution=0.2)
    cm.cost[0, :] = [0.0, 0.5, 1.0, 0.2, 0.2]
    cm.lethal[0, 3] = True
    cm.unknown[0, 4] = True
    np.testing.assert_array_equal(cm.to_costmap_2d()[0], [0, 126, 252, 254, 255])
    np.testing.assert_array_equal(cm.to_occupancy_grid()[0], [0, 49, 98, 100, -1])


def test_save_load_round_trip(tmp_path: Path) -> None:
    cm = _map()
    cm.lethal[0, 0] = True
    cm.unknown[3, 7] = True
    cm.slope[:] = 0.1
    path = cm.save(tmp_path / "map.npz")
    with np.load(path) as data:
        for key in (
            "cost",
            "lethal",
            "unknown",
            "slope",
            "roughness",
            "density",
            "height",
            "step",
            "origin",
            "resolution",
        ):
            assert key in data.files
    again = Costmap.load(path)
    np.testing.assert_array_equal(again.cost, cm.cost)
    np.testing.assert_array_equal(again.lethal, cm.lethal)
    np.testing.assert_array_equal(again.unknown, cm.unknown)
    np.testing.assert_allclose(again.slope, 0.1)
    assert again.origin == cm.origin and again.resolution == cm.resolution


def test_load_errors(tmp_path: Path) -> None:
    with pytest.raises(CostmapError, match="does not exist"):
        Costmap.load(tmp_path / "nope.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(CostmapError, match="not a readable"):
        Costmap.load(junk)
    partial = tmp_path / "partial.npz"
    np.savez(partial, cost=np.zeros((2, 2)))
    with pytest.raises(CostmapError, match="lacks keys"):
        Costmap.load(partial)


def test_region_cost_and_polygon_mask() -> None:
    cm = Costmap.empty(size_x=4.0, size_y=4.0, resolution=1.0, center=(2.0, 2.0))
    cm.cost[:] = 0.2
    cm.cost[0, 0] = 0.6
    cm.lethal[1, 1] = True
    square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
    assert cm.polygon_mask(square).sum() == 4
    assert cm.region_cost(square) == pytest.approx((0.6 + 0.2 + 0.2 + 1.0) / 4)
    cm.unknown[:2, :2] = True
    with pytest.raises(CostmapError, match="no observed cell"):
        cm.region_cost(square)


def test_polygon_mask_tests_every_cell_it_must_and_only_its_bounding_box() -> None:
    """The mask, computed on the polygon's bounding box only, equals the test of every cell
    centre of the map: polygons inside, across the edges, wholly outside, concave, tiny."""
    cm = Costmap.empty(size_x=6.0, size_y=4.0, resolution=0.2, center=(1.0, -2.0))
    X, Y = cm.cell_centers()
    every = np.stack([X.ravel(), Y.ravel()], axis=1)
    rng = np.random.default_rng(11)
    polys = [rng.uniform([-4.0, -6.0], [6.0, 2.0], size=(int(rng.integers(3, 9)), 2)) for _ in range(60)]
    polys += [
        np.array([[-9.0, -9.0], [-8.0, -9.0], [-8.0, -8.0]]),  # wholly outside
        np.array([[0.0, -2.0], [0.05, -2.0], [0.05, -1.95]]),  # inside one cell, no centre in it
        np.array([[-5.0, -5.0], [7.0, -5.0], [7.0, 1.0], [-5.0, 1.0]]),  # the whole map
        np.array([[0, -3], [3, -3], [3, 0], [1.5, -2], [0, 0]], dtype=float),  # concave
    ]
    inside = 0
    for poly in polys:
        brute = points_in_polygon(every, poly).reshape(cm.shape)
        np.testing.assert_array_equal(cm.polygon_mask(poly), brute)
        inside += int(brute.sum())
    assert inside > 1000  # the random polygons do cover cells
    with pytest.raises(CostmapError, match="three"):
        cm.polygon_mask([[0.0, 0.0], [1.0, 1.0]])


def test_points_in_polygon_even_odd() -> None:
    concave = [[0, 0], [4, 0], [4, 4], [2, 1], [0, 4]]
    inside = points_in_polygon(np.array([[1.0, 0.5], [2.0, 3.0], [3.5, 3.0], [5.0, 1.0]]), concave)
    assert inside.tolist() == [True, False, True, False]


def test_png_rendering(tmp_path: Path) -> None:
    cm = _map()
    cm.lethal[2, 3] = True
    out = render_costmap(
        cm,
        tmp_path / "map.png",
        title="test",
        robot_xy=(10.0, -5.0),
        paths=[(np.array([[8.5, -5.0], [11.5, -5.0]]), "tab:blue", "path")],
    )
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out.stat().st_size > 5000


def test_bad_layers() -> None:
    with pytest.raises(CostmapError, match="non-empty 2-D"):
        Costmap(
            cost=np.zeros(3),
            lethal=np.zeros(3, bool),
            unknown=np.zeros(3, bool),
            origin=(0, 0),
            resolution=0.1,
        )
    with pytest.raises(CostmapError, match="lethal"):
        Costmap(
            cost=np.zeros((2, 2)),
            lethal=np.zeros((3, 2), bool),
            unknown=np.zeros((2, 2), bool),
            origin=(0, 0),
            resolution=0.1,
        )
    with pytest.raises(CostmapError, match="resolution"):
        Costmap(
            cost=np.zeros((2, 2)),
            lethal=np.zeros((2, 2), bool),
            unknown=np.zeros((2, 2), bool),
            origin=(0, 0),
            resolution=0.0,
        )
