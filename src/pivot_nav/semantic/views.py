"""The five LiDAR views of a query (paper section III-B, figure ``fig:gpt_input_image``).

1. The raw intensity image. Organised clouds use their own (H, W) grid; unorganised clouds a
   spherical projection of ``intensity_rings`` x ``intensity_columns`` (elevation spanning the
   data, azimuth +180 deg at the left edge through 0 = +x at the centre to -180 deg at the
   right, nearest return per pixel). Organised images are flipped so the sky is up and the robot's
   left is on the left, and (``center_forward``) rolled so +x is the centre column.
   Contrast stretch: the ``intensity_percentiles`` (default 1st and 99th) of the valid returns map
   to 0 and 1, values are clipped, raised to ``intensity_gamma`` (default 0.5) and scaled to 0..255
   grey; no-return pixels are black. Rows are repeated (``row_scale``) until the image is at
   least ``intensity_min_height`` tall, so 64- and 128-ring images are legible.
2. The same image with every pixel that an ROI point falls in painted cyan (0, 255, 255).
3-5. Orthographic renderings of the robot-frame cloud from (elevation, azimuth) =
   ``view_angles_deg``, default (90, -90) top-down, (20, 180) forward, (10, 90) left side.
   Convention (matplotlib's ``view_init``): the camera sits in direction
   (cos el cos az, cos el sin az, sin el) from the robot origin and looks at it, with +z up on
   screen (for el = 90 the screen's up is +y when az = -90). So (20, 180) is behind the robot
   looking along +x, (10, 90) is on its left looking along -y, (90, -90) is above with +x to the
   right and +y up. Points within ``render_radius_m`` (horizontally, extended to hold the ROI)
   are splatted as squares with a z-buffer and shaded by height (a purple-to-yellow ramp) or
   intensity (grey); in the two side views points more than ``render_clip_behind_m`` behind the
   robot (on the camera's side) are dropped so they do not hide the scene ahead. ROI points are
   drawn cyan on top of the scene, then the axes triad at the origin: red +x, green +y, blue +z.

Images are encoded as PNG (or JPEG) with Pillow. Rendering is deterministic.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config import SemanticConfig
from pivot_nav.semantic.query import Query

__all__ = ["CYAN", "VIEW_NAMES", "Camera", "Views", "encode_image", "render_views"]

CYAN = (0, 255, 255)
RED = (255, 0, 0)
GREEN = (0, 255, 0)
BLUE = (0, 0, 255)
VIEW_NAMES = ("1_intensity", "2_intensity_roi", "3_top", "4_forward", "5_left")

# Purple-to-yellow ramp (close to matplotlib's "plasma"); holds no cyan, red, green or blue.
_RAMP = np.array(
    [
        [13, 8, 135],
        [84, 2, 163],
        [139, 10, 165],
        [185, 50, 137],
        [219, 92, 104],
        [244, 136, 73],
        [254, 188, 43],
        [240, 249, 33],
    ],
    dtype=np.float64,
)

UInt8Image = NDArray[np.uint8]


@dataclass(frozen=True)
class Camera:
    """An orthographic view: screen u = cx + scale * (p . right), v = cy - scale * (p . up)."""

    elevation_deg: float
    azimuth_deg: float
    scale: float
    cx: float
    cy: float
    width: int
    height: int

    def basis(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(right, up, toward-camera) unit vectors in the robot frame."""
        return _basis(self.elevation_deg, self.azimuth_deg)

    def project(
        self, xyz: NDArray[Any]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Float pixel (u, v) and depth (larger = farther from the camera) of (N, 3) points."""
        right, up, toward = self.basis()
        p = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
        u = self.cx + self.scale * (p @ right)
        v = self.cy - self.scale * (p @ up)
        return u, v, -(p @ toward)

    def pixels(self, xyz: NDArray[Any]) -> NDArray[np.int64]:
        """Integer (N, 2) pixel (row, col) of each point's splat corner, as drawn."""
        u, v, _ = self.project(xyz)
        return np.stack([np.floor(v), np.floor(u)], axis=1).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Views:
    """The five images of a query, their encodings and the geometry needed to check them.

    Attributes:
        images: five (H, W, 3) uint8 RGB arrays in the paper's order.
        encoded: the five images encoded as ``mime``.
        mime: ``"image/png"`` or ``"image/jpeg"``.
        cameras: the cameras of renderings 3-5.
        intensity_pixels: (N, 2) (row, col) of each point in image 1 before row scaling, -1 when
            the point is not drawn (no return, or a nearer point won the pixel's intensity).
        roi_pixels: (N, 2) like ``intensity_pixels`` but for every ROI point that falls in a pixel.
        row_scale: how many times each image row was repeated.
        roi_mask: (N,) the ROI points.
        kept_masks: per rendering, (N,) the points that were drawn.
        point_px: splat size of the renderings.
    """

    images: list[UInt8Image]
    encoded: list[bytes]
    mime: str
    cameras: list[Camera]
    intensity_pixels: NDArray[np.int64]
    roi_pixels: NDArray[np.int64]
    row_scale: int
    roi_mask: NDArray[np.bool_]
    kept_masks: list[NDArray[np.bool_]]
    point_px: int

    @property
    def nbytes(self) -> int:
        """Total encoded size of the five images (bytes)."""
        return sum(len(b) for b in self.encoded)

    def data_uris(self) -> list[str]:
        """The five images as ``data:`` URIs (base64)."""
        import base64

        return [f"data:{self.mime};base64,{base64.b64encode(b).decode('ascii')}" for b in self.encoded]

    def save(self, directory: str | Path) -> list[Path]:
        """Write the five images as ``1_intensity.png`` ... ``5_left.png``; return their paths."""
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        ext = "png" if self.mime == "image/png" else "jpg"
        paths = []
        for name, data in zip(VIEW_NAMES, self.encoded, strict=True):
            p = d / f"{name}.{ext}"
            p.write_bytes(data)
            paths.append(p)
        return paths


def render_views(query: Query, cfg: SemanticConfig | None = None) -> Views:
    """Render and encode the five views of ``query`` (see the module docstring)."""
    cfg = cfg or SemanticConfig()
    valid = query.valid_points()
    roi = query.roi_points_mask()
    base, pix, roi_pix = _intensity_image(query, valid, roi, cfg)
    row_scale = max(1, math.ceil(cfg.intensity_min_height / base.shape[0]))
    img1 = np.repeat(np.repeat(base[:, :, None], 3, axis=2), row_scale, axis=0)
    img2_base = np.repeat(base[:, :, None], 3, axis=2)
    ok = roi_pix[:, 0] >= 0
    img2_base[roi_pix[ok, 0], roi_pix[ok, 1]] = CYAN
    img2 = np.repeat(img2_base, row_scale, axis=0)

    images: list[UInt8Image] = [img1, img2]
    cameras: list[Camera] = []
    kept_masks: list[NDArray[np.bool_]] = []
    colours = _point_colours(query, valid, cfg)
    radius = _scene_radius(query, roi, cfg)
    # Shared by the three renderings: float64 points and which lie within the scene radius.
    xyz = query.cloud.xyz.astype(np.float64)
    near = valid.copy()
    near[valid] = np.hypot(xyz[valid, 0], xyz[valid, 1]) <= radius
    for elev, azim in cfg.view_angles_deg:
        img, cam, kept = _render(xyz, near, roi, colours, float(elev), float(azim), cfg)
        images.append(img)
        cameras.append(cam)
        kept_masks.append(kept)
    # Image 1 is grey by construction; the others carry cyan or coloured points.
    encoded = [encode_image(im, cfg, grey=k == 0) for k, im in enumerate(images)]
    return Views(
        images=images,
        encoded=encoded,
        mime="image/png" if cfg.image_format == "png" else "image/jpeg",
        cameras=cameras,
        intensity_pixels=pix,
        roi_pixels=roi_pix,
        row_scale=row_scale,
        roi_mask=roi,
        kept_masks=kept_masks,
        point_px=cfg.render_point_px,
    )


# zlib strategies for PNG: run-length matching suits the renderings' flat backgrounds and
# encodes ~20 % faster than the default for ~20 % more bytes (still lossless).
_ZLIB_STRATEGY = {"default": -1, "filtered": 1, "rle": 3}


def encode_image(image: UInt8Image, cfg: SemanticConfig | None = None, *, grey: bool | None = None) -> bytes:
    """PNG or JPEG bytes of an (H, W, 3) uint8 image (Pillow)."""
    from PIL import Image

    cfg = cfg or SemanticConfig()
    buf = io.BytesIO()
    arr = np.ascontiguousarray(image)
    if grey is None:  # callers that know skip this full-image comparison
        grey = bool((arr[:, :, 0] == arr[:, :, 1]).all() and (arr[:, :, 1] == arr[:, :, 2]).all())
    # A grey image is encoded as one channel: same picture, a third of the work.
    pil = Image.fromarray(arr[:, :, 0], mode="L") if grey else Image.fromarray(arr, mode="RGB")
    if cfg.image_format == "png":
        pil.save(
            buf,
            format="PNG",
            compress_level=cfg.png_compress_level,
            compress_type=_ZLIB_STRATEGY[cfg.png_zlib_strategy],
        )
    else:
        pil.save(buf, format="JPEG", quality=cfg.jpeg_quality)
    return buf.getvalue()


# --- views 1 and 2 -----------------------------------------------------------------------


def _stretch(values: NDArray[Any], cfg: SemanticConfig) -> NDArray[np.float64]:
    """Percentile stretch + gamma to [0, 1] (the documented contrast stretch)."""
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        return v
    lo, hi = np.percentile(v, cfg.intensity_percentiles)
    if not hi > lo:
        hi = lo + 1.0
    out: NDArray[np.float64] = np.clip((v - lo) / (hi - lo), 0.0, 1.0) ** cfg.intensity_gamma
    return out


def _intensity_source(query: Query, valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Intensity per point; the range when the cloud has no intensity channel."""
    c = query.cloud
    if c.intensity is not None:
        return np.asarray(c.intensity, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.asarray(np.linalg.norm(c.xyz.astype(np.float64), axis=1))


def _intensity_image(
    query: Query, valid: NDArray[np.bool_], roi: NDArray[np.bool_], cfg: SemanticConfig
) -> tuple[UInt8Image, NDArray[np.int64], NDArray[np.int64]]:
    """Base-resolution grey image, the pixel of each drawn point, the pixel of each ROI point."""
    c = query.cloud
    n = len(c)
    xyz = c.xyz.astype(np.float64)
    inten = _intensity_source(query, valid)
    good = valid & np.isfinite(inten)
    if c.shape is not None:
        h, w = c.shape
        rows, cols = np.divmod(np.arange(n, dtype=np.int64), w)
        rows, cols = _orient_organised(xyz, good, rows, cols, h, w, cfg.center_forward)
    else:
        h, w = cfg.intensity_rings, cfg.intensity_columns
        rows = np.full(n, -1, dtype=np.int64)
        cols = np.full(n, -1, dtype=np.int64)
        if good.any():
            p = xyz[good]
            az = np.arctan2(p[:, 1], p[:, 0])
            el = np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1]))
            e0, e1 = float(el.min()), float(el.max())
            span = e1 - e0 if e1 > e0 else 1.0
            rows[good] = np.clip(np.rint((e1 - el) / span * (h - 1)), 0, h - 1).astype(np.int64)
            cols[good] = np.floor((math.pi - az) / (2 * math.pi) * w).astype(np.int64) % w
    img = np.zeros((h, w), dtype=np.uint8)
    pix = np.full((n, 2), -1, dtype=np.int64)
    roi_pix = np.full((n, 2), -1, dtype=np.int64)
    idx = np.flatnonzero(good)
    if idx.size == 0:
        return img, pix, roi_pix
    if c.shape is not None:
        win = idx  # one point per pixel: every row is only rolled
    else:
        # Nearest return per pixel.
        flat = rows[idx] * w + cols[idx]
        rng_ = np.linalg.norm(xyz[idx], axis=1)
        order = np.lexsort((idx, rng_, flat))
        first = np.ones(order.size, dtype=bool)
        first[1:] = flat[order][1:] != flat[order][:-1]
        win = idx[order[first]]
    grey = np.rint(255.0 * _stretch(inten[good], cfg)).astype(np.uint8)
    grey_of = np.zeros(n, dtype=np.uint8)
    grey_of[idx] = grey
    img[rows[win], cols[win]] = grey_of[win]
    pix[win, 0] = rows[win]
    pix[win, 1] = cols[win]
    r_idx = np.flatnonzero(good & roi)
    roi_pix[r_idx, 0] = rows[r_idx]
    roi_pix[r_idx, 1] = cols[r_idx]
    return img, pix, roi_pix


def _orient_organised(
    xyz: NDArray[np.float64],
    good: NDArray[np.bool_],
    rows: NDArray[np.int64],
    cols: NDArray[np.int64],
    h: int,
    w: int,
    center_forward: bool,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Flip/roll the organised grid so the sky is up, the left is left and +x is centred."""
    if not good.any():
        return rows, cols
    rows_orig = rows
    p = xyz[good]
    r, c = rows[good], cols[good]
    present = np.bincount(r, minlength=h) > 0
    # The two orientation decisions are single signs: every 7th point (co-prime with any
    # power-of-two width, so all columns are sampled) decides them as well as all points.
    sub = slice(None, None, 7)
    ps, rs, cs = p[sub], r[sub], c[sub]
    el = np.arctan2(ps[:, 2], np.hypot(ps[:, 0], ps[:, 1]))
    row_el = np.bincount(rs, weights=el, minlength=h) / np.maximum(np.bincount(rs, minlength=h), 1)
    ri = np.flatnonzero(np.bincount(rs, minlength=h) > 0)
    if ri.size >= 2 and np.polyfit(ri.astype(np.float64), row_el[ri], 1)[0] > 0:
        rows = h - 1 - rows
    az_s = np.arctan2(ps[:, 1], ps[:, 0])
    cnt = np.bincount(cs, minlength=w)
    sx = np.bincount(cs, weights=np.cos(az_s), minlength=w)
    sy = np.bincount(cs, weights=np.sin(az_s), minlength=w)
    az = np.arctan2(p[:, 1], p[:, 0])
    ci = np.flatnonzero(cnt > 0)
    if ci.size >= 2:
        step = np.angle(np.exp(1j * np.diff(np.arctan2(sy[ci], sx[ci]))))
        if np.median(step) > 0:  # azimuth grows to the right: mirror so the left is on the left
            cols = w - 1 - cols
    # Destagger: roll each row so its columns sit at their azimuth (+x in the centre column).
    c = cols[good]
    ideal = (math.pi - az) / (2 * math.pi) * w
    ang = 2 * math.pi * (ideal - 0.5 - c) / w  # column c spans [c, c + 1) of ideal
    shift_rad = np.arctan2(
        np.bincount(r, weights=np.sin(ang), minlength=h), np.bincount(r, weights=np.cos(ang), minlength=h)
    )
    shift = np.rint(shift_rad * w / (2 * math.pi)).astype(np.int64)
    if not center_forward:
        shift -= int(np.median(shift[present]))
    cols = (cols + shift[rows_orig]) % w
    return rows, cols


# --- views 3 to 5 ------------------------------------------------------------------------


def _basis(
    elev_deg: float, azim_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    el, az = math.radians(elev_deg), math.radians(azim_deg)
    toward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.array([-math.sin(az), math.cos(az), 0.0])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    return right, up, toward


def _scene_radius(query: Query, roi: NDArray[np.bool_], cfg: SemanticConfig) -> float:
    radius = cfg.render_radius_m
    if roi.any():
        far = float(np.hypot(query.cloud.xyz[roi, 0], query.cloud.xyz[roi, 1]).max())
        radius = max(radius, far + 2.0)
    return radius


def _point_colours(query: Query, valid: NDArray[np.bool_], cfg: SemanticConfig) -> UInt8Image:
    n = len(query.cloud)
    out = np.zeros((n, 3), dtype=np.uint8)
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        return out
    if cfg.render_shading == "intensity":
        g = np.rint(25 + 200 * _stretch(_intensity_source(query, valid)[idx], cfg)).astype(np.uint8)
        out[idx] = g[:, None]
        return out
    z = query.cloud.xyz[idx, 2].astype(np.float64)
    lo, hi = np.percentile(z, [2.0, 98.0])
    t = np.clip((z - lo) / (hi - lo if hi > lo else 1.0), 0.0, 1.0) * (len(_RAMP) - 1)
    k = np.minimum(t.astype(np.int64), len(_RAMP) - 2)
    f = (t - k)[:, None]
    out[idx] = np.rint(_RAMP[k] * (1 - f) + _RAMP[k + 1] * f).astype(np.uint8)
    return out


def _render(
    xyz: NDArray[np.float64],
    near: NDArray[np.bool_],
    roi: NDArray[np.bool_],
    colours: UInt8Image,
    elev: float,
    azim: float,
    cfg: SemanticConfig,
) -> tuple[UInt8Image, Camera, NDArray[np.bool_]]:
    keep = near.copy()
    right, up, toward = _basis(elev, azim)
    if cfg.render_clip_behind_m is not None and abs(elev) < 80.0:
        horiz = np.array([toward[0], toward[1], 0.0])
        horiz /= np.linalg.norm(horiz)
        keep[keep] = xyz[keep] @ horiz <= cfg.render_clip_behind_m
    keep |= roi
    kept_idx = np.flatnonzero(keep)
    p = xyz[kept_idx]
    su, sv = p @ right, p @ up
    # Framing: robust extent of the drawn points, always including the triad and the ROI.
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64) * cfg.triad_length_m
    extra = np.vstack([tri, xyz[roi]]) if roi.any() else tri
    eu, ev = extra @ right, extra @ up
    if su.size:
        # A fixed stride subsample frames as well as all points and keeps this cheap.
        stride = max(1, su.size // 20000)
        u_lo, u_hi = np.percentile(su[::stride], [0.5, 99.5])
        v_lo, v_hi = np.percentile(sv[::stride], [0.5, 99.5])
    else:
        u_lo = u_hi = v_lo = v_hi = 0.0
    u_lo, u_hi = min(u_lo, eu.min()), max(u_hi, eu.max())
    v_lo, v_hi = min(v_lo, ev.min()), max(v_hi, ev.max())
    bw, bh = max(u_hi - u_lo, 1e-3), max(v_hi - v_lo, 1e-3)
    width = cfg.render_width
    height = int(np.clip(round(width * bh / bw), width // 2, width))
    margin = 12
    scale = min((width - 2 * margin) / bw, (height - 2 * margin) / bh)
    cam = Camera(
        elevation_deg=elev,
        azimuth_deg=azim,
        scale=float(scale),
        cx=float(width / 2 - scale * (u_lo + u_hi) / 2),
        cy=float(height / 2 + scale * (v_lo + v_hi) / 2),
        width=width,
        height=height,
    )
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = np.asarray(cfg.render_background, dtype=np.uint8)
    scene = kept_idx[~roi[kept_idx]]
    _splat(img, cam, xyz[scene], colours[scene], cfg.render_point_px, depth_test=True)
    roi_idx = np.flatnonzero(roi)
    if roi_idx.size:
        cyan = np.tile(np.asarray(CYAN, dtype=np.uint8), (roi_idx.size, 1))
        _splat(img, cam, xyz[roi_idx], cyan, cfg.render_point_px, depth_test=False)
    _draw_triad(img, cam, cfg.triad_length_m)
    return img, cam, keep


def _splat(
    img: UInt8Image,
    cam: Camera,
    pts: NDArray[np.float64],
    colours: UInt8Image,
    size: int,
    *,
    depth_test: bool,
) -> None:
    """Draw each point as a ``size`` x ``size`` square; the nearest point wins each pixel."""
    if pts.shape[0] == 0:
        return
    from pivot_nav.semantic._kernels import splat_zbuffer

    h, w = img.shape[:2]
    u, v, depth = cam.project(pts)
    r0 = np.floor(v).astype(np.int64)
    c0 = np.floor(u).astype(np.int64)
    winner = splat_zbuffer(r0, c0, depth, h, w, size, depth_test)
    hit = np.flatnonzero(winner >= 0)
    img.reshape(-1, 3)[hit] = colours[winner[hit]]


def _draw_triad(img: UInt8Image, cam: Camera, length: float) -> None:
    """Axes at the robot origin, drawn over everything: blue +z first, then green +y, red +x."""
    for axis, colour in ((2, BLUE), (1, GREEN), (0, RED)):
        end = np.zeros(3)
        end[axis] = length
        _draw_segment(img, cam, np.zeros(3), end, colour, thickness=4)


def _draw_segment(
    img: UInt8Image,
    cam: Camera,
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    colour: tuple[int, int, int],
    *,
    thickness: int,
) -> None:
    h, w = img.shape[:2]
    u, v, _ = cam.project(np.vstack([a, b]))
    n = max(2, math.ceil(2 * math.hypot(u[1] - u[0], v[1] - v[0])))
    t = np.linspace(0.0, 1.0, n)
    uu = u[0] + t * (u[1] - u[0])
    vv = v[0] + t * (v[1] - v[0])
    half = thickness // 2
    offs = np.arange(-half, thickness - half)
    rr = (np.floor(vv)[:, None, None] + offs[None, :, None]).astype(np.int64)
    cc = (np.floor(uu)[:, None, None] + offs[None, None, :]).astype(np.int64)
    rr, cc = np.broadcast_arrays(rr, cc)
    rr, cc = rr.ravel(), cc.ravel()
    ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
    img[rr[ok], cc[ok]] = colour
