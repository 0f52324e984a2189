"""What the MRAC-family levels share (lqr.py, mrac.py, tuned.py, and the neural laws built
on mrac's layout): the LQR gains of eq. 56-69 that the paper's LQR and MRAC laws start from,
and the per-axis MRAC configuration (layout, :class:`MracGains`, :func:`axis_config`).

LQR design (eq. 63-65, 68-69): each axis is the double integrator of the error z = [e, e_dot]
with input gain b (drag left out of A, as in the paper): z_dot = [[0, 1], [0, 0]] z + [0, b] u.
With Q = I and R = 1 (eq. 64) SciPy's continuous Riccati solver gives k = R^-1 B^T P; the paper
prints its magnitude, [1, 1.3914] (position, b = -1/m), [1, 1.0097] (roll and pitch,
b = -1/(2 Jxx)) and [1, 1.0174] (yaw, b = -1/(2 Jzz)).

This module imports no law: lqr imports mrac (its layout's compiled helpers), mrac and lqr
import tuned (the tuned profile's levels), and all three import this one, so there is no
circle between them (tests/test_architecture.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

from ..model.params import N_PARAMS, QuadrotorParams
from . import robust
from .reference import ReferenceModel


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


# per-axis layouts -------------------------------------------------------------------------
# configuration: kx1, kx2, Pb0, Pb1, gamma_r, gamma_theta(2), kr_min, kr_max, theta_bound,
#                (theta_sdot, theta_1 bounds), Ad(4, row major), Bd(2), h, then the robust
#                modification: code, e0, sigma, eps, box (1: clip to the box)
C_KX, C_PB, C_GR, C_GT, C_KRMIN, C_KRMAX, C_THB, C_AD, C_BD, C_H = 0, 2, 4, 5, 7, 8, 9, 11, 15, 17
C_RCODE, C_RE0, C_RSIG, C_REPS, C_RBOX = 18, 19, 20, 21, 22
N_CFG = 23
# state: xm(2), kr, theta(2)
S_XM, S_KR, S_TH = 0, 2, 3
N_STATE = 5
N_ADAPTIVE = 3
ADAPTIVE_NAMES = ("kr", "th_sdot", "th_1")


@dataclass(frozen=True)
class MracGains:
    gamma_r: float
    gamma_theta: tuple[float, float]
    kr_bounds: tuple[float, float]
    theta_bounds: tuple[float, float]


def lyapunov_P(model: ReferenceModel) -> np.ndarray:
    """P of A_m^T P + P A_m = -I."""
    return _lyapunov_P(model).copy()


@lru_cache(maxsize=16)
def _lyapunov_P(model: ReferenceModel) -> np.ndarray:
    return solve_continuous_lyapunov(model.A.T, -np.eye(2))


def axis_config(kx, model: ReferenceModel, gains: MracGains, h: float) -> np.ndarray:
    """The flat configuration array of one MRAC axis at sample time h."""
    ad, bd = model.discretize(h)
    pb = _lyapunov_P(model) @ np.array([0.0, 1.0])
    cfg = np.zeros(N_CFG)
    cfg[C_KX:C_KX + 2] = kx
    cfg[C_PB:C_PB + 2] = pb
    cfg[C_GR] = gains.gamma_r
    cfg[C_GT:C_GT + 2] = gains.gamma_theta
    cfg[C_KRMIN], cfg[C_KRMAX] = gains.kr_bounds
    cfg[C_THB:C_THB + 2] = gains.theta_bounds
    cfg[C_AD:C_AD + 4] = ad.ravel()
    cfg[C_BD:C_BD + 2] = bd
    cfg[C_H] = h
    write_robust(cfg, robust.Robust("none"))
    return cfg


def write_robust(axis_cfg, r) -> None:
    """Write a :class:`~quadmrac.control.robust.Robust` into one axis configuration."""
    axis_cfg[C_RCODE:C_RBOX + 1] = (r.code, r.e0, r.sigma, r.eps, 1.0 if r.box else 0.0)


# level layouts (three axes) --------------------------------------------------------------
N_AX_CFG = 3 * N_CFG
N_AX_STATE = 3 * N_STATE
# position laws: after the nominal parameters (N_PARAMS), the command shaping
# [c_v, c_a, c_j], tan(max tilt), the thrust budget f_max (control/tuned.py,
# conversion.convert_thrust_first) and the reference prefilter's block (control/prefilter.py);
# the paper's laws have no shaping, the 35 deg limit, no budget and no prefilter (zeros)
C_SHAPE = N_AX_CFG + N_PARAMS
C_TAN_TILT = C_SHAPE + 3
C_FMAX = C_TAN_TILT + 1
C_PF = C_FMAX + 1  # [v_max, a_max, k, k_v, Phi (4), start flag, entry, lead (3)] (v_max 0: none)
N_PF_CFG = 13
N_POS_CFG = C_PF + N_PF_CFG
# the tuned MRAC laws' pseudo-control hedging (control/hedging.py): the position law's cfg ends
# with [flag, k_h x 3] at C_HEDGE, the attitude law's at C_ATT_HEDGE (after the nominal
# parameters); their state after the axes and the log outputs holds the last demand
C_HEDGE = N_POS_CFG
C_ATT_HEDGE = N_AX_CFG + N_PARAMS
S_HEDGE = N_AX_STATE + 3
