"""Rigid transforms in REP 103 conventions (x forward, y left, z up; roll-pitch-yaw = ZYX)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "from_frame2d",
    "pose2d_to_matrix",
    "pose_to_matrix",
    "rotation_rpy",
    "to_frame2d",
    "wrap_angle",
]


def wrap_angle(a: Any) -> Any:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def rotation_rpy(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll) (fixed-axis roll, pitch, yaw)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def pose_to_matrix(pose: Any) -> NDArray[np.float64]:
    """4x4 homogeneous matrix of a pose (x, y, z, roll, pitch, yaw), or (x, y, yaw) planar."""
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape[0] == 3:
        p = np.array([p[0], p[1], 0.0, 0.0, 0.0, p[2]])
    if p.shape[0] != 6:
        raise ValueError(f"a pose is (x, y, z, roll, pitch, yaw) or (x, y, yaw), got {p.shape[0]} values")
    m = np.eye(4)
    m[:3, :3] = rotation_rpy(p[3], p[4], p[5])
    m[:3, 3] = p[:3]
    return m


def pose2d_to_matrix(x: float, y: float, yaw: float) -> NDArray[np.float64]:
    """3x3 homogeneous matrix of a planar pose."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def to_frame2d(xy: Any, pose: Any) -> NDArray[np.float64]:
    """Express world points (N, 2) in the frame of a planar pose (x, y, yaw)."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(-1)[:3])
    d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - (x, y)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=1)


def from_frame2d(xy: Any, pose: Any) -> NDArray[np.float64]:
    """Express points (N, 2) given in the frame of a planar pose (x, y, yaw) in the world."""
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(-1)[:3])
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], axis=1)
