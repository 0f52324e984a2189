"""Sensors as they are (issue 18): an IMU at its own rate with white noise given as densities
and bias random walks, a position source (with velocity where it has one) and a heading source
with their own rates, noise and delays; compiled, allocation-free, seeded per flight.

One flight's sensing is a :class:`Sensing` of arrays (float ``cfg``, int64 ``icfg``, float
``state``, the uint64 random ``rng`` streams, the ``pend`` queue of sampled but not yet
delivered measurements and the estimator's ring buffers ``ring_x``, ``ring_P``, ``ring_u``),
built by :func:`quadmrac.sensing.sense.make_sensing`. :func:`sensors_step` runs every plant
step k on the true state x:

- IMU, every ``icfg[I_N_IMU]`` plant steps (period T): what a delta-angle / delta-velocity IMU
  reports over the last period, as rates:
  gyro = (w(t-T) + w(t)) / 2 + b_g + n_g, accel = R(q(t-T))^T ((v(t) - v(t-T)) / T - g) + b_a
  + n_a with g = (0, 0, -g), n ~ N(0, (density^2 / T)) per axis (sigma = density sqrt(rate)).
  The period draws: when nothing reads the samples between estimator ticks (``icfg[I_OUT]``
  = 0, a filter period of n > 1 samples, not the ``truth`` estimator), the white noise is
  drawn only at a tick: the tick's sample its own, and the other n - 1 samples' as what the
  estimator reads of it (:func:`period_draws`: their sum per axis, added to the period's sums
  by ``ekf.accumulate``, and its share in the specific-force low-pass, added by ``sense``),
  the same distribution of everything read at the ticks (docs/sensors.md, The models).
  Then, every ``icfg[I_N_WALK]`` samples (:data:`WALK_DT`), the biases walk:
  b += sigma_walk sqrt(n_walk T) N(0, 1) (held in between).
- position source, every ``icfg[I_N_POS]`` steps: p + drift + N(0, sigma^2) (and v + noise
  when it has velocity), delivered ``icfg[I_D_POS]`` steps later; the drift is a random walk of
  ``drift_m_sqrt_s`` advanced at each sample.
- heading, every ``icfg[I_N_HDG]`` steps: the yaw atan2(R10, R00) + noise, wrapped to
  (-pi, pi], delivered ``icfg[I_D_HDG]`` steps later.

Random numbers: one splitmix64 stream per channel (IMU white noise, bias walks, position,
heading, drift), seeded from the whole 64-bit flight seed (numpy SeedSequence), normals in
pairs by Marsaglia's polar method; a change of one channel's rate leaves the other channels' draws as they were.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..numba_cache import njit

# Every compiled function of sensing/ is compiled without Numba's runtime (NRT): none of them
# allocates, and without the runtime Numba does not reference-count the arrays they take apart
# and pass on (the Sensing fields, slices, rows of the ring buffers): those atomic increments
# and decrements were half the sensing step's time (docs/sensors.md, Speed). An allocation
# added to one of them does not compile, which keeps them allocation-free. Rule: they return
# scalars (or nothing), never an array: their callers, compiled with the runtime, would
# release a reference to it that was never taken, and free the array under the flight
# (tests/test_runtime_free.py and tests/sensing/test_loop.py check both). The plant step's
# decorator (model.plant.kernel) plus forceinline (LLVM's alwaysinline): every sensing function
# is inlined into its caller, so a sensing step is one function (sense, itself called through
# the one non-inlined wrapper of sim/step.py). Called, each passed its arrays as flattened
# structs on the stack (7-11 words an array: a predict call pushed about 60, ekf_step's
# self time was mostly those pushes): inlined, the sensing part of a mocap + EKF plant step
# costs about 17 % less, the flights bit for bit the same (docs/sensors.md, Speed).
compiled = njit(cache=True, _nrt=False, forceinline=True)
# the random draws, inlined into their callers by Numba (its IR, not LLVM): each takes its
# stream as a constant, and compiled as functions of their own they compiled once per
# stream (5 signatures each, 2-3 s of a cold compile)
draw = njit(cache=True, _nrt=False, inline="always")

# cfg (float)
C_DT, C_G, C_T_IMU, C_GYR_SIG, C_ACC_SIG, C_GYR_BW, C_ACC_BW = range(7)
C_POS_SIG, C_VEL_SIG, C_DRIFT, C_HDG_SIG = 7, 10, 11, 12
C_Q_G, C_Q_A, C_Q_BG, C_Q_BA, C_R_POS, C_R_VEL, C_R_HDG = 13, 14, 15, 16, 17, 20, 21
C_SF_ALPHA, C_CF_K1, C_CF_K2, C_CF_K3, C_CF_KH, C_T_EST = 22, 23, 24, 25, 26, 27
# the period draws (period_draws): for a filter period of n IMU samples, sqrt(m) (m = n - 1, the
# samples besides the tick's; 0: no period draws), and the specific-force low-pass's share of
# those samples' noise: its coefficient on their sum (C_W_ON_S) and its std given the sum
C_S_SUM, C_W_ON_S, C_W_COND = 28, 29, 30
N_CFG = 31
# icfg (int64)
I_ON, I_EST, I_N_IMU, I_N_POS, I_D_POS, I_VEL, I_N_HDG, I_D_HDG, I_SEED, I_N_EST = range(10)
I_N_WALK = 10  # IMU samples per bias-walk step
I_OUT = 11  # 1: the output predictor runs between estimator ticks; 0: nobody reads it (below)
N_ICFG = 12
WALK_DT = 0.01  # [s]: the biases walk every 10 ms (held in between: they are slow)
EST_TRUTH, EST_EKF, EST_COMPLEMENTARY = 0, 1, 2
# state (float): true biases, the truth at the last IMU tick, the last IMU sample, a flag
# (a new IMU sample at this step), the position drift, the last delivered measurement
S_BG, S_BA, S_V, S_Q, S_W, S_IMU, S_NEW, S_DRIFT, S_MEAS = 0, 3, 6, 9, 13, 16, 22, 23, 26
# S_MEAS: p (3), v (3), yaw; NaN until delivered. S_NSUM: at a filter tick with the period
# draws, the white noise of the period's other samples: their sum (gyro 3, accel 3) and the
# specific-force low-pass's weighted sum of the accel's (3)
S_NSUM = 33
N_SSTATE = 42
# rng streams
R_IMU, R_WALK, R_POS, R_HDG, R_DRIFT = range(5)
N_STREAMS = 5
# pend rows: [deliver at step, measured at step, kind, values (6)]; kind -1 = free
K_FREE, K_POS, K_HDG = -1.0, 0.0, 1.0
PEND_W = 9


class Sensing(NamedTuple):
    """One flight's sensors and estimator as arrays (layout in the module's constants and in
    :mod:`quadmrac.sensing.ekf`). A batch stacks each field along a leading axis."""

    cfg: np.ndarray
    icfg: np.ndarray
    state: np.ndarray
    rng: np.ndarray
    pend: np.ndarray
    est: np.ndarray
    ring_x: np.ndarray
    ring_P: np.ndarray
    ring_u: np.ndarray


@draw
def next_u64(rng, i):
    """splitmix64: the next 64-bit output of stream i."""
    z = rng[i] + np.uint64(0x9E3779B97F4A7C15)
    rng[i] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@draw
def uniform(rng, i):
    """A uniform draw in [0, 1) from stream i (the top 53 bits of one splitmix64 output)."""
    return float(next_u64(rng, i) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@draw
def normal2(rng, i):
    """Two independent standard normal draws from stream i: Marsaglia's polar method (a point
    uniform in the square [-1, 1)^2 until it falls inside the unit disc, 4/pi = 1.27 tries on
    average; then one log, one sqrt, one division and no sin/cos: twice as fast as Box-Muller,
    tests/sensing/test_sensors.py checks the distribution)."""
    while True:
        u = 2.0 * uniform(rng, i) - 1.0
        v = 2.0 * uniform(rng, i) - 1.0
        r2 = u * u + v * v
        if r2 < 1.0 and r2 > 0.0:
            m = np.sqrt(-2.0 * np.log(r2) / r2)
            return u * m, v * m


@draw
def normal(rng, i):
    """One standard normal draw from stream i (the first of :func:`normal2`'s pair)."""
    n1, _ = normal2(rng, i)
    return n1


@compiled
def yaw_of(q0, q1, q2, q3):
    """The heading atan2(R10, R00) of a body-to-world quaternion."""
    return np.arctan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3))


