"""The Kalman bound of a sensor set: the position error a consistent filter on these sensors
cannot beat (docs/sensors.md, "Is the EKF filtering enough?").

The EKF's 15-state error model (:mod:`quadmrac.sensing.ekf`) linearised at hover (specific
force (0, 0, g), no rotation, level), with the filter's own Q, R and P0 and its rates
(:func:`quadmrac.sensing.sense.build`): the covariance recursion P <- F P F^T + Q at every
filter period, P <- (I - K H) P at every position (and velocity) and heading fix, in dense
NumPy. :func:`position_bound_m` is the root of the mean of tr P_pp over the filter ticks in
[t0, t1]. The delays are left out (a delayed fix fused at its own time, then predicted to
now, is worth less than the same fix on time), so it is a lower bound for the filter in
flight; the hover linearisation leaves out what manoeuvres add to the tilt's observability.
A source's drift is not in the filter's model and not here either (its floor:
:mod:`quadmrac.sensing.drift_floor`).
"""

from __future__ import annotations

import math

import numpy as np

from .config import SensingConfig
from .sense import build
from .sensors import (
    C_Q_A,
    C_Q_BA,
    C_Q_BG,
    C_Q_G,
    C_R_HDG,
    C_R_POS,
    C_R_VEL,
    C_T_EST,
    I_N_EST,
    I_N_HDG,
    I_N_POS,
    I_VEL,
)


def position_bound_m(cfg: SensingConfig, t0: float = 5.0, t1: float = 40.0,
                     dt: float = 0.001, g: float = 9.81) -> float:
    """sqrt(mean over the filter ticks in [t0, t1] of tr P_pp) [m] (module docstring)."""
    x0 = np.zeros(13)
    x0[6] = 1.0
    s = build(cfg, dt, 0, x0, g)
    c, ic = s.cfg, s.icfg
    T = c[C_T_EST]
    A = np.zeros((15, 15))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 6:9] = -np.array([[0.0, -g, 0.0], [g, 0.0, 0.0], [0.0, 0.0, 0.0]])  # -[a]x
    A[3:6, 12:15] = -np.eye(3)
    A[6:9, 9:12] = -np.eye(3)
    F = np.eye(15) + A * T
    Q = np.diag(np.repeat([0.0, c[C_Q_A], c[C_Q_G], c[C_Q_BG], c[C_Q_BA]], 3)) * T
    rows, r = [], []
    for a in range(3):
        rows.append(np.eye(15)[a])
        r.append(c[C_R_POS + a])
    if ic[I_VEL]:
        for a in range(3):
            rows.append(np.eye(15)[3 + a])
            r.append(c[C_R_VEL])
    Hp, Rp = np.array(rows), np.diag(r)
    Hh, Rh = np.eye(15)[8:9], np.array([[c[C_R_HDG]]])  # level: yaw is dtheta_z
    n_est, n_pos, n_hdg = int(ic[I_N_EST]), int(ic[I_N_POS]), int(ic[I_N_HDG])
    P = s.ring_P[0].copy()
    acc, count = 0.0, 0
    for j in range(int(round(t1 / T)) + 1):
        k = j * n_est
        if j > 0:
            P = F @ P @ F.T + Q
        for n, H, R in ((n_pos, Hp, Rp), (n_hdg, Hh, Rh)):
            if n and k % n == 0:
                K = np.linalg.solve(H @ P @ H.T + R, H @ P).T
                P = (np.eye(15) - K @ H) @ P
                P = 0.5 * (P + P.T)
        if j * T >= t0 - 1e-9:
            acc += float(np.trace(P[0:3, 0:3]))
            count += 1
    return math.sqrt(acc / count)
