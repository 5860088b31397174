"""numba ray marcher over the 2.5-D world layers (two-level DDA: coarse blocks, then cells)."""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

__all__ = ["finish_scan", "march_rays"]

_INF = np.inf


@numba.njit(cache=True, inline="always")
def _ground_cos(gz: Any, i: int, j: int, res: float, dx: float, dy: float, dz: float) -> float:
    h, w = gz.shape
    i0, i1 = max(i - 1, 0), min(i + 1, h - 1)
    j0, j1 = max(j - 1, 0), min(j + 1, w - 1)
    sx = (gz[i, j1] - gz[i, j0]) / (max(j1 - j0, 1) * res)
    sy = (gz[i1, j] - gz[i0, j]) / (max(i1 - i0, 1) * res)
    n = math.sqrt(sx * sx + sy * sy + 1.0)
    return float(abs(-sx * dx - sy * dy + dz) / n)


@numba.njit(cache=True, parallel=True)
def march_rays(
    origin: Any,
    rot: Any,
    dirs: Any,
    tau: Any,
    ground_z: Any,
    ground_mat: Any,
    obj_bottom: Any,
    obj_top: Any,
    obj_mat: Any,
    obj_density: Any,
    block_zmax: Any,
    block: int,
    x0: float,
    y0: float,
    res: float,
    stop_rate: Any,
    max_range: float,
    z_ceiling: float,
    default_mat: int,
    porous_cos: float,
    out_range: Any,
    out_mat: Any,
    out_cos: Any,
) -> None:
    """March each ray from ``origin`` along ``rot @ dirs[k]`` (unit sensor-frame directions).

    ``tau`` (N,) are Exp(1) optical-depth budgets: a ray stops inside porous material when the
    accumulated stop rate times length exceeds its budget. Results: range (NaN: no return),
    material id (255: none) and the cosine of the incidence angle.
    """
    h, w = ground_z.shape
    bh, bw = block_zmax.shape
    bres = block * res
    ox, oy, oz = origin[0], origin[1], origin[2]
    gx_max = x0 + w * res
    gy_max = y0 + h * res
    n = dirs.shape[0]
    for k in numba.prange(n):
        sx, sy, sz = dirs[k, 0], dirs[k, 1], dirs[k, 2]
        dx = rot[0, 0] * sx + rot[0, 1] * sy + rot[0, 2] * sz
        dy = rot[1, 0] * sx + rot[1, 1] * sy + rot[1, 2] * sz
        dz = rot[2, 0] * sx + rot[2, 1] * sy + rot[2, 2] * sz
        out_range[k] = np.nan
        out_mat[k] = 255
        out_cos[k] = 0.0
        budget = tau[k]
        depth = 0.0
        # Extent of the ray inside the raster (slab test in xy).
        t_in, t_out = 0.0, max_range
        if dx != 0.0:
            ta, tb = (x0 - ox) / dx, (gx_max - ox) / dx
            if ta > tb:
                ta, tb = tb, ta
            t_in, t_out = max(t_in, ta), min(t_out, tb)
        elif not (x0 <= ox < gx_max):
            t_out = -1.0
        if dy != 0.0:
            ta, tb = (y0 - oy) / dy, (gy_max - oy) / dy
            if ta > tb:
                ta, tb = tb, ta
            t_in, t_out = max(t_in, ta), min(t_out, tb)
        elif not (y0 <= oy < gy_max):
            t_out = -1.0
        if dz > 0.0:
            t_out = min(t_out, (z_ceiling - oz) / dz)
        hit = False
        if t_out > t_in:
            # Coarse DDA over blocks.
            px, py = ox + (t_in + 1e-9) * dx, oy + (t_in + 1e-9) * dy
            bx = min(max(int((px - x0) / bres), 0), bw - 1)
            by = min(max(int((py - y0) / bres), 0), bh - 1)
            sbx = 1 if dx > 0 else -1
            sby = 1 if dy > 0 else -1
            tmx = ((x0 + (bx + (1 if dx > 0 else 0)) * bres) - ox) / dx if dx != 0.0 else _INF
            tmy = ((y0 + (by + (1 if dy > 0 else 0)) * bres) - oy) / dy if dy != 0.0 else _INF
            tdx = bres / abs(dx) if dx != 0.0 else _INF
            tdy = bres / abs(dy) if dy != 0.0 else _INF
            t = t_in
            baxis = 2
            while t < t_out and not hit:
                tb_end = min(tmx, tmy, t_out)
                za, zb = oz + t * dz, oz + tb_end * dz
                zlow = za if za < zb else zb
                if zlow <= block_zmax[by, bx]:
                    # Fine DDA over the cells of this block.
                    qx, qy = ox + (t + 1e-9) * dx, oy + (t + 1e-9) * dy
                    j = min(max(int((qx - x0) / res), bx * block), min(bx * block + block, w) - 1)
                    i = min(max(int((qy - y0) / res), by * block), min(by * block + block, h) - 1)
                    fmx = ((x0 + (j + (1 if dx > 0 else 0)) * res) - ox) / dx if dx != 0.0 else _INF
                    fmy = ((y0 + (i + (1 if dy > 0 else 0)) * res) - oy) / dy if dy != 0.0 else _INF
                    fdx = res / abs(dx) if dx != 0.0 else _INF
                    fdy = res / abs(dy) if dy != 0.0 else _INF
                    tc = t
                    # Axis crossed to enter the current cell (0: x, 1: y, 2: none / start).
                    axis = baxis
                    while tc < tb_end:
                        tce = min(fmx, fmy, tb_end)
                        z0 = oz + tc * dz
                        gz = ground_z[i, j]
                        if z0 < gz:
                            # Entered below this cell's ground: a step face.
                            out_range[k] = tc
                            out_mat[k] = ground_mat[i, j]
                            out_cos[k] = abs(dx) if axis == 0 else (abs(dy) if axis == 1 else 1.0)
                            hit = True
                            break
                        m = obj_mat[i, j]
                        if m != 255:
                            ob, ot = obj_bottom[i, j], obj_top[i, j]
                            if dz != 0.0:
                                ta = (ob - oz) / dz
                                tb = (ot - oz) / dz
                                if ta > tb:
                                    ta, tb = tb, ta
                            elif ob <= z0 <= ot:
                                ta, tb = tc, tce
                            else:
                                ta, tb = 1.0, 0.0
                            ta = max(ta, tc)
                            tb = min(tb, tce)
                            if tb >= ta:
                                rate = stop_rate[m] * obj_density[i, j]
                                if rate == _INF:
                                    out_range[k] = ta
                                    out_mat[k] = m
                                    if ta > tc:
                                        out_cos[k] = abs(dz)
                                    else:
                                        out_cos[k] = abs(dx) if axis == 0 else (abs(dy) if axis == 1 else 1.0)
                                    hit = True
                                    break
                                if rate > 0.0:
                                    seg = (tb - ta) * rate
                                    if depth + seg >= budget:
                                        out_range[k] = ta + (budget - depth) / rate
                                        out_mat[k] = m
                                        out_cos[k] = porous_cos
                                        hit = True
                                        break
                                    depth += seg
                        if dz < 0.0:
                            tg = (gz - oz) / dz
                            if tg <= tce:
                                out_range[k] = max(tg, tc)
                                out_mat[k] = ground_mat[i, j]
                                out_cos[k] = _ground_cos(ground_z, i, j, res, dx, dy, dz)
                                hit = True
                                break
                        # Step to the next cell; leave when it is outside the block.
                        if fmx < fmy:
                            j += sbx
                            tc = fmx
                            fmx += fdx
                            axis = 0
                        else:
                            i += sby
                            tc = fmy
                            fmy += fdy
                            axis = 1
                        if j < bx * block or j >= min(bx * block + block, w):
                            break
                        if i < by * block or i >= min(by * block + block, h):
                            break
                if hit:
                    break
                if tmx < tmy:
                    bx += sbx
                    t = tmx
                    tmx += tdx
                    baxis = 0
                else:
                    by += sby
                    t = tmy
                    tmy += tdy
                    baxis = 1
                if bx < 0 or bx >= bw or by < 0 or by >= bh:
                    break
        if not hit and dz < 0.0:
            # Outside the raster the ground is flat at z = 0 with the default material.
            tg = -oz / dz
            if tg <= max_range and (tg >= t_out or t_out <= t_in):
                out_range[k] = tg
                out_mat[k] = default_mat
                out_cos[k] = -dz


