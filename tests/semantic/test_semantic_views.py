"""The five LiDAR views: cyan ROI pixels, triad, orientation, determinism, real scans."""

from __future__ import annotations

import glob
import math
from pathlib import Path

import numpy as np
import pytest

from pivot_nav.cloud import PointCloud
from pivot_nav.config import SemanticConfig
from pivot_nav.semantic import Query, QueryError, prepare_request, render_views
from pivot_nav.semantic.views import BLUE, CYAN, GREEN, RED, VIEW_NAMES

H, W = 32, 256
ROI_AHEAD = np.array([[3.0, -1.0], [6.0, -1.0], [6.0, 1.0], [3.0, 1.0]])


def synthetic_scan(h: int = H, w: int = W) -> PointCloud:
    """Organised scan from the robot origin: ground at z=-1 and a box face at x=8, |y|<2, z<1."""
    el = np.radians(np.linspace(15.0, -25.0, h))[:, None] * np.ones((1, w))
    az = (math.pi - 2 * math.pi * (np.arange(w) + 0.5) / w)[None, :] * np.ones((h, 1))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(d[..., 2] < 0, -1.0 / d[..., 2], np.inf)
        t_box = np.where(d[..., 0] > 0, 8.0 / d[..., 0], np.inf)
    hit_box = (np.abs(t_box * d[..., 1]) < 2.0) & (t_box * d[..., 2] < 1.0) & (t_box < t_ground)
    t = np.where(hit_box, t_box, t_ground)
    t = np.where(t < 25.0, t, np.nan)
    xyz = (d * t[..., None]).reshape(-1, 3)
    cols = np.tile(np.arange(w), h)
    inten = np.where(hit_box.ravel(), 800.0, 100.0 + 20.0 * (cols % 5))
    return PointCloud.from_columns(xyz, intensity=inten, shape=(h, w), frame_id="base_link")


def small_cfg(**kw: object) -> SemanticConfig:
    return SemanticConfig(render_width=320, intensity_min_height=64, **kw)  # type: ignore[arg-type]


