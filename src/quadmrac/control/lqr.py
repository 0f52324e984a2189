"""LQR position and attitude laws (eq. 56-69).

Each axis is the double integrator of the error z = [e, e_dot] with input gain b (eq. 63, 68:
drag left out of A, as in the paper): z_dot = [[0, 1], [0, 0]] z + [0, b] u. With Q = I and
R = 1 (eq. 64) SciPy's continuous Riccati solver gives k = R^-1 B^T P; the paper prints its
magnitude, [1, 1.3914] (position, b = -1/m), [1, 1.0097] (roll and pitch, b = -1/(2 Jxx)) and
[1, 1.0174] (yaw, b = -1/(2 Jzz)). Since e = desired - actual and b < 0, the law
u = -k z equals u = |k1| e + |k2| e_dot: a force (position) or moment (attitude) that pushes
the state toward the desired one.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.linalg import solve_continuous_are

from ..model.params import QuadrotorParams


def axis_gain(b: float, q: float = 1.0, r: float = 1.0) -> np.ndarray:
    """k = R^-1 B^T P for z_dot = [[0,1],[0,0]] z + [0, b] u, Q = q I, R = r."""
    return np.array(_axis_gain(float(b), float(q), float(r)))


@lru_cache(maxsize=1024)
def _axis_gain(b: float, q: float, r: float) -> tuple[float, float]:
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    bm = np.array([[0.0], [b]])
    p = solve_continuous_are(a, bm, q * np.eye(2), np.array([[r]]))
    k = (bm.T @ p / r).ravel()
    return float(k[0]), float(k[1])


def _block(gains: list[np.ndarray]) -> np.ndarray:
    k = np.zeros((3, 6))
    for i, g in enumerate(gains):
        k[i, 2 * i: 2 * i + 2] = g
    return k


def position_gain(params: QuadrotorParams) -> np.ndarray:
    """3 x 6 gain of eq. 65 (layout [e_x, e_x_dot, e_y, ...]); magnitudes, sign folded in."""
    b = -1.0 / params.m
    return _block([np.abs(axis_gain(b))] * 3)


def attitude_gain(params: QuadrotorParams) -> np.ndarray:
    """3 x 6 gain of eq. 69 (layout [e_q1, e_q1_dot, ...]); magnitudes, sign folded in."""
    return _block([np.abs(axis_gain(-1.0 / (2.0 * j))) for j in (params.Jxx, params.Jyy, params.Jzz)])
