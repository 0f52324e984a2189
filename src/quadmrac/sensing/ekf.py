"""The state estimator: an error-state EKF on the quaternion (Sola, "Quaternion kinematics
for the error-state Kalman filter", arXiv:1711.02508, sec. 5-7), compiled, allocation-free.

Nominal state (``ring_x`` row, 16): p, v (world), q (body-to-world, scalar first), b_g, b_a.
Error state (15): dp, dv, dtheta (body frame: q_true = q (x) Exp(dtheta)), db_g, db_a.

The filter runs every ``icfg[I_N_EST]`` plant steps (period T, a whole number of IMU periods;
``[estimator] rate_hz``, default 200 Hz as PX4's EKF2 runs at 100 Hz) on the IMU samples of
the period averaged by :func:`accumulate`; between its ticks :func:`output_predict` carries
the output state at the IMU rate (PX4's output predictor, without its smoothing).

Propagation with the period's IMU average (gyro w_m, accel f_m) over T, at every filter tick::

    w = w_m - b_g, a = f_m - b_a, a_w = R(q) a + (0, 0, -g)
    p <- p + v T + a_w T^2 / 2,  v <- v + a_w T,  q <- q (x) Exp(w T),  biases held
    P <- F P F^T + Q,  F = I + A T,  Q = diag(0, s_a^2 T, s_g^2 T, s_bg^2 T, s_ba^2 T)

with A[dp, dv] = I, A[dv, dtheta] = -R [a]x, A[dv, db_a] = -R, A[dtheta, dtheta] = -[w]x,
A[dtheta, db_g] = -I (s: the IMU's noise densities and bias walks, times ``noise_scale``).
F P F^T is evaluated block by block (A is sparse: about 600 multiply-adds, not 6750; the bias
rows' first nine columns mirrored from the bias columns).

Updates (sequential scalar updates, equal to the batch update for a diagonal R): position
(H = [I 0 0 0 0]), velocity (H = [0 I 0 0 0]) and heading psi = atan2(R10, R00),
H_theta = (R00 J[1] - R10 J[0]) / (R00^2 + R10^2) with J = d(R e1)/d(dtheta) = -R [e1]x, on
P's upper triangle; then, once for all the measurements of one filter tick (position and
heading taken at the same time are one batch update, linearised at one nominal state), the
injection x <- x (+) dx (q <- q (x) Exp(dtheta)) and the reset P <- G P G^T with
G_theta = I - [dtheta / 2]x.

Delayed measurements are fused at their own time, as PX4's EKF2 does with its buffers: the
ring buffers keep, for the last IMU ticks, the nominal state and covariance after the
propagation to that tick and the IMU sample used; a measurement taken at tick j_m and
delivered at tick j is fused into the state of tick j_m, and the filter then propagates again
over the stored IMU samples to tick j (so a delayed measurement gives exactly the estimate the
same measurement would have given undelayed, fused at its time).

Also the low-pass filtered specific force f_m - b_a (body, ``est[E_F:E_F+3]``) INDI needs.
"""

from __future__ import annotations

import numpy as np

from ..model.quaternion import matrix_into

from .sensors import (
    compiled,
    C_ACC_SIG,
    C_G,
    C_GYR_SIG,
    C_Q_A,
    C_Q_BA,
    C_Q_BG,
    C_Q_G,
    C_R_HDG,
    C_R_POS,
    C_R_VEL,
    C_S_SUM,
    C_T_EST,
    C_T_IMU,
    I_N_EST,
    I_OUT,
    I_VEL,
    K_FREE,
    K_HDG,
    K_POS,
    S_IMU,
    S_NSUM,
    deliver,
    wrap,
    yaw_of,
)

N_X = 16  # nominal state: p, v, q, b_g, b_a
X_P, X_V, X_Q, X_BG, X_BA = 0, 3, 6, 10, 13
# est (float): the last IMU tick, the filtered specific force, the output state, the error
# state of an update in progress, work space
E_J, E_F, E_XHAT, E_DX, E_PH, E_QN, E_W = 0, 1, 4, 17, 32, 47, 51
E_U, E_ACC, E_DQ, E_NACC, E_OUT = 78, 84, 90, 94, 95  # the period's IMU average, its sums,
N_EST = 111  # the integrated rotation, the sample count, the output predictor's state


SMALL_ANGLE2 = 2.5e-3  # [rad^2]: below, quat_exp_mul's cos and sin by their series