@compiled
def wrap(a):
    """An angle wrapped to (-pi, pi]."""
    return a - 2.0 * np.pi * np.ceil((a - np.pi) / (2.0 * np.pi))


@compiled
def _push(pend, deliver, measured, kind):
    for r in range(pend.shape[0]):
        if pend[r, 2] == K_FREE:
            pend[r, 0] = deliver
            pend[r, 1] = measured
            pend[r, 2] = kind
            return r
    return -1  # full: cannot happen with make_sensing's size


@compiled
def period_draws(cfg, st, rng, sg, sa):
    """The white noise of a filter period's samples other than the tick's own, drawn at the
    tick as what the estimator reads of it (the period draws, module docstring): per axis the
    sum of the m = n - 1 samples' gyro and accel noise, N(0, m sigma^2), and the accel's share in
    the specific-force low-pass, W = sum_j alpha (1 - alpha)^j n_j (j = 1..m samples before the
    tick), drawn given its sum (jointly Gaussian: W = c S + d z), into ``st[S_NSUM:]``."""
    ss, ws, wc = cfg[C_S_SUM], cfg[C_W_ON_S], cfg[C_W_COND]
    for a in range(3):
        n1, n2 = normal2(rng, R_IMU)
        st[S_NSUM + a] = sg * ss * n1
        st[S_NSUM + 3 + a] = sa * ss * n2
    n1, n2 = normal2(rng, R_IMU)
    n3, _ = normal2(rng, R_IMU)
    st[S_NSUM + 6] = ws * st[S_NSUM + 3] + sa * wc * n1
    st[S_NSUM + 7] = ws * st[S_NSUM + 4] + sa * wc * n2
    st[S_NSUM + 8] = ws * st[S_NSUM + 5] + sa * wc * n3


