"""A complementary filter: the simple alternative to the EKF (``[estimator] kind =
"complementary"``).

The nominal state of :mod:`quadmrac.sensing.ekf` (p, v, q; biases held at zero: this filter
estimates none) is propagated with every IMU sample in the same way; each delivered
measurement corrects the current state with fixed gains, its innovation taken against the
state stored at its own measurement time (the delay is compensated, not replayed). Per axis,
with w = 2 pi ``bandwidth_hz`` and the measurement period Tm::

    e = z_p - p(t_m):  p += 3 w Tm e,  v += 3 w^2 Tm e,
                       tilt: q <- Exp(w^3 / g Tm (z x e)) (x) q   (world-frame rotation)
    velocity:          v += w Tm (z_v - v(t_m))
    heading:           q <- Exp(w Tm wrap(z_psi - psi(t_m)) z) (x) q

so that the position error obeys (s + w)^3 = 0 for a horizontal axis (the tilt feeding the
acceleration through g), (s^2 + 3 w s + 3 w^2) vertically.
"""

from __future__ import annotations


from .ekf import E_OUT, E_U, E_W, N_X, X_P, X_Q, X_V, propagate, quat_exp_mul, rot
from .sensors import (
    compiled,
    C_CF_K1,
    C_CF_K2,
    C_CF_K3,
    C_CF_KH,
    C_DT,
    C_G,
    C_T_EST,
    I_N_EST,
    I_N_HDG,
    I_N_POS,
    I_VEL,
    K_FREE,
    K_POS,
    deliver,
    wrap,
    yaw_of,
)


@compiled
def _turn_world(x, R, rx, ry, rz):
    """q <- Exp(r_world) (x) q = q (x) Exp(R^T r_world)."""
    rot(x[X_Q:X_Q + 4], R)
    bx = R[0] * rx + R[3] * ry + R[6] * rz
    by = R[1] * rx + R[4] * ry + R[7] * rz
    bz = R[2] * rx + R[5] * ry + R[8] * rz
    quat_exp_mul(x[X_Q:X_Q + 4], bx, by, bz, x[X_Q:X_Q + 4])


@compiled
def cf_step(s, k):
    """The complementary filter at estimator tick k (module docstring; the IMU average of the
    period in ``est[E_U:E_U+6]``), its result into the output predictor's state."""
    cfg, ic, est, pend = s.cfg, s.icfg, s.est, s.pend
    rx, ru = s.ring_x, s.ring_u
    n = rx.shape[0]
    n_est = ic[I_N_EST]
    j = k // n_est
    slot = j % n
    wk = est[E_W:E_W + 27]
    x = rx[slot]
    if k != 0:
        for a in range(6):
            ru[slot, a] = est[E_U + a]
        propagate(rx[(j - 1) % n], ru[slot], cfg[C_T_EST], cfg[C_G], x, wk)
    for r in range(pend.shape[0]):
        if pend[r, 2] == K_FREE or pend[r, 0] > k:
            continue
        old = rx[(int(pend[r, 1]) // n_est) % n]
        if pend[r, 2] == K_POS:
            tm = ic[I_N_POS] * cfg[C_DT]
            e0 = pend[r, 3] - old[X_P]
            e1 = pend[r, 4] - old[X_P + 1]
            e2 = pend[r, 5] - old[X_P + 2]
            x[X_P] += cfg[C_CF_K1] * tm * e0
            x[X_P + 1] += cfg[C_CF_K1] * tm * e1
            x[X_P + 2] += cfg[C_CF_K1] * tm * e2
            x[X_V] += cfg[C_CF_K2] * tm * e0
            x[X_V + 1] += cfg[C_CF_K2] * tm * e1
            x[X_V + 2] += cfg[C_CF_K2] * tm * e2
            if ic[I_VEL] != 0:
                for a in range(3):
                    x[X_V + a] += cfg[C_CF_KH] * tm * (pend[r, 6 + a] - old[X_V + a])
            k3 = cfg[C_CF_K3] * tm
            _turn_world(x, wk[0:9], -k3 * e1, k3 * e0, 0.0)
        else:
            tm = ic[I_N_HDG] * cfg[C_DT]
            e = wrap(pend[r, 3] - yaw_of(old[X_Q], old[X_Q + 1], old[X_Q + 2], old[X_Q + 3]))
            _turn_world(x, wk[0:9], 0.0, 0.0, cfg[C_CF_KH] * tm * e)
        deliver(s, k, r)
        pend[r, 2] = K_FREE
    for a in range(N_X):
        est[E_OUT + a] = x[a]