@compiled
def quat_exp_mul(q, rx, ry, rz, out):
    """out = q (x) Exp(r), normalised (r a rotation vector; ``out`` may be ``q``).

    Exp(r) = [cos(|r|/2), sin(|r|/2) r / |r|]; for |r|^2 < SMALL_ANGLE2 (|r| < 0.05 rad: an
    IMU sample's rotation below 50 rad/s at 1 kHz, every update's correction) both by their
    series in |r|^2 to the |r|^6 term, no sqrt, sin or cos: the first term left out is below
    (0.05)^8 / 10321920 = 4e-18, under half an ulp of 1 (tests/sensing/test_ekf.py). The norm:
    by its first order when within 1e-8 of 1 (a unit q: always), else exactly."""
    t2 = rx * rx + ry * ry + rz * rz
    if t2 < SMALL_ANGLE2:
        c = 1.0 - t2 * (1.0 / 8.0 - t2 * (1.0 / 384.0 - t2 * (1.0 / 46080.0)))
        k = 0.5 - t2 * (1.0 / 48.0 - t2 * (1.0 / 3840.0 - t2 * (1.0 / 645120.0)))
    else:
        th = np.sqrt(t2)
        c, k = np.cos(0.5 * th), np.sin(0.5 * th) / th
    d1, d2, d3 = k * rx, k * ry, k * rz
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    n0 = q0 * c - q1 * d1 - q2 * d2 - q3 * d3
    n1 = q0 * d1 + q1 * c + q2 * d3 - q3 * d2
    n2 = q0 * d2 - q1 * d3 + q2 * c + q3 * d1
    n3 = q0 * d3 + q1 * d2 - q2 * d1 + q3 * c
    e = n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3 - 1.0
    # 1 / sqrt(1 + e) = 1 - e / 2 + 3 e^2 / 8 - ...: for a unit q (|e| ~ 1e-16) the first
    # order is exact to below 4e-17, without the sqrt and the division
    inv = 1.0 - 0.5 * e if abs(e) < 1e-8 else 1.0 / np.sqrt(1.0 + e)
    out[0], out[1], out[2], out[3] = n0 * inv, n1 * inv, n2 * inv, n3 * inv


@compiled
def rot(q, R):
    """R(q) into ``R`` (9, row-major)."""
    matrix_into(q[0], q[1], q[2], q[3], R)


@compiled
def propagate(xi, u, T, g, xo, w):
    """The nominal state's propagation (module docstring) from xi into xo; R(q) into w[0:9]."""
    R = w[0:9]
    rot(xi[X_Q:X_Q + 4], R)
    wx, wy, wz = u[0] - xi[X_BG], u[1] - xi[X_BG + 1], u[2] - xi[X_BG + 2]
    ax, ay, az = u[3] - xi[X_BA], u[4] - xi[X_BA + 1], u[5] - xi[X_BA + 2]
    for r in range(3):
        aw = R[3 * r] * ax + R[3 * r + 1] * ay + R[3 * r + 2] * az - (g if r == 2 else 0.0)
        xo[X_P + r] = xi[X_P + r] + xi[X_V + r] * T + 0.5 * aw * T * T
        xo[X_V + r] = xi[X_V + r] + aw * T
        xo[X_BG + r] = xi[X_BG + r]
        xo[X_BA + r] = xi[X_BA + r]
    quat_exp_mul(xi[X_Q:X_Q + 4], wx * T, wy * T, wz * T, xo[X_Q:X_Q + 4])