def is_colour(img: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    return np.asarray((img == np.asarray(rgb, dtype=np.uint8)).all(axis=2))


def test_cyan_pixels_in_image_2_are_the_distinct_roi_pixels() -> None:
    q = Query(synthetic_scan(), roi_polygon=ROI_AHEAD)
    v = render_views(q, small_cfg())
    roi = q.roi_points_mask()
    assert roi.sum() > 50
    distinct = {tuple(p) for p in v.roi_pixels[roi]}
    assert v.row_scale == 2  # 32 rings repeated to reach 64 rows
    assert int(is_colour(v.images[1], CYAN).sum()) == len(distinct) * v.row_scale
    assert int(is_colour(v.images[0], CYAN).sum()) == 0
    # Every non-cyan pixel of image 2 equals image 1.
    keep = ~is_colour(v.images[1], CYAN)
    assert np.array_equal(v.images[0][keep], v.images[1][keep])


def test_unorganised_cloud_uses_a_spherical_projection() -> None:
    cloud = synthetic_scan().finite()
    q = Query(cloud, roi_polygon=ROI_AHEAD)
    v = render_views(q, small_cfg(intensity_rings=32, intensity_columns=512))
    assert v.images[0].shape == (64, 512, 3)
    roi = q.roi_points_mask()
    distinct = {tuple(p) for p in v.roi_pixels[roi]}
    assert int(is_colour(v.images[1], CYAN).sum()) == len(distinct) * v.row_scale
    # Straight ahead (+x) is the centre column: the ROI's columns straddle 256.
    cols = v.roi_pixels[roi, 1]
    assert cols.min() < 256 < cols.max()


def test_organised_orientation_is_normalised() -> None:
    """A scan stored bottom-up and mirrored renders the same intensity image."""
    ref = synthetic_scan()
    xyz = ref.xyz.reshape(H, W, 3)[::-1, ::-1].reshape(-1, 3)
    inten = ref.intensity.reshape(H, W)[::-1, ::-1].ravel()  # type: ignore[union-attr]
    flipped = PointCloud.from_columns(xyz, intensity=inten, shape=(H, W))
    cfg = small_cfg()
    a = render_views(Query(ref, roi_polygon=ROI_AHEAD), cfg)
    b = render_views(Query(flipped, roi_polygon=ROI_AHEAD), cfg)
    assert np.array_equal(a.images[0], b.images[0])
    assert np.array_equal(a.images[1], b.images[1])
    # The box (bright, straight ahead) sits in the middle columns, ground rows at the bottom.
    bright = np.argwhere(a.images[0][:, :, 0] == 255)
    assert abs(np.median(bright[:, 1]) - W / 2) <= 2


def test_roi_on_the_left_appears_left_of_centre() -> None:
    left = np.array([[2.0, 2.0], [5.0, 2.0], [5.0, 5.0], [2.0, 5.0]])
    v = render_views(Query(synthetic_scan(), roi_polygon=left), small_cfg())
    cyan = np.argwhere(is_colour(v.images[1], CYAN))
    assert cyan[:, 1].max() < W / 2  # +y (left) is left of the centre column
    top = np.argwhere(is_colour(v.images[2], CYAN))
    _, origin_v, _ = v.cameras[0].project(np.zeros((1, 3)))
    assert top[:, 0].max() < origin_v[0]  # top-down: +y is up on screen


def _splat_mask(v_cam: object, pts: np.ndarray, size: int, shape: tuple[int, int]) -> np.ndarray:
    mask = np.zeros(shape, dtype=bool)
    rc = v_cam.pixels(pts)  # type: ignore[attr-defined]
    for dr in range(size):
        for dc in range(size):
            r, c = rc[:, 0] + dr, rc[:, 1] + dc
            ok = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
            mask[r[ok], c[ok]] = True
    return mask


def test_cyan_in_each_rendering_is_exactly_the_roi_splats() -> None:
    cloud = synthetic_scan()
    q = Query(cloud, roi_polygon=ROI_AHEAD)
    v = render_views(q, small_cfg())
    roi = q.roi_points_mask()
    for img, cam in zip(v.images[2:], v.cameras, strict=True):
        expected = _splat_mask(cam, cloud.xyz[roi], v.point_px, img.shape[:2])
        triad = is_colour(img, RED) | is_colour(img, GREEN) | is_colour(img, BLUE)
        cyan = is_colour(img, CYAN)
        assert cyan.sum() > 100
        assert np.array_equal(cyan, expected & ~triad)


def test_triad_colours_point_the_right_way() -> None:
    cfg = small_cfg()
    v = render_views(Query(synthetic_scan(), roi_polygon=ROI_AHEAD), cfg)
    half = cfg.triad_length_m / 2

    def colour_at(view: int, point: tuple[float, float, float]) -> tuple[int, ...]:
        r, c = v.cameras[view].pixels(np.array([point]))[0]
        return tuple(int(x) for x in v.images[view + 2][r, c])

    def screen(view: int, point: tuple[float, float, float]) -> tuple[float, float]:
        u, vv, _ = v.cameras[view].project(np.array([point]))
        return float(u[0]), float(vv[0])

    # Top-down (90, -90): +x red to the right, +y green up.
    assert colour_at(0, (half, 0, 0)) == RED
    assert colour_at(0, (0, half, 0)) == GREEN
    assert screen(0, (half, 0, 0))[0] > screen(0, (0, 0, 0))[0]
    assert screen(0, (0, half, 0))[1] < screen(0, (0, 0, 0))[1]
    # Forward (20, 180): looking along +x, +y (green) to the left, +z (blue) up.
    assert colour_at(1, (0, half, 0)) == GREEN
    assert colour_at(1, (0, 0, half)) == BLUE
    assert screen(1, (0, half, 0))[0] < screen(1, (0, 0, 0))[0]
    assert screen(1, (half, 0, 0))[1] < screen(1, (0, 0, 0))[1]  # +x recedes upward
    # Left side (10, 90): +x (red) points left on screen, +z up.
    assert colour_at(2, (half, 0, 0)) == RED
    assert colour_at(2, (0, 0, half)) == BLUE
    assert screen(2, (half, 0, 0))[0] < screen(2, (0, 0, 0))[0]


def test_rendering_is_deterministic_and_encodes_png() -> None:
    q = Query(synthetic_scan(), roi_polygon=ROI_AHEAD)
    a = render_views(q, small_cfg())
    b = render_views(q, small_cfg())
    assert a.encoded == b.encoded
    assert all(e.startswith(b"\x89PNG\r\n\x1a\n") for e in a.encoded)
    j = render_views(q, small_cfg(image_format="jpeg"))
    assert all(e.startswith(b"\xff\xd8") for e in j.encoded) and j.mime == "image/jpeg"


def test_mask_roi_and_roi_world() -> None:
    cloud = synthetic_scan()
    by_poly = Query(cloud, roi_polygon=ROI_AHEAD, pose=(10.0, 5.0, math.pi / 2))
    world = by_poly.roi_world()
    # Robot at (10, 5) facing +y: robot (3, -1) -> world (11, 8).
    assert np.allclose(world[0], [11.0, 8.0])
    mask = by_poly.roi_points_mask()
    by_mask = Query(cloud, roi_mask=mask, pose=(0.0, 0.0, 0.0))
    assert np.array_equal(by_mask.roi_points_mask(), mask)
    hull = by_mask.roi_world()
    assert hull[:, 0].min() >= 3.0 - 1e-6 and hull[:, 0].max() <= 6.0 + 1e-6
    with pytest.raises(QueryError):
        Query(cloud)
    with pytest.raises(QueryError):
        Query(cloud, roi_mask=np.ones(3, dtype=bool))
    with pytest.raises(QueryError):
        Query(cloud, roi_polygon=np.array([[0.0, 0.0], [1.0, 1.0]]))
    with pytest.raises(QueryError, match="pose"):
        Query(cloud, roi_polygon=ROI_AHEAD).roi_world()


# --- real scans ---------------------------------------------------------------------------


def _check_real(q: Query, tmp: Path, cfg: SemanticConfig) -> None:
    req = prepare_request(q, cfg)
    paths = req.views.save(tmp)
    assert [p.name for p in paths] == [f"{n}.png" for n in VIEW_NAMES]
    assert all(p.stat().st_size > 1000 for p in paths)
    roi = q.roi_points_mask()
    assert roi.sum() > 100
    assert int(is_colour(req.views.images[1], CYAN).sum()) == (
        len({tuple(p) for p in req.views.roi_pixels[roi]}) * req.views.row_scale
    )
    for img in req.views.images[2:]:
        assert is_colour(img, CYAN).sum() > 50
    assert req.payload_bytes() <= 2_000_000


@pytest.mark.sample_data
def test_rellis3d_scan_renders(sample_data: Path, tmp_path: Path) -> None:
    raw = np.fromfile(sample_data / "rellis3d" / "000104.bin", dtype=np.float32).reshape(2048, 64, 4)
    grid = raw.transpose(1, 0, 2).reshape(-1, 4)  # ring index fastest -> (64 rings, 2048 columns)
    xyz = grid[:, :3].copy()
    xyz[(xyz == 0).all(axis=1)] = np.nan  # zeros are no-returns
    cloud = PointCloud.from_columns(xyz, intensity=grid[:, 3], shape=(64, 2048))
    q = Query(cloud, roi_polygon=np.array([[2.0, -2.0], [8.0, -2.0], [8.0, 2.0], [2.0, 2.0]]))
    cfg = SemanticConfig()
    _check_real(q, tmp_path, cfg)
    v = render_views(q, cfg)
    assert v.images[0].shape == (256, 2048, 3)  # 64 rings x4


@pytest.mark.sample_data
@pytest.mark.parametrize("robot", ["marv", "tradr"])
def test_monoforce_scan_renders(sample_data: Path, tmp_path: Path, robot: str) -> None:
    files = glob.glob(str(sample_data / "monoforce" / robot / "clouds" / "*.npz"))
    arr = np.load(files[0])["cloud"]
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
    cloud = PointCloud.from_columns(xyz, intensity=arr["intensity"], shape=(128, 1024))
    assert cloud.dropped_nonfinite > 30000  # NaN no-returns kept as NaN rows
    q = Query(cloud, roi_polygon=np.array([[1.5, -1.5], [6.0, -1.5], [6.0, 1.5], [1.5, 1.5]]))
    _check_real(q, tmp_path, SemanticConfig())


@pytest.mark.sample_data
def test_ouster_pcap_renders(sample_data: Path, tmp_path: Path) -> None:
    pytest.importorskip("ouster.sdk", reason="ouster-sdk not installed")
    from pivot_nav.cloud import read_cloud

    folder = sample_data / "ouster"
    cloud = read_cloud(
        folder / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap", meta=str(folder / "OS-1-128_v2.3.0_1024x10.json")
    )
    assert cloud.shape == (128, 1024)
    q = Query(cloud, roi_polygon=np.array([[2.0, -2.0], [8.0, -2.0], [8.0, 2.0], [2.0, 2.0]]))
    _check_real(q, tmp_path, SemanticConfig())
