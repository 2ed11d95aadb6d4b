"""Quaternion helpers shared by the package: (w, x, y, z) order, as MuJoCo and Scene use.

Thin numpy wrappers over MuJoCo's own `mju_` functions where it has them.
"""
from __future__ import annotations

import mujoco
import numpy as np

IDENTITY = (1.0, 0.0, 0.0, 0.0)


def unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q)
    if not (n > 0 and np.isfinite(n)):
        raise ValueError(f"not a rotation quaternion: {q.tolist()}")
    return q / n


def quat_to_mat(q) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, unit(q))
    return m.reshape(3, 3)


def mat_to_quat(r) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=float).ravel())
    return q if q[0] >= 0 else -q


def qmul(a, b) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out


def qconj(q) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=float)


def rotate(q, v) -> np.ndarray:
    """Rotate vectors v[..., 3] by q."""
    return np.asarray(v, dtype=float) @ quat_to_mat(q).T


def axis_angle_quat(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    n = np.linalg.norm(axis)
    if n == 0 or angle == 0:
        return np.array(IDENTITY)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis / n])


def quat_axis_angle(q) -> tuple[np.ndarray, float]:
    """(unit axis, angle in [0, pi]); axis +z for the identity."""
    q = unit(q)
    if q[0] < 0:
        q = -q
    s = np.linalg.norm(q[1:])
    if s < 1e-12:
        return np.array([0.0, 0.0, 1.0]), 0.0
    return q[1:] / s, float(2 * np.arctan2(s, q[0]))