@compiled
def predict(xi, Pi, u, T, qn, g, xo, Po, w):
    """One propagation (module docstring) from (xi, Pi) with IMU sample u = [gyro, accel]
    over T into (xo, Po); ``qn`` = [s_g^2, s_a^2, s_bg^2, s_ba^2] (densities squared);
    ``w``: work space (27)."""
    propagate(xi, u, T, g, xo, w)
    R = w[0:9]
    wx, wy, wz = u[0] - xi[X_BG], u[1] - xi[X_BG + 1], u[2] - xi[X_BG + 2]
    ax, ay, az = u[3] - xi[X_BA], u[4] - xi[X_BA + 1], u[5] - xi[X_BA + 2]
    # M1 = -R [a]x, M2 = -R, M3 = -[w]x
    M1 = w[9:18]
    for r in range(3):
        M1[3 * r] = -(R[3 * r + 1] * az - R[3 * r + 2] * ay)
        M1[3 * r + 1] = -(R[3 * r + 2] * ax - R[3 * r] * az)
        M1[3 * r + 2] = -(R[3 * r] * ay - R[3 * r + 1] * ax)
    M3 = w[18:27]
    M3[0], M3[1], M3[2] = 0.0, wz, -wy
    M3[3], M3[4], M3[5] = -wz, 0.0, wx
    M3[6], M3[7], M3[8] = wy, -wx, 0.0
    # G = F P = P + T A P, into Po, row by row (the coefficients of a row held in locals: Po
    # may alias w for all the compiler knows, so it would reload them at every element)
    for r in range(3):
        a0, a1, a2 = M1[3 * r], M1[3 * r + 1], M1[3 * r + 2]
        b0, b1, b2 = R[3 * r], R[3 * r + 1], R[3 * r + 2]
        c0, c1, c2 = M3[3 * r], M3[3 * r + 1], M3[3 * r + 2]
        for c in range(15):
            p6, p7, p8 = Pi[6, c], Pi[7, c], Pi[8, c]
            Po[r, c] = Pi[r, c] + T * Pi[3 + r, c]
            s1 = 0.0
            s1 += a0 * p6 - b0 * Pi[12, c]
            s1 += a1 * p7 - b1 * Pi[13, c]
            s1 += a2 * p8 - b2 * Pi[14, c]
            s3 = 0.0
            s3 += c0 * p6
            s3 += c1 * p7
            s3 += c2 * p8
            Po[3 + r, c] = Pi[3 + r, c] + T * s1
            Po[6 + r, c] = Pi[6 + r, c] + T * (s3 - Pi[9 + r, c])
    for r in range(9, 15):  # (the bias rows of A are zero: G = P there)
        for c in range(9, 15):
            Po[r, c] = Pi[r, c]
    # Po = G F^T = G + T G A^T, column blocks (row by row, in place: each row's new columns
    # need only its own old values); rows 0-8 only: the bias rows' columns 0-8 are the bias
    # columns' rows 0-8 mirrored (Po is symmetric, and G A^T has zero bias columns, so those
    # are G's, final after the first pass)
    m10, m11, m12 = M1[0], M1[1], M1[2]
    m13, m14, m15 = M1[3], M1[4], M1[5]
    m16, m17, m18 = M1[6], M1[7], M1[8]
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8]
    m31, m32, m35 = M3[1], M3[2], M3[5]
    m33, m36, m37 = M3[3], M3[6], M3[7]
    for r in range(9):
        g0, g1, g2 = Po[r, 3], Po[r, 4], Po[r, 5]
        h0, h1, h2 = Po[r, 6], Po[r, 7], Po[r, 8]
        e0, e1, e2 = Po[r, 12], Po[r, 13], Po[r, 14]
        Po[r, 0] += T * g0
        Po[r, 1] += T * g1
        Po[r, 2] += T * g2
        Po[r, 3] += T * (h0 * m10 + h1 * m11 + h2 * m12 - (e0 * r0 + e1 * r1 + e2 * r2))
        Po[r, 4] += T * (h0 * m13 + h1 * m14 + h2 * m15 - (e0 * r3 + e1 * r4 + e2 * r5))
        Po[r, 5] += T * (h0 * m16 + h1 * m17 + h2 * m18 - (e0 * r6 + e1 * r7 + e2 * r8))
        # M3 = -[w]x has a zero diagonal: h * 0.0 kept (the same arithmetic as a full row)
        Po[r, 6] += T * (h0 * 0.0 + h1 * m31 + h2 * m32 - Po[r, 9])
        Po[r, 7] += T * (h0 * m33 + h1 * 0.0 + h2 * m35 - Po[r, 10])
        Po[r, 8] += T * (h0 * m36 + h1 * m37 + h2 * 0.0 - Po[r, 11])
    for r in range(9, 15):
        for c in range(9):
            Po[r, c] = Po[c, r]
    for a in range(3):
        Po[3 + a, 3 + a] += qn[1] * T
        Po[6 + a, 6 + a] += qn[0] * T
        Po[9 + a, 9 + a] += qn[2] * T
        Po[12 + a, 12 + a] += qn[3] * T


@compiled
def _apply(P, dx, ph, S, y):
    """dx += K y, P -= K (P h)^T with K = P h / S, on P's upper triangle only (P is
    symmetric: the updates read and write the upper triangle, :func:`inject` mirrors it)."""
    inv = 1.0 / S
    for a in range(15):
        ka = ph[a] * inv
        dx[a] += ka * y
        for b in range(a, 15):
            P[a, b] -= ka * ph[b]


@compiled
def update_axis(x, P, dx, i, z, r, ph):
    """Scalar update of error-state component i (< 6: p or v) with measurement z of
    nominal x[i], variance r (``dx`` accumulates the error-state estimate; ``ph`` work; P's
    upper triangle)."""
    for a in range(i):
        ph[a] = P[a, i]
    for a in range(i, 15):
        ph[a] = P[i, a]
    S = ph[i] + r
    _apply(P, dx, ph, S, z - x[i] - dx[i])


