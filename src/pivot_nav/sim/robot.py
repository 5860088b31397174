"""Warthog-sized skid-steer robot: unicycle kinematics, slip, drag, power draw, collisions, IMU signal.

The wheels follow the commanded speed with a first-order lag and an acceleration limit; the body
moves at the wheel speed times (1 - slip), where slip grows with the material's slip tendency
and the uphill grade. Electrical power is idle draw plus (rolling resistance + grade + vegetation
drag + inertia) times wheel speed plus a skid-steer turning loss, over the drive-train efficiency.
Footprint contact with a non-traversable object in the robot's height band is a collision: the
move is undone and the robot stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.robot import RobotConfig
from pivot_nav.config.sim import ResponseConfig
from pivot_nav.sim.materials import NO_MATERIAL
from pivot_nav.sim.world import World

__all__ = ["GRAVITY", "Robot", "RobotState", "Surface"]

GRAVITY = 9.80665

#: Wheel speed (m/s) below which wheels commanded to stop are at rest.
_REST_SPEED = 1e-3


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


@dataclass
class RobotState:
    """True state of the robot in the world (odom) frame."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    z: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    v_wheel: float = 0.0
    accel: float = 0.0


@dataclass(frozen=True)
class Surface:
    """Footprint-averaged terrain the robot is on."""

    material: int
    rolling_resistance: float
    roughness: float
    slip: float
    friction: float
    drag: float
    grade: float


