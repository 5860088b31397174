"""numba kernel of the robot's physics: sub-steps of the drive under one velocity command.

The model is :class:`~pivot_nav.sim.robot.Robot`'s (see its module docstring); this kernel runs
its sub-steps without going back to Python between them. Array layouts:

* ``state`` (10,) float64 ``(x, y, yaw, z, roll, pitch, v, omega, v_wheel, accel)``, updated in
  place;
* ``prm`` (:data:`N_PRM`,) float64, see :data:`PRM_FIELDS`;
* the result (n, :data:`N_OUT`) float64, one row per sub-step after it, see :data:`OUT_FIELDS`.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

from pivot_nav.sim._cells import footprint_blocked, footprint_surface, posed_ground_heights

__all__ = ["N_OUT", "N_PRM", "OUT_FIELDS", "PRM_FIELDS", "advance", "settle"]

PRM_FIELDS = (
    "accel_time_constant", "max_accel", "slope_slip_gain", "slip_noise", "mass", "width", "length",
    "idle_power", "drivetrain_efficiency", "battery_voltage", "internal_resistance", "current_noise",
    "voltage_noise", "collision_height", "height", "rest_speed", "gravity",
)  # fmt: skip
N_PRM = len(PRM_FIELDS)
OUT_FIELDS = (
    "x", "y", "yaw", "z", "roll", "pitch", "v", "omega", "v_wheel", "accel", "slip", "voltage",
    "current", "power_w", "collided", "material", "rolling_resistance", "roughness", "surface_slip",
    "friction", "drag", "grade",
)  # fmt: skip
N_OUT = len(OUT_FIELDS)


@numba.njit(cache=True, inline="always")
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


@numba.njit(cache=True)
def settle(
    slope_pts: Any,
    x: float,
    y: float,
    yaw: float,
    ox: float,
    oy: float,
    res: float,
    ground_z: Any,
    length: float,
    width: float,
) -> tuple[float, float, float]:
    """(z, pitch, roll) of the body on the ground under its front, back, left and right points
    (``slope_pts``, body frame) at the pose (x, y, yaw)."""
    zs = posed_ground_heights(slope_pts, x, y, yaw, ox, oy, res, ground_z)
    return 0.5 * (zs[0] + zs[1]), -math.atan2(zs[0] - zs[1], length), math.atan2(zs[2] - zs[3], width)


@numba.njit(cache=True)
def advance(
    n: int,
    dt: float,
    v_cmd: float,
    omega_cmd: float,
    state: Any,
    noise: Any,
    prm: Any,
    surface_pts: Any,
    contact_pts: Any,
    slope_pts: Any,
    ox: float,
    oy: float,
    res: float,
    obj_mat: Any,
    obj_top: Any,
    obj_bottom: Any,
    ground_z: Any,
    ground_mat: Any,
    default_material: int,
    no_material: int,
    traversable: Any,
    surface_props: Any,
    drag: Any,
) -> Any:
    """``n`` sub-steps of ``dt`` under the (clamped) command; ``noise`` (n, 3) standard normals
    (slip, current, voltage) in the order the model draws them."""
    tau, max_accel, slope_gain, slip_noise = prm[0], prm[1], prm[2], prm[3]
    mass, width, length = prm[4], prm[5], prm[6]
    idle, eff, v_oc, r_int = prm[7], prm[8], prm[9], prm[10]
    current_noise, voltage_noise, clearance = prm[11], prm[12], prm[13]
    height, rest, gravity = prm[14], prm[15], prm[16]
    out = np.empty((n, N_OUT))
    two_pi = 2.0 * math.pi
    for k in range(n):
        x, y, yaw, z, roll, pitch = state[0], state[1], state[2], state[3], state[4], state[5]
        v_old, v_wheel_old = state[6], state[8]
        # The surface under the footprint at the pose the step starts from.
        material, means, veg_drag = footprint_surface(
            surface_pts, x, y, yaw, ox, oy, res, obj_mat, ground_mat, default_material, no_material,
            traversable, surface_props, drag,
        )  # fmt: skip
        rr, rough, s_slip, friction = means[0], means[1], means[2], means[3]
        grade = -math.tan(pitch)
        # Wheel speed: first-order lag with an acceleration limit.
        dv = (v_cmd - v_wheel_old) * (1.0 - math.exp(-dt / tau))
        dv = _clamp(dv, -max_accel * dt, max_accel * dt)
        v_wheel = v_wheel_old + dv
        if v_cmd == 0.0 and abs(v_wheel) < rest:
            dv, v_wheel = -v_wheel_old, 0.0
        slip = s_slip + slope_gain * max(grade, 0.0) + slip_noise * noise[k, 0]
        slip = _clamp(slip, 0.0, 0.95)
        v = v_wheel * (1.0 - slip)
        omega = omega_cmd * (1.0 - 0.5 * slip)
        moved = v != 0.0 or omega != 0.0
        if moved:
            yaw_mid = yaw + 0.5 * omega * dt
            nx = x + v * math.cos(yaw_mid) * dt
            ny = y + v * math.sin(yaw_mid) * dt
            nyaw = (yaw + omega * dt + math.pi) % two_pi - math.pi
        else:
            nx, ny, nyaw = x, y, yaw
        collided = footprint_blocked(
            contact_pts, nx, ny, nyaw, ox, oy, res, obj_mat, obj_top, obj_bottom, ground_z,
            no_material, traversable, clearance, height,
        )  # fmt: skip
        accel = (v - v_old) / dt
        wheel_accel = dv / dt
        if collided:
            v_wheel, v, omega, accel, wheel_accel = 0.0, 0.0, 0.0, -v_old / dt, 0.0
        elif moved:
            x, y, yaw = nx, ny, nyaw
            z, pitch, roll = settle(slope_pts, x, y, yaw, ox, oy, res, ground_z, length, width)
        # Electrical power: idle + (rolling + grade + drag + inertia) x wheel speed + turning loss.
        mg = mass * gravity
        cos_t = 1.0 / math.sqrt(1.0 + grade**2)
        force = mg * rr * cos_t + mg * grade * cos_t + veg_drag * abs(v_wheel) + mass * wheel_accel
        p_drive = max(force * abs(v_wheel), 0.0)
        p_turn = 0.25 * mg * friction * (width / 2) * abs(omega)
        p = idle + (p_drive + p_turn) / eff
        disc = max(v_oc * v_oc - 4.0 * r_int * p, 0.0)
        current = (v_oc - math.sqrt(disc)) / (2.0 * r_int) if r_int > 0 else p / v_oc
        voltage = v_oc - r_int * current
        current = current + current_noise * noise[k, 1]
        voltage = voltage + voltage_noise * noise[k, 2]
        state[0], state[1], state[2], state[3], state[4], state[5] = x, y, yaw, z, roll, pitch
        state[6], state[7], state[8], state[9] = v, omega, v_wheel, accel
        row = out[k]
        row[0], row[1], row[2], row[3], row[4], row[5] = x, y, yaw, z, roll, pitch
        row[6], row[7], row[8], row[9], row[10] = v, omega, v_wheel, accel, slip
        row[11], row[12], row[13] = voltage, current, voltage * current
        row[14] = 1.0 if collided else 0.0
        row[15], row[16], row[17], row[18], row[19], row[20], row[21] = (
            float(material), rr, rough, s_slip, friction, veg_drag, grade,
        )  # fmt: skip
    return out