@compiled
def update_yaw(x, P, dx, z, r, ph, R):
    """Scalar update with a heading measurement z [rad] of variance r (module docstring;
    ``R``: work space, 9; P's upper triangle)."""
    rot(x[X_Q:X_Q + 4], R)
    n = R[0] * R[0] + R[3] * R[3]
    h1 = (R[3] * R[2] - R[0] * R[5]) / n
    h2 = (R[0] * R[4] - R[3] * R[1]) / n
    for a in range(7):
        ph[a] = P[a, 7] * h1 + P[a, 8] * h2
    ph[7] = P[7, 7] * h1 + P[7, 8] * h2
    ph[8] = P[7, 8] * h1 + P[8, 8] * h2
    for a in range(9, 15):
        ph[a] = P[7, a] * h1 + P[8, a] * h2
    S = h1 * ph[7] + h2 * ph[8] + r
    _apply(P, dx, ph, S, wrap(z - yaw_of(x[6], x[7], x[8], x[9]) - h1 * dx[7] - h2 * dx[8]))


@compiled
def inject(x, P, dx):
    """x <- x (+) dx, P <- G P G^T (G_theta = I - [dtheta/2]x), P symmetrised, dx <- 0.
    P's upper triangle is read (the updates leave the lower one stale): mirrored first."""
    for a in range(15):
        for b in range(a + 1, 15):
            P[b, a] = P[a, b]
    for a in range(3):
        x[X_P + a] += dx[a]
        x[X_V + a] += dx[3 + a]
        x[X_BG + a] += dx[9 + a]
        x[X_BA + a] += dx[12 + a]
    t1, t2, t3 = 0.5 * dx[6], 0.5 * dx[7], 0.5 * dx[8]
    quat_exp_mul(x[X_Q:X_Q + 4], dx[6], dx[7], dx[8], x[X_Q:X_Q + 4])
    for c in range(15):  # rows theta: G P
        a0, a1, a2 = P[6, c], P[7, c], P[8, c]
        P[6, c] = a0 + t3 * a1 - t2 * a2
        P[7, c] = -t3 * a0 + a1 + t1 * a2
        P[8, c] = t2 * a0 - t1 * a1 + a2
    for r in range(15):  # columns theta: (G P) G^T
        a0, a1, a2 = P[r, 6], P[r, 7], P[r, 8]
        P[r, 6] = a0 + t3 * a1 - t2 * a2
        P[r, 7] = -t3 * a0 + a1 + t1 * a2
        P[r, 8] = t2 * a0 - t1 * a1 + a2
    # symmetrise: only the theta rows and columns can differ (P is exactly symmetric after
    # the mirror, and G touches nothing else)
    for a in range(15):
        for b in range(6, 9):
            if a < b or a > 8:
                m = 0.5 * (P[a, b] + P[b, a])
                P[a, b] = m
                P[b, a] = m
        dx[a] = 0.0


@compiled
def fuse(s, x, P, row):
    """Fuse ``pend`` row ``row`` (position [and velocity], or heading) into the error state
    ``est[E_DX:]`` and P's upper triangle; :func:`inject` ends the tick's updates."""
    cfg, pend, est = s.cfg, s.pend, s.est
    dx = est[E_DX:E_DX + 15]
    ph = est[E_PH:E_PH + 15]
    if pend[row, 2] == K_POS:
        for a in range(3):
            update_axis(x, P, dx, a, pend[row, 3 + a], cfg[C_R_POS + a], ph)
        if s.icfg[I_VEL] != 0:
            for a in range(3):
                update_axis(x, P, dx, 3 + a, pend[row, 6 + a], cfg[C_R_VEL], ph)
    else:
        update_yaw(x, P, dx, pend[row, 3], cfg[C_R_HDG], ph, est[E_W:E_W + 9])