@dataclass
class Robot:
    """Physics of the platform on a :class:`World`; :meth:`step` advances it by ``dt``."""

    robot: RobotConfig
    response: ResponseConfig
    state: RobotState = field(default_factory=RobotState)
    slip: float = 0.0
    power_w: float = 0.0
    voltage: float = 48.0
    current: float = 0.0
    surface: Surface | None = None
    collided: bool = False

    def __post_init__(self) -> None:
        L, W = self.robot.length, self.robot.width
        # Footprint samples: a 5 x 5 interior grid for the surface, the perimeter for contact.
        gx, gy = np.meshgrid(np.linspace(-0.4 * L, 0.4 * L, 5), np.linspace(-0.4 * W, 0.4 * W, 5))
        self._surface_pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        step = 0.08
        nx, ny = max(2, int(np.ceil(L / step)) + 1), max(2, int(np.ceil(W / step)) + 1)
        xs, ys = np.linspace(-L / 2, L / 2, nx), np.linspace(-W / 2, W / 2, ny)
        edge = [np.stack([xs, np.full(nx, -W / 2)], 1), np.stack([xs, np.full(nx, W / 2)], 1)]
        edge += [np.stack([np.full(ny, -L / 2), ys], 1), np.stack([np.full(ny, L / 2), ys], 1)]
        inner = np.stack(np.meshgrid(xs[::3], ys[::3]), -1).reshape(-1, 2)
        self._contact_pts = np.concatenate([*edge, inner], axis=0)
        self._slope_pts = np.array([[L / 2, 0.0], [-L / 2, 0.0], [0.0, W / 2], [0.0, -W / 2]])
        self.voltage = self.response.battery_voltage
        rc, rsp = self.robot, self.response
        self._prm = np.array(
            [
                rsp.accel_time_constant, rsp.max_accel, rsp.slope_slip_gain, rsp.slip_noise, rc.mass,
                rc.width, rc.length, rsp.idle_power, rsp.drivetrain_efficiency, rsp.battery_voltage,
                rsp.internal_resistance, rsp.current_noise, rsp.voltage_noise, rsp.collision_height,
                rc.height, _REST_SPEED, GRAVITY,
            ],
            dtype=np.float64,
        )  # fmt: skip

    def collides(self, world: World, x: float, y: float, yaw: float) -> bool:
        """True when the footprint at (x, y, yaw) touches a non-traversable object in its height band."""
        return world.footprint_blocked(
            self._contact_pts, x, y, yaw, clearance=self.response.collision_height, height=self.robot.height
        )

    def settle(self, world: World) -> None:
        """Set z, roll and pitch from the ground under the footprint."""
        from pivot_nav.sim._physics import settle

        st = self.state
        st.z, st.pitch, st.roll = settle(
            self._slope_pts, st.x, st.y, st.yaw, float(world.origin[0]), float(world.origin[1]),
            float(world.resolution), world.ground_z, self.robot.length, self.robot.width,
        )  # fmt: skip

    def surface_at(self, world: World) -> Surface:
        """Footprint-averaged material parameters and the uphill grade along the heading."""
        st = self.state
        material, means, veg_drag = world.footprint_surface(self._surface_pts, st.x, st.y, st.yaw)
        # Traversable objects (vegetation, curbs) are what the wheels and the body push through.
        rr, rough, slip, friction = (float(v) for v in means[:4])
        return Surface(material, rr, rough, slip, friction, veg_drag, -math.tan(st.pitch))

    def step(self, world: World, v_cmd: float, omega_cmd: float, dt: float, rng: np.random.Generator) -> bool:
        """Advance by ``dt`` under a velocity command; returns True when the move collided."""
        self.load(self.advance(world, v_cmd, omega_cmd, dt, 1, rng)[-1])
        return self.collided

    def advance(
        self, world: World, v_cmd: float, omega_cmd: float, dt: float, n: int, rng: np.random.Generator
    ) -> NDArray[np.float64]:
        """``n`` steps of ``dt`` under one velocity command, in one kernel call.

        The state (:attr:`state`) ends at the last step; the other outputs (slip, power,
        surface, collided) are in the returned rows (n, ``N_OUT``), one per step, columns as
        ``sim._physics.OUT_FIELDS`` (:meth:`load` sets them from a row). The random draws are
        those of ``n`` calls of :meth:`step`, in the same order.

        Each step: the wheel speed follows the command with a first-order lag and an
        acceleration limit (and stops when told to stop); slip from the surface, the uphill
        grade and noise; the body moves at the wheel speed times (1 - slip) unless the
        footprint would touch a non-traversable object in its height band (then it stops);
        z, roll and pitch from the ground; power as in the module docstring.
        """
        from pivot_nav.sim._physics import advance

        rc, st, mats = self.robot, self.state, world.materials
        v_cmd = _clamp(float(v_cmd), -rc.max_speed, rc.max_speed)
        omega_cmd = _clamp(float(omega_cmd), -rc.max_yaw_rate, rc.max_yaw_rate)
        noise = rng.standard_normal((n, 3))
        state = np.array([st.x, st.y, st.yaw, st.z, st.roll, st.pitch, st.v, st.omega, st.v_wheel, st.accel])
        rows = advance(
            int(n), float(dt), v_cmd, omega_cmd, state, noise, self._prm, self._surface_pts,
            self._contact_pts, self._slope_pts, float(world.origin[0]), float(world.origin[1]),
            float(world.resolution), world.obj_mat, world.obj_top, world.obj_bottom, world.ground_z,
            world.ground_mat, int(world.default_material), NO_MATERIAL, mats.traversable,
            mats.surface_props, mats.drag,
        )  # fmt: skip
        (st.x, st.y, st.yaw, st.z, st.roll, st.pitch, st.v, st.omega, st.v_wheel, st.accel) = state.tolist()
        return np.asarray(rows, dtype=np.float64)

    def load(self, row: NDArray[np.float64]) -> None:
        """Set the state and outputs to those after one step of :meth:`advance` (a row of it)."""
        r = row.tolist()
        st = self.state
        st.x, st.y, st.yaw, st.z, st.roll, st.pitch, st.v, st.omega, st.v_wheel, st.accel = r[:10]
        self.slip, self.voltage, self.current, self.power_w = r[10], r[11], r[12], r[13]
        self.collided = r[14] != 0.0
        self.surface = Surface(int(r[15]), r[16], r[17], r[18], r[19], r[20], r[21])

    def vibration_rms(self) -> float:
        """RMS of the terrain-induced vertical acceleration at the current speed (m/s^2)."""
        rough = self.surface.roughness if self.surface is not None else 0.0
        return float(self.response.vibration_gain * rough * abs(self.state.v))
