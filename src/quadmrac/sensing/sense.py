"""The sensing step the flight loop calls every plant step: sensors, then the estimator.

``sense(s, k, x, xhat)`` (compiled; the same shape as ``world_measure(world, k, x, xm)``):
at plant step k with true state x, runs the sensors (:func:`~quadmrac.sensing.sensors.sensors_step`)
and the estimator of ``s.icfg[I_EST]``, and writes into ``xhat`` (13) the state the laws get:

- ``truth``: x itself (the sensors still run and their measurements are logged);
- ``ekf``: the error-state EKF of :mod:`quadmrac.sensing.ekf` (p, v, q estimates; body rates
  = gyro - estimated bias), at its own rate, carried by the output predictor at every IMU
  sample, held between IMU samples (a runner that reads the estimate only at estimator ticks
  may turn the output predictor off, :func:`reads_only_at_ticks`: the flight loop does);
- ``complementary``: the fixed-gain filter of :mod:`quadmrac.sensing.complementary`.

:func:`make_sensing` builds the :class:`~quadmrac.sensing.sensors.Sensing` arrays of one
flight in Python from a scenario (``scenario.sensing``, a
:class:`~quadmrac.sensing.config.SensingConfig` or None: sensing off, ``s.icfg[I_ON] == 0``).
"""

from __future__ import annotations

import math

import numpy as np

from ..numba_cache import njit
from . import config as C
from .complementary import cf_step
from .ekf import (
    E_DQ,
    E_F,
    E_OUT,
    E_XHAT,
    N_EST,
    N_X,
    X_BA,
    X_BG,
    accumulate,
    ekf_step,
    output_predict,
    period_draws_on,
)
from .sensors import (
    compiled,
    C_ACC_BW,
    C_ACC_SIG,
    C_CF_K1,
    C_CF_K2,
    C_CF_K3,
    C_CF_KH,
    C_DRIFT,
    C_DT,
    C_G,
    C_GYR_BW,
    C_GYR_SIG,
    C_HDG_SIG,
    C_POS_SIG,
    C_Q_A,
    C_Q_BA,
    C_Q_BG,
    C_Q_G,
    C_R_HDG,
    C_R_POS,
    C_R_VEL,
    C_S_SUM,
    C_SF_ALPHA,
    C_T_EST,
    C_T_IMU,
    C_VEL_SIG,
    C_W_COND,
    C_W_ON_S,
    EST_COMPLEMENTARY,
    EST_EKF,
    EST_TRUTH,
    I_D_HDG,
    I_D_POS,
    I_EST,
    I_N_EST,
    I_N_HDG,
    I_N_IMU,
    I_N_POS,
    I_N_WALK,
    I_ON,
    I_OUT,
    I_SEED,
    I_VEL,
    K_FREE,
    N_CFG,
    N_ICFG,
    N_SSTATE,
    N_STREAMS,
    PEND_W,
    S_BA,
    S_BG,
    S_IMU,
    S_MEAS,
    S_NEW,
    S_NSUM,
    S_Q,
    S_V,
    S_W,
    WALK_DT,
    Sensing,
    deliver_all,
    sensors_step,
)

KINDS = {"truth": EST_TRUTH, "ekf": EST_EKF, "complementary": EST_COMPLEMENTARY}
MIN_SIGMA = {"pos": 1e-4, "vel": 1e-3, "hdg": 1e-4, "gyro": 1e-5, "accel": 1e-4,
             "walk": 1e-7}  # the filter's floors: an ideal channel is not trusted infinitely


def off() -> Sensing:
    """The sensing of a flight without issue-18 sensors (``icfg[I_ON] == 0``)."""
    return Sensing(np.zeros(N_CFG), np.zeros(N_ICFG, np.int64), np.zeros(N_SSTATE),
                   np.zeros(N_STREAMS, np.uint64), np.full((1, PEND_W), K_FREE), np.zeros(N_EST),
                   np.zeros((1, N_X)), np.zeros((1, 15, 15)), np.zeros((1, 6)))


def make_sensing(scenario, dt: float | None = None, seed: int | None = None) -> Sensing:
    """The :class:`Sensing` arrays of one flight of ``scenario`` (its ``sensing`` config,
    ``dt``, ``seed``, initial state and gravity unless given)."""
    cfg = getattr(scenario, "sensing", None)
    if cfg is None:
        return off()
    return build(cfg, float(scenario.dt if dt is None else dt),
                 int(scenario.seed if seed is None else seed), np.asarray(scenario.x0, float),
                 float(scenario.params.g))


