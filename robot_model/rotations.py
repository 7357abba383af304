"""Rotations as quaternions (w, x, y, z), MuJoCo's conventions: one copy for the simulator's
objects and the controller's perceived scene."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def unit_quat(quat: Sequence[float] | FloatArray | None) -> FloatArray:
    """Return ``quat`` (w, x, y, z) normalized, identity if None; ValueError otherwise."""
    if quat is None:
        return np.array([1.0, 0.0, 0.0, 0.0])
    q = np.asarray(quat, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"quat must be 4 finite numbers (w, x, y, z), got {quat!r}")
    n = float(np.linalg.norm(q))
    if n < 1e-12:
        raise ValueError(f"quat must have a non-zero norm, got {quat!r}")
    return q / n


def euler_deg_to_quat(euler_deg: Sequence[float]) -> tuple[float, float, float, float]:
    """Convert MuJoCo's default Euler angles to a unit quaternion.

    Args:
        euler_deg: rotations about x, then the new y, then the new z (intrinsic
            x-y-z, MuJoCo's ``eulerseq="xyz"``) in [deg].

    Returns:
        The quaternion (w, x, y, z), as ``mju_euler2Quat`` computes it.
    """
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for axis, angle in enumerate(euler_deg):
        half = math.radians(angle) / 2.0
        r = np.zeros(4)
        r[0] = math.cos(half)
        r[1 + axis] = math.sin(half)
        q = quat_mul(q, r)  # intrinsic: rotate about the already-rotated axes
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """The Hamilton product `a` * `b`."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_to_mat(quat: Sequence[float] | FloatArray) -> FloatArray:
    """Return the 3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def normalized_quat_to_mat(quat: FloatArray) -> FloatArray:
    """The rotation matrix of any non-zero quaternion (w, x, y, z), scaled to unit norm first."""
    return quat_to_mat(quat / np.linalg.norm(quat))
