"""Rotation vectors of the arm's orientation error: :func:`quat_log` of a unit quaternion and :func:`rotvec_error`
between two rotation matrices (used by the Cartesian controller and the arm model's inverse kinematics)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

__all__ = ["quat_log", "rotvec_error"]


def quat_log(quat: np.ndarray) -> np.ndarray:
    """The rotation vector (axis · angle, rad, angle ∈ [0, π]) of a unit quaternion ``(w, x, y, z)``."""
    w, v = (quat[0], quat[1:]) if quat[0] >= 0 else (-quat[0], -quat[1:])
    s = math.sqrt(v.dot(v))  # = np.linalg.norm(v), bit for bit (it is sqrt(v·v)), without its wrapper
    if s < 1e-12:
        return 2.0 * v  # first order; exact limit at the identity
    return (2.0 * np.arctan2(s, w) / s) * v


def rotvec_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``log(R_ref R^⊤)^∨``: the world-frame rotation vector that turns ``R`` into ``R_ref`` (rad)."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (R_ref @ R.T).ravel())
    return quat_log(q)
