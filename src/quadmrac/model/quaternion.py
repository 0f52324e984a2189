"""Unit quaternions (eq. 1-7, 20).

Convention, used everywhere in quadmrac:
- q = [q0, q1, q2, q3], scalar first, Hamilton product (i j = k);
- q is the rotation from the body frame to the world frame: v_world = R(q) v_body;
- world frame z points up (against gravity), body z along the rotors' thrust;
- kinematics with body rates w = [p, q, r]: q_dot = 1/2 q (x) [0, w] (eq. 7).

With this convention the thrust direction is the third column of R(q),
[2(q1 q3 + q0 q2), 2(q2 q3 - q0 q1), q0^2 - q1^2 - q2^2 + q3^2]: a positive roll tilts the
thrust toward world -y and a positive pitch toward +x. (The paper's eq. 6 and 14 print the
transpose of this matrix; see docs/paper-map.md.)

Every function accepts a leading batch axis (arrays of shape (..., 4) and (..., 3)).
"""

from __future__ import annotations

import numpy as np
from ..numba_cache import njit


def product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b (eq. 3)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, av = a[..., :1], a[..., 1:]
    b0, bv = b[..., :1], b[..., 1:]
    s = a0 * b0 - np.sum(av * bv, axis=-1, keepdims=True)
    v = a0 * bv + b0 * av + np.cross(av, bv)
    return np.concatenate([s, v], axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    """q* = [q0, -q1, -q2, -q3]; the inverse of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: np.ndarray) -> np.ndarray:
    """q / |q| (eq. 2). Raises ValueError for a zero or non-finite quaternion."""
    q = np.asarray(q, dtype=float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(n)) or np.any(n == 0.0):
        raise ValueError("quaternion must be finite and non-zero to normalise")
    return q / n


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """R(q), body to world, for unit q: v_world = R(q) @ v_body."""
    q = np.asarray(q, dtype=float)
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (q2 * q2 + q3 * q3)
    r[..., 0, 1] = 2 * (q1 * q2 - q0 * q3)
    r[..., 0, 2] = 2 * (q1 * q3 + q0 * q2)
    r[..., 1, 0] = 2 * (q1 * q2 + q0 * q3)
    r[..., 1, 1] = 1 - 2 * (q1 * q1 + q3 * q3)
    r[..., 1, 2] = 2 * (q2 * q3 - q0 * q1)
    r[..., 2, 0] = 2 * (q1 * q3 - q0 * q2)
    r[..., 2, 1] = 2 * (q2 * q3 + q0 * q1)
    r[..., 2, 2] = 1 - 2 * (q1 * q1 + q2 * q2)
    return r


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q (x) [0, v] (x) q* (eq. 4): the body vector v expressed in the world frame."""
    v = np.asarray(v, dtype=float)
    pure = np.concatenate([np.zeros(v.shape[:-1] + (1,)), v], axis=-1)
    return product(product(q, pure), conjugate(q))[..., 1:]


def derivative(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Quaternion kinematics, eq. 7: q_dot = 1/2 q (x) [0, w], w = body rates."""
    w = np.asarray(w, dtype=float)
    pure = np.concatenate([np.zeros(w.shape[:-1] + (1,)), w], axis=-1)
    return 0.5 * product(q, pure)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """[cos(a/2), sin(a/2) n] for a rotation by ``angle`` about the unit ``axis``."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)[..., None]
    n = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * n], axis=-1)


def to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(axis, angle) with angle in [0, pi]; the axis is [1, 0, 0] for the identity."""
    q = normalize(q)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2 * np.arctan2(s, q[..., 0])
    safe = np.where(s[..., None] > 1e-15, s[..., None], 1.0)
    axis = np.where(s[..., None] > 1e-15, q[..., 1:] / safe, np.array([1.0, 0.0, 0.0]))
    return axis, angle


def from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Quaternion of the Z-Y-X (yaw, pitch, roll) Euler angles: q = q_z(yaw) q_y(pitch) q_x(roll)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def to_euler(q: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] of q (eq. 20), Z-Y-X convention, pitch clipped to [-pi/2, pi/2]."""
    q = np.asarray(q, dtype=float)
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (q0 * q1 + q2 * q3), q0**2 - q1**2 - q2**2 + q3**2)
    pitch = np.arcsin(np.clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    yaw = np.arctan2(2 * (q0 * q3 + q1 * q2), q0**2 + q1**2 - q2**2 - q3**2)
    return np.stack([roll, pitch, yaw], axis=-1)


@njit(cache=True, inline="always")
def matrix_into(q0, q1, q2, q3, r):
    """R(q) (body to world, row major into ``r`` (9)) of the unit quaternion q0..q3: the
    compiled form of :func:`rotation_matrix` for the laws and the estimator."""
    r[0] = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    r[1] = 2.0 * (q1 * q2 - q0 * q3)
    r[2] = 2.0 * (q1 * q3 + q0 * q2)
    r[3] = 2.0 * (q1 * q2 + q0 * q3)
    r[4] = 1.0 - 2.0 * (q1 * q1 + q3 * q3)
    r[5] = 2.0 * (q2 * q3 - q0 * q1)
    r[6] = 2.0 * (q1 * q3 - q0 * q2)
    r[7] = 2.0 * (q2 * q3 + q0 * q1)
    r[8] = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