@numba.njit(cache=True)
def finish_scan(
    rng_m: Any,
    mat: Any,
    cos: Any,
    dirs: Any,
    reflectivity: Any,
    range_noise: Any,
    intensity_noise: Any,
    min_range: float,
    max_range: float,
    scale: float,
    half_range: float,
    xyz: Any,
    intensity: Any,
) -> int:
    """Noisy points (sensor frame), intensity and material of marched rays; returns no-return count."""
    n = rng_m.shape[0]
    missing = 0
    for k in range(n):
        r = rng_m[k] + range_noise[k]
        if not (r >= min_range and r <= max_range):
            xyz[k, 0] = np.nan
            xyz[k, 1] = np.nan
            xyz[k, 2] = np.nan
            intensity[k] = 0.0
            mat[k] = 255
            missing += 1
            continue
        xyz[k, 0] = dirs[k, 0] * r
        xyz[k, 1] = dirs[k, 1] * r
        xyz[k, 2] = dirs[k, 2] * r
        c = min(max(cos[k], 0.0), 1.0)
        q = r / half_range
        v = scale * reflectivity[mat[k]] * (0.3 + 0.7 * c) / (1.0 + q * q) + intensity_noise[k]
        intensity[k] = v if v > 0.0 else 0.0
    return missing