def build(cfg: C.SensingConfig, dt: float, seed: int, x0, g: float = 9.81) -> Sensing:
    """:func:`make_sensing` from a :class:`~quadmrac.sensing.config.SensingConfig`."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise C.SensingError("seed", f"must be an integer >= 0, got {seed!r}")
    imu, pos, hdg = cfg.imu, cfg.position, cfg.heading
    n_imu, n_est, n_pos, d_pos, n_hdg, d_hdg = C.timing(cfg, dt)
    T = n_imu * dt
    c = np.zeros(N_CFG)
    c[C_DT], c[C_G], c[C_T_IMU], c[C_T_EST] = dt, g, T, n_est * dt
    c[C_GYR_SIG] = imu.gyro_noise_density / math.sqrt(T)
    c[C_ACC_SIG] = imu.accel_noise_density / math.sqrt(T)
    n_walk = max(1, round(WALK_DT / T))
    c[C_GYR_BW] = imu.gyro_bias_walk * math.sqrt(n_walk * T)
    c[C_ACC_BW] = imu.accel_bias_walk * math.sqrt(n_walk * T)
    c[C_POS_SIG:C_POS_SIG + 3] = pos.sigma_m
    c[C_VEL_SIG] = pos.velocity_sigma_m_s
    c[C_DRIFT] = pos.drift_m_sqrt_s * math.sqrt(n_pos * dt) if n_pos else 0.0
    c[C_HDG_SIG] = hdg.sigma_rad
    # the estimator's noise (variances of the continuous densities, floored)
    f = MIN_SIGMA
    c[C_Q_G] = cfg.noise_scale * max(imu.gyro_noise_density, f["gyro"]) ** 2
    c[C_Q_A] = cfg.noise_scale * max(imu.accel_noise_density, f["accel"]) ** 2
    c[C_Q_BG] = cfg.noise_scale * max(imu.gyro_bias_walk, f["walk"]) ** 2
    c[C_Q_BA] = cfg.noise_scale * max(imu.accel_bias_walk, f["walk"]) ** 2
    c[C_R_POS:C_R_POS + 3] = [max(sg, f["pos"]) ** 2 for sg in pos.sigma_m]
    c[C_R_VEL] = max(pos.velocity_sigma_m_s, f["vel"]) ** 2
    c[C_R_HDG] = max(hdg.sigma_rad, f["hdg"]) ** 2
    c[C_SF_ALPHA] = alpha = 1.0 - math.exp(-2.0 * math.pi * cfg.specific_force_cutoff_hz * T)
    # the period draws (sensors.period_draws): m = n - 1 other samples in a filter period
    m = n_est // n_imu - 1
    if m > 0:
        d = [alpha * (1.0 - alpha) ** j for j in range(1, m + 1)]  # the low-pass's weights
        c[C_S_SUM] = math.sqrt(m)
        c[C_W_ON_S] = sum(d) / m  # Cov(W, S) / Var(S)
        c[C_W_COND] = math.sqrt(max(sum(w * w for w in d) - sum(d) ** 2 / m, 0.0))
    w = 2.0 * math.pi * cfg.bandwidth_hz  # complementary: (s + w)^3 per axis
    c[C_CF_K1], c[C_CF_K2], c[C_CF_K3] = 3 * w, 3 * w * w, w ** 3 / g
    c[C_CF_KH] = w
    ic = np.zeros(N_ICFG, np.int64)
    ic[I_ON], ic[I_EST], ic[I_N_IMU] = 1, KINDS[cfg.estimator], n_imu
    ic[I_N_POS], ic[I_D_POS], ic[I_VEL] = n_pos, d_pos, int(pos.velocity_sigma_m_s > 0)
    ic[I_N_HDG], ic[I_D_HDG], ic[I_N_EST], ic[I_N_WALK] = n_hdg, d_hdg, n_est, n_walk
    ic[I_OUT] = 1
    ic[I_SEED] = np.int64(seed) if seed < 2 ** 63 else np.int64(seed - 2 ** 64)
    ss = np.random.SeedSequence([int(seed), 18])
    rng = ss.generate_state(N_STREAMS + 1, np.uint64)
    gen = np.random.default_rng(int(rng[N_STREAMS]))
    st = np.zeros(N_SSTATE)
    x0 = np.asarray(x0, float)
    st[S_BG:S_BG + 3] = imu.gyro_bias_initial * gen.standard_normal(3)
    st[S_BA:S_BA + 3] = imu.accel_bias_initial * gen.standard_normal(3)
    st[S_V:S_V + 3], st[S_Q:S_Q + 4], st[S_W:S_W + 3] = x0[3:6], x0[6:10], x0[10:13]
    st[S_MEAS:S_MEAS + 7] = np.nan
    n_pend = (d_pos // n_pos + 2 if n_pos else 0) + (d_hdg // n_hdg + 2 if n_hdg else 0)
    pend = np.zeros((max(n_pend, 1), PEND_W))
    pend[:, 2] = K_FREE
    n_ring = max(d_pos, d_hdg) // n_est + 2
    ring_x = np.zeros((n_ring, N_X))
    ring_x[:, 0:10] = x0[0:10]
    ring_P = np.zeros((n_ring, 15, 15))
    p0 = np.concatenate([np.maximum(np.array(pos.sigma_m), 1e-3), [0.01] * 3, [0.01] * 3,
                         [max(imu.gyro_bias_initial, f["gyro"])] * 3,
                         [max(imu.accel_bias_initial, f["accel"])] * 3])
    ring_P[:] = np.diag(p0 ** 2)
    est = np.zeros(N_EST)
    est[E_XHAT:E_XHAT + 13] = x0
    est[E_F + 2] = g
    est[E_DQ] = 1.0
    est[E_OUT:E_OUT + 10] = x0[0:10]
    return Sensing(c, ic, st, rng[:N_STREAMS].copy(), pend, est, ring_x, ring_P,
                   np.zeros((n_ring, 6)))


# the one sensing function that is called, not inlined (everything under it is: sensors.compiled):
# the runners call it by address (sim/calls.py), so its code is generated once, not again in
# every flight loop (inlined, it was no faster: docs/sensors.md, Speed)
@njit(cache=True, _nrt=False, forceinline=False)
def sense(s, k, x, xhat):
    """Sensors then estimator at plant step k on the true state x; ``xhat`` (13) gets what
    the laws see (module docstring)."""
    if s.icfg[I_ON] == 0:
        for c in range(13):
            xhat[c] = x[c]
        return
    sensors_step(s, k, x)
    kind = s.icfg[I_EST]
    est, st = s.est, s.state
    if kind == EST_TRUTH:
        deliver_all(s, k)
        for c in range(13):
            xhat[c] = x[c]
        return
    if k == 0 or st[S_NEW] != 0.0:  # an IMU sample (k = 0: the start)
        if accumulate(s, k):  # an estimator tick
            if kind == EST_EKF:
                ekf_step(s, k)
            else:
                cf_step(s, k)
        elif s.icfg[I_OUT] != 0:
            output_predict(s)
        out = est[E_OUT:E_OUT + N_X]
        for a in range(10):
            est[E_XHAT + a] = out[a]
        if k != 0:
            al = s.cfg[C_SF_ALPHA]
            for a in range(3):
                est[E_XHAT + 10 + a] = st[S_IMU + a] - out[X_BG + a]
                est[E_F + a] += al * (st[S_IMU + 3 + a] - out[X_BA + a] - est[E_F + a])
            if k % s.icfg[I_N_EST] == 0 and period_draws_on(s):  # the period's other samples
                for a in range(3):
                    est[E_F + a] += st[S_NSUM + 6 + a]
    for c in range(13):
        xhat[c] = est[E_XHAT + c]


@compiled
def reads_only_at_ticks(s, every_a, every_b, every_c):
    """Turn the output predictor off (``icfg[I_OUT] = 0``) when the estimate is read only every
    ``every_a``, ``every_b`` and ``every_c`` plant steps (0: never) and each is a multiple of the
    estimator's period: then every read falls on an estimator tick, where the output state is
    the filter's own, and what the predictor carried between ticks is never read (the flight
    loop: its laws' and log's periods). The estimate read at a tick, the rates and the filtered
    specific force are unchanged; between ticks ``xhat`` then holds p, v, q of the last tick.
    Returns whether it turned it off."""
    n = s.icfg[I_N_EST]
    if s.icfg[I_ON] == 0 or n <= 0:
        return False
    for e in (every_a, every_b, every_c):
        if e != 0 and e % n != 0:
            return False
    s.icfg[I_OUT] = 0
    return True


@compiled
def measurement_into(s, row):
    """The last delivered measurement (p (3), v (3), yaw; NaN where none yet) into ``row``."""
    for c in range(7):
        row[c] = s.state[S_MEAS + c]


@compiled
def specific_force(s, out):
    """The estimator's low-pass filtered specific force (body frame, bias removed) [m/s^2],
    what INDI needs: the cut-off is ``[estimator] specific_force_cutoff_hz``."""
    for a in range(3):
        out[a] = s.est[E_F + a]