@compiled
def sensors_step(s, k, x):
    """The sensors at plant step k on the true state x (module docstring): the IMU sample
    (``state[S_IMU:S_IMU+6]``, ``state[S_NEW]`` = 1 when one was taken at this step) and the
    position and heading samples into the ``pend`` queue."""
    cfg, ic, st, rng, pend = s.cfg, s.icfg, s.state, s.rng, s.pend
    st[S_NEW] = 0.0
    if k % ic[I_N_IMU] == 0:
        if k > 0:
            T = cfg[C_T_IMU]
            q0, q1, q2, q3 = st[S_Q], st[S_Q + 1], st[S_Q + 2], st[S_Q + 3]
            ax = (x[3] - st[S_V]) / T
            ay = (x[4] - st[S_V + 1]) / T
            az = (x[5] - st[S_V + 2]) / T + cfg[C_G]
            # R^T a with R = R(q at the last tick)
            fx = ((1 - 2 * (q2 * q2 + q3 * q3)) * ax + 2 * (q1 * q2 + q0 * q3) * ay
                  + 2 * (q1 * q3 - q0 * q2) * az)
            fy = (2 * (q1 * q2 - q0 * q3) * ax + (1 - 2 * (q1 * q1 + q3 * q3)) * ay
                  + 2 * (q2 * q3 + q0 * q1) * az)
            fz = (2 * (q1 * q3 + q0 * q2) * ax + 2 * (q2 * q3 - q0 * q1) * ay
                  + (1 - 2 * (q1 * q1 + q2 * q2)) * az)
            sg, sa = cfg[C_GYR_SIG], cfg[C_ACC_SIG]
            for a in range(3):
                st[S_IMU + a] = 0.5 * (st[S_W + a] + x[10 + a]) + st[S_BG + a]
            st[S_IMU + 3] = fx + st[S_BA]
            st[S_IMU + 4] = fy + st[S_BA + 1]
            st[S_IMU + 5] = fz + st[S_BA + 2]
            if sg > 0.0 or sa > 0.0:  # six normals: three pairs
                per_sample = (ic[I_OUT] != 0 or ic[I_EST] == EST_TRUTH
                              or cfg[C_S_SUM] == 0.0)
                tick = k % ic[I_N_EST] == 0
                if per_sample or tick:
                    for a in range(3):
                        n1, n2 = normal2(rng, R_IMU)
                        st[S_IMU + a] += sg * n1
                        st[S_IMU + 3 + a] += sa * n2
                if not per_sample and tick:
                    period_draws(cfg, st, rng, sg, sa)
            bg, ba = cfg[C_GYR_BW], cfg[C_ACC_BW]
            if (bg > 0.0 or ba > 0.0) and (k // ic[I_N_IMU]) % ic[I_N_WALK] == 0:
                for a in range(3):
                    n1, n2 = normal2(rng, R_WALK)
                    st[S_BG + a] += bg * n1
                    st[S_BA + a] += ba * n2
            st[S_NEW] = 1.0
        for a in range(3):
            st[S_V + a] = x[3 + a]
            st[S_W + a] = x[10 + a]
        for a in range(4):
            st[S_Q + a] = x[6 + a]
    if ic[I_N_POS] > 0 and k % ic[I_N_POS] == 0:
        r = _push(pend, k + ic[I_D_POS], k, K_POS)
        if cfg[C_DRIFT] > 0.0:
            for a in range(3):
                st[S_DRIFT + a] += cfg[C_DRIFT] * normal(rng, R_DRIFT)
        for a in range(3):
            sp = cfg[C_POS_SIG + a]
            pend[r, 3 + a] = x[a] + st[S_DRIFT + a] + (sp * normal(rng, R_POS) if sp > 0.0
                                                       else 0.0)
        sv = cfg[C_VEL_SIG]
        for a in range(3):
            if ic[I_VEL] != 0:
                pend[r, 6 + a] = x[3 + a] + (sv * normal(rng, R_POS) if sv > 0.0 else 0.0)
            else:
                pend[r, 6 + a] = np.nan
    if ic[I_N_HDG] > 0 and k % ic[I_N_HDG] == 0:
        r = _push(pend, k + ic[I_D_HDG], k, K_HDG)
        sh = cfg[C_HDG_SIG]
        y = yaw_of(x[6], x[7], x[8], x[9])
        pend[r, 3] = wrap(y + (sh * normal(rng, R_HDG) if sh > 0.0 else 0.0))


@compiled
def deliver(s, k, row):
    """Record pend row ``row`` (due at step k) as the last delivered measurement."""
    st, pend = s.state, s.pend
    if pend[row, 2] == K_POS:
        for a in range(6):
            st[S_MEAS + a] = pend[row, 3 + a]
    else:
        st[S_MEAS + 6] = pend[row, 3]


@compiled
def deliver_all(s, k):
    """Deliver (and free) every measurement due at step k, without an estimator."""
    pend = s.pend
    for r in range(pend.shape[0]):
        if pend[r, 2] != K_FREE and pend[r, 0] <= k:
            deliver(s, k, r)
            pend[r, 2] = K_FREE