@compiled
def ekf_step(s, k):
    """The EKF at estimator tick k (a plant step, a multiple of ``icfg[I_N_EST]``; the IMU
    samples of the period averaged in ``est[E_U:E_U+6]`` by :func:`accumulate`): propagate,
    fuse what is delivered now at its own time (replaying the stored samples since), and put
    the result into the output predictor's state ``est[E_OUT:E_OUT+16]``."""
    cfg, ic, est, pend = s.cfg, s.icfg, s.est, s.pend
    rx, rP, ru = s.ring_x, s.ring_P, s.ring_u
    n = rx.shape[0]
    n_est = ic[I_N_EST]
    j = k // n_est
    T = cfg[C_T_EST]
    g = cfg[C_G]
    qn = est[E_QN:E_QN + 4]
    qn[0], qn[1], qn[2], qn[3] = cfg[C_Q_G], cfg[C_Q_A], cfg[C_Q_BG], cfg[C_Q_BA]
    wk = est[E_W:E_W + 27]
    slot = j % n
    # the earliest measurement delivered now
    jm = j + 1
    for r in range(pend.shape[0]):
        if pend[r, 2] != K_FREE and pend[r, 0] <= k:
            jm = min(jm, int(pend[r, 1]) // n_est)
    if k != 0:
        for a in range(6):
            ru[slot, a] = est[E_U + a]
        if jm >= j:  # (jm < j: the replay below propagates to this tick, from the fused state)
            prev = (j - 1) % n
            predict(rx[prev], rP[prev], ru[slot], T, qn, g, rx[slot], rP[slot], wk)
    if jm <= j:
        for jj in range(jm, j + 1):
            sl = jj % n
            if jj > jm:
                predict(rx[(jj - 1) % n], rP[(jj - 1) % n], ru[sl], T, qn, g, rx[sl], rP[sl],
                        wk)
            fused = False
            for kind in (K_POS, K_HDG):  # a fixed order for measurements of one time
                for r in range(pend.shape[0]):
                    if (pend[r, 2] == kind and pend[r, 0] <= k
                            and int(pend[r, 1]) // n_est == jj):
                        fuse(s, rx[sl], rP[sl], r)
                        deliver(s, k, r)
                        pend[r, 2] = K_FREE
                        fused = True
            if fused:  # one injection for all the updates of this tick
                inject(rx[sl], rP[sl], est[E_DX:E_DX + 15])
    est[E_J] = j
    for a in range(N_X):
        est[E_OUT + a] = rx[slot, a]


@compiled
def period_draws_on(s):
    """Whether the IMU's white noise is drawn per filter period (sensors.period_draws: the
    output predictor off, a period of more than one IMU sample, and white noise)."""
    return (s.icfg[I_OUT] == 0 and s.cfg[C_S_SUM] > 0.0
            and (s.cfg[C_GYR_SIG] > 0.0 or s.cfg[C_ACC_SIG] > 0.0))


@compiled
def accumulate(s, k):
    """Add the IMU sample of plant step k to the estimator period's average (the gyro's mean;
    the specific force rotated into the period's first body frame by the integrated gyro,
    then averaged: a delta-velocity over the period); at an estimator tick write the averages
    into ``est[E_U:E_U+6]``, restart, and return True."""
    cfg, st, est = s.cfg, s.state, s.est
    tick = k % s.icfg[I_N_EST] == 0
    if k != 0:
        R = est[E_W:E_W + 9]
        dq = est[E_DQ:E_DQ + 4]
        rot(dq, R)
        ax, ay, az = st[S_IMU + 3], st[S_IMU + 4], st[S_IMU + 5]
        for r in range(3):
            est[E_ACC + r] += st[S_IMU + r]
            est[E_ACC + 3 + r] += R[3 * r] * ax + R[3 * r + 1] * ay + R[3 * r + 2] * az
        if not tick:  # (at a tick the integrated rotation restarts below)
            T = cfg[C_T_IMU]
            quat_exp_mul(dq, st[S_IMU] * T, st[S_IMU + 1] * T, st[S_IMU + 2] * T, dq)
        est[E_NACC] += 1.0
    if not tick:
        return False
    if k != 0:
        if period_draws_on(s):  # the other samples' white noise, drawn at the tick
            for a in range(6):
                est[E_ACC + a] += st[S_NSUM + a]
        c = est[E_NACC]
        for a in range(6):
            est[E_U + a] = est[E_ACC + a] / c
            est[E_ACC + a] = 0.0
        est[E_DQ], est[E_DQ + 1], est[E_DQ + 2], est[E_DQ + 3] = 1.0, 0.0, 0.0, 0.0
        est[E_NACC] = 0.0
    return True


@compiled
def output_predict(s):
    """Between estimator ticks: the output state ``est[E_OUT:]`` propagated with the IMU
    sample just taken (nominal kinematics, no covariance), as PX4's output predictor."""
    out = s.est[E_OUT:E_OUT + N_X]
    propagate(out, s.state[S_IMU:S_IMU + 6], s.cfg[C_T_IMU], s.cfg[C_G], out,
              s.est[E_W:E_W + 27])
