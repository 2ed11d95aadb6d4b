"""A free-flying (SE3) robot base inside a compound (several robots / mobile manipulator) space.

Kautham plans such a base in OMPL's SE3 (x y z + quaternion) and maps its
controls X1..X3 to the rotation through Kuffner's parameterisation
(`controls.params_to_quat`, composed after the Home rotation). A compound
space here is R^n realised as one MuJoCo joint chain, so the rotation becomes
three hinges: intrinsic yaw (world z), pitch (new y), roll (new x),
R = Rz(yaw) Ry(pitch) Rx(roll), the *world* orientation of the robot's frame
(Home included), bounded by yaw, roll in [-pi, pi] and pitch in [-pi/2, pi/2].
Every rotation is reachable (in Rn the +-pi seam is not crossed, so a path may
turn the long way); bounds cover all rotations even when the controls reach
fewer, as the single-robot SE3 space does. Position axes whose range is empty
(the controls never move them) are left out of the coordinates.
"""
from __future__ import annotations

import numpy as np

from .controls import quat_to_params
from ..rotations import qconj, qmul

ROT_NAMES = ("yaw", "pitch", "roll")
ROT_AXES = ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0))  # hinge order in the chain
ROT_LOW = (-np.pi, -np.pi / 2, -np.pi)
ROT_HIGH = (np.pi, np.pi / 2, np.pi)


def euler_to_quat(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """World rotation Rz(yaw) Ry(pitch) Rx(roll) as a unit quaternion (w, x, y, z)."""
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.array([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr])


def quat_to_euler(q) -> np.ndarray:
    """(yaw, pitch, roll) of a quaternion (w, x, y, z); the inverse of `euler_to_quat`."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return np.array([yaw, pitch, roll])


def slides(m, eps: float = 1e-12) -> str:
    """The world axes (of "xyz") an SE3 base's controls move."""
    lo, hi = m.position_box()
    return "".join(a for a, a_lo, a_hi in zip("xyz", lo, hi) if a_hi - a_lo > eps)


def euler_of_params(m, p) -> np.ndarray:
    """Coordinates (yaw, pitch, roll) of the base rotation at Kautham parameters p."""
    return quat_to_euler(m.pose(p)[1])


def rotation_params(m, euler) -> np.ndarray:
    """Kautham's X1..X3 (in [0, 1]) that give the world rotation `euler`, Home composed out."""
    return quat_to_params(qmul(qconj(m.hq), euler_to_quat(*euler)))

