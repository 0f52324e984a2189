"""Conventional MRAC (eq. 31-41) for one second-order axis, used on x, y, z and q1, q2, q3.

Per axis the plant is x = [s, s_dot], x_dot = A x + b (u + f(x)) with A = [[0, 1], [0, -c]]
and b = [0, beta] (translation, eq. 39: c = Cd/m, beta = 1/m; attitude, eq. 27: c = Ca/J,
beta = 1/(2J)); f is the unknown (matched) uncertainty. The reference model x_m follows the
command r (eq. 38 or 53). The control is eq. 41, a fixed LQR part plus an adaptive part:

    u = k1 (r - s) - k2 s_dot  +  k_r (r - s) + theta^T phi(x),     phi(x) = [s_dot, 1]
        `----- U_LQR -------'     `-------- U_adaptive --------'

k_r multiplies the command error r - s rather than r itself (eq. 34 writes k_r r - k_x x):
the ideal law u* = k1* (r - s) - k2* s_dot has k_r* = k1* because the reference model has unit
DC gain, and this form is translation invariant: a law in k_r r - k_x s grows with the
absolute position (20 m up the helix) and is fragile. theta_sdot makes up for the damping
(drag) mismatch and theta_1 for biases (weight, slow disturbances).

With e = x - x_m and Q = I, P solves A_m^T P + P A_m = -Q. The Lyapunov laws (eq. 37 with our
sign convention, sgn(beta) = +1, |beta| folded into the gains, b_unit = [0, 1]) are

    k_r_dot   = -gamma_r (r - s) (e^T P b_unit)
    theta_dot = -Gamma_theta phi (e^T P b_unit)

integrated with forward Euler at the controller rate. Projection onto a box keeps the
parameters bounded (``kr_bounds``, ``theta_bound``): the paper's laws have no such term.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from scipy.linalg import solve_continuous_lyapunov

from .reference import ReferenceModel

# per-axis layouts -------------------------------------------------------------------------
# configuration: kx1, kx2, Pb0, Pb1, gamma_r, gamma_theta(2), kr_min, kr_max, theta_bound,
#                (theta_sdot, theta_1 bounds), Ad(4, row major), Bd(2), h
C_KX, C_PB, C_GR, C_GT, C_KRMIN, C_KRMAX, C_THB, C_AD, C_BD, C_H = 0, 2, 4, 5, 7, 8, 9, 11, 15, 17
N_CFG = 18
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


# Chosen on tuning flights (a 1 m step and a 2 m circle at 0.6 rad/s; not the paper's test
# scenarios), see docs/paper-map.md. Larger gains or wider bounds made the laws drift: the
# position laws do not model the lag of the attitude loop, and k_r grows until the cascade
# goes unstable (the classic failure of MRAC with unmodelled dynamics). The bounds are in
# the units of the law: k_r is added to k1 (position: N/m, attitude: N m per unit quaternion),
# theta_sdot to the damping, theta_1 is a force [N] or a moment [N m].
POSITION_GAINS = MracGains(0.2, (0.2, 0.2), (-0.5, 1.0), (2.0, 4.6))
ATTITUDE_GAINS = MracGains(2.0, (2.0, 2.0), (-0.98, 2.0), (2.0, 0.3))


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
    return cfg


def axis_initial_state(x0=(0.0, 0.0)) -> np.ndarray:
    """Reference model at x0; k_r and theta at 0, so the first law is the LQR one."""
    s = np.zeros(N_STATE)
    s[S_XM:S_XM + 2] = x0
    return s


@njit(cache=True)
def ref_model_step(cfg, xm, r):
    """x_m <- Ad x_m + Bd r (exact ZOH discretisation of the reference model)."""
    a0 = cfg[C_AD] * xm[0] + cfg[C_AD + 1] * xm[1] + cfg[C_BD] * r
    a1 = cfg[C_AD + 2] * xm[0] + cfg[C_AD + 3] * xm[1] + cfg[C_BD + 1] * r
    xm[0] = a0
    xm[1] = a1


@njit(cache=True)
def mrac_axis(cfg, st, s, sdot, r, adapt):
    """One MRAC update of one axis: returns u, adapts k_r and theta, advances x_m."""
    e0 = s - st[S_XM]
    e1 = sdot - st[S_XM + 1]
    err = r - s
    u = (cfg[C_KX] + st[S_KR]) * err - cfg[C_KX + 1] * sdot + st[S_TH] * sdot + st[S_TH + 1]
    if adapt:
        h = cfg[C_H]
        sig = e0 * cfg[C_PB] + e1 * cfg[C_PB + 1]
        kr = st[S_KR] - h * cfg[C_GR] * err * sig
        st[S_KR] = min(max(kr, cfg[C_KRMIN]), cfg[C_KRMAX])
        b0, b1 = cfg[C_THB], cfg[C_THB + 1]
        t0 = st[S_TH] - h * cfg[C_GT] * sdot * sig
        t1 = st[S_TH + 1] - h * cfg[C_GT + 1] * sig
        st[S_TH] = min(max(t0, -b0), b0)
        st[S_TH + 1] = min(max(t1, -b1), b1)
    ref_model_step(cfg, st[S_XM:S_XM + 2], r)
    return u
