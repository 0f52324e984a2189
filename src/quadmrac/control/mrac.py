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
Each axis' cfg also holds its robust modification (:mod:`quadmrac.control.robust`: dead-zone,
sigma-, e-modification or smooth projection onto the same box; :func:`adapt`), written by
:func:`set_robust`; the paper's default (a dead-zone of size 0) is the unmodified law.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..numba_cache import njit
from . import hedging, prefilter, robust
from .conversion import thrust_along_body, TAN_MAX_TILT, body_moments, convert_thrust_first
from .hedging import (attitude_hedged, hedge_attitude, hedge_cfg, hedge_position,
                      position_hedged, remember)
from .law import (CMD_QD, CMD_U1, CMD_WD, OUT_ATTITUDE, OUT_MOMENTS, OUT_MOMENTS_PRIORITISED,
                  REF_A, REF_J, REF_P, REF_V, REF_YAW, Law, LawSpec, axis_names, make_law)
from .levels import (ADAPTIVE_NAMES, C_AD, C_ATT_HEDGE, C_BD, C_FMAX, C_GR, C_GT, C_H,
                     C_HEDGE, C_KRMAX, C_KRMIN, C_KX, C_PB, C_RBOX, C_RCODE, C_RE0, C_REPS,
                     C_RSIG, C_SHAPE, C_TAN_TILT, C_THB, N_ADAPTIVE, N_AX_CFG, N_AX_STATE,
                     N_CFG, N_PF_CFG, N_STATE, S_KR, S_TH, S_XM, MracGains,
                     C_PF,
                     attitude_gain, axis_config, position_gain, write_robust)

# Chosen on tuning flights (a 1 m step and a 2 m circle at 0.6 rad/s; not the paper's test
# scenarios), see docs/paper-map.md. Larger gains or wider bounds made the laws drift: the
# position laws do not model the lag of the attitude loop, and k_r grows until the cascade
# goes unstable (the classic failure of MRAC with unmodelled dynamics). The bounds are in
# the units of the law: k_r is added to k1 (position: N/m, attitude: N m per unit quaternion),
# theta_sdot to the damping, theta_1 is a force [N] or a moment [N m].
POSITION_GAINS = MracGains(0.2, (0.2, 0.2), (-0.5, 1.0), (2.0, 4.6))
ATTITUDE_GAINS = MracGains(2.0, (2.0, 2.0), (-0.98, 2.0), (2.0, 0.3))


def set_robust(law: Law, r) -> Law:
    """``law`` (MRAC layout: three axis configurations first) with modification ``r``."""
    cfg = law.cfg.copy()
    for i in range(3):
        write_robust(cfg[N_CFG * i:N_CFG * (i + 1)], r)
    return law._replace(cfg=cfg)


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
def adapt(cfg, p, k, err, sdot, e0, e1):
    """One Euler step of the laws (eq. 37) on p[k:k + 3] = [k_r, theta_sdot, theta_1] with the
    axis' robust modification (robust.py), then (box on) the clip to the box. ``err`` = r - s,
    [e0, e1] the model-following error. Dead-zone: no step while |e| <= e0 (e0 = 0: the raw
    law)."""
    code = int(cfg[C_RCODE])
    h = cfg[C_H]
    sig = e0 * cfg[C_PB] + e1 * cfg[C_PB + 1]
    b0, b1 = cfg[C_THB], cfg[C_THB + 1]
    e2 = e0 * e0 + e1 * e1
    if code == robust.DEADZONE and e2 <= cfg[C_RE0] * cfg[C_RE0]:
        return
    e_norm = math.sqrt(e2)
    eps, sg = cfg[C_REPS], cfg[C_RSIG]
    kr = robust.scalar_step(code, p[k], h * cfg[C_GR] * err * sig, h * cfg[C_GR],
                            cfg[C_KRMIN], cfg[C_KRMAX], eps, sg, e_norm)
    t0 = robust.scalar_step(code, p[k + 1], h * cfg[C_GT] * sdot * sig, h * cfg[C_GT], -b0, b0,
                            eps, sg, e_norm)
    t1 = robust.scalar_step(code, p[k + 2], h * cfg[C_GT + 1] * sig, h * cfg[C_GT + 1], -b1,
                            b1, eps, sg, e_norm)
    if cfg[C_RBOX] != 0.0:
        kr = min(max(kr, cfg[C_KRMIN]), cfg[C_KRMAX])
        t0 = min(max(t0, -b0), b0)
        t1 = min(max(t1, -b1), b1)
    p[k], p[k + 1], p[k + 2] = kr, t0, t1


@njit(cache=True)
def mrac_axis(cfg, st, s, sdot, r, adapt_on):
    """One MRAC update of one axis with the unmodified law (eq. 37, clipped to the box):
    returns u, adapts k_r and theta, advances x_m. :func:`mrac_axis_robust` is the same with
    the axis' robust modification; the ticks pick one per law (:func:`plain`): keeping the
    modifications out of this function keeps the paper's tick at its speed (0.44 us against
    0.78 us with them inside, benchmarks/controller_latency.py)."""
    e0 = s - st[S_XM]
    e1 = sdot - st[S_XM + 1]
    err = r - s
    u = (cfg[C_KX] + st[S_KR]) * err - cfg[C_KX + 1] * sdot + st[S_TH] * sdot + st[S_TH + 1]
    if adapt_on:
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


@njit(cache=True)
def mrac_axis_robust(cfg, st, s, sdot, r, adapt_on):
    """:func:`mrac_axis` with the axis' robust modification (:func:`adapt`)."""
    e0 = s - st[S_XM]
    e1 = sdot - st[S_XM + 1]
    err = r - s
    u = (cfg[C_KX] + st[S_KR]) * err - cfg[C_KX + 1] * sdot + st[S_TH] * sdot + st[S_TH + 1]
    if adapt_on:
        adapt(cfg, st, S_KR, err, sdot, e0, e1)
    ref_model_step(cfg, st[S_XM:S_XM + 2], r)
    return u


@njit(cache=True, inline="always")
def plain(cfg) -> bool:
    """Whether an axis configuration asks for the unmodified law: code none or a dead-zone
    of size 0, with the box (the paper's default)."""
    return (cfg[C_RCODE] == robust.NONE or (cfg[C_RCODE] == robust.DEADZONE
                                            and cfg[C_RE0] == 0.0)) and cfg[C_RBOX] != 0.0


# ----- the laws (contract: control/law.py) --------------------------------------------------
# Position (x, y, z) and attitude (q1, q2, q3) laws share one layout: three axis
# configurations then the nominal parameters in cfg; three axis states then the
# reference-model outputs at the last tick (for the log) in state.


@lru_cache(maxsize=64)
def _level_configs(params, h: float, level: str) -> np.ndarray:
    """The three axis configurations of a level at sample time h (cached: the LQR gains and
    the discretised models are the same for every flight with these parameters and rate)."""
    from .reference import ATTITUDE_MODEL, POSITION_MODEL

    if level == "position":
        k, model, gains = position_gain(params), POSITION_MODEL, POSITION_GAINS
    else:
        k, model, gains = attitude_gain(params), ATTITUDE_MODEL, ATTITUDE_GAINS
    cfg = np.concatenate([axis_config(k[i, 2 * i:2 * i + 2], model, gains, h) for i in range(3)])
    cfg.flags.writeable = False
    return cfg


def level_cfg(params, h: float, level: str) -> np.ndarray:
    """cfg of a paper position or attitude law: three axis configurations, the nominal
    parameters and (position) [0, 0, 0, tan(35 deg), 0] and zeros: no command shaping, the
    paper's tilt, no thrust budget, no prefilter."""
    parts = [_level_configs(params, float(h), level), params.to_array()]
    if level == "position":
        parts.append([0.0, 0.0, 0.0, TAN_MAX_TILT, 0.0])
        parts.append(np.zeros(N_PF_CFG))
    return np.concatenate(parts)


def initial_quaternion(x0) -> np.ndarray:
    """The initial quaternion with q0 >= 0 (the sign the attitude laws measure with)."""
    q = np.asarray(x0, dtype=float)[6:10]
    return q if q[0] >= 0 else -q


def level_state(init, values) -> np.ndarray:
    """Three axis states (reference models at ``values``) + their outputs for the log."""
    return np.concatenate([np.concatenate([init((v, 0.0)) for v in values]),
                           np.asarray(values, dtype=float)])


@njit(cache=True)
def measured_quaternion(x, q):
    """The plant's quaternion into ``q`` with the sign that makes q0 >= 0."""
    sgn = 1.0 if x[6] >= 0.0 else -1.0
    for i in range(4):
        q[i] = sgn * x[6 + i]


@njit(cache=True)
def quaternion_vector_rate(q, x, qdot):
    """q_vec' = 1/2 (q0 w + q_v x w) (eq. 7) into ``qdot`` (3)."""
    wx, wy, wz = x[10], x[11], x[12]
    qdot[0] = 0.5 * (q[0] * wx + q[2] * wz - q[3] * wy)
    qdot[1] = 0.5 * (q[0] * wy + q[3] * wx - q[1] * wz)
    qdot[2] = 0.5 * (q[0] * wz + q[1] * wy - q[2] * wx)


@njit(cache=True)
def log_levels(law, row):
    """log_into of the MRAC-type laws: reference-model outputs, then [k_r, theta] per axis."""
    st = law.state
    for a in range(3):
        row[a] = st[N_AX_STATE + a]
        for c in range(N_ADAPTIVE):
            row[3 + N_ADAPTIVE * a + c] = st[N_STATE * a + S_KR + c]


@njit(cache=True)
def log_reference(law, row):
    """log_into of laws that only carry a reference model: its three outputs."""
    for a in range(3):
        row[a] = law.state[N_AX_STATE + a]


@njit(cache=True)
def position_tick(law, x, ref, out):
    """MRAC on x, y, z (eq. 31-41) driven by the command r = p_d + c_v v_d + c_a a_d + c_j j_d,
    then the conversion block (eq. 44-52) with the cfg's tilt limit: out = [U1, q_d, 0, 0, 0].
    The paper's cfg has no shaping (r = p_d) and its 35 deg; the tuned one shapes r so that the
    reference model's output is the path (tuned.shaping) and allows 60 deg."""
    cfg, st, uv = law.cfg, law.state, law.work
    c_v, c_a, c_j = cfg[C_SHAPE], cfg[C_SHAPE + 1], cfg[C_SHAPE + 2]
    ref = prefilter.reference(law, x, ref)
    adapt_on = hedge_position(cfg, st, x, out)
    for i in range(3):
        si = st[N_STATE * i:N_STATE * (i + 1)]
        st[N_AX_STATE + i] = si[S_XM]
        r = (ref[REF_P + i] + c_v * ref[REF_V + i] + c_a * ref[REF_A + i]
             + c_j * ref[REF_J + i])
        ci = cfg[N_CFG * i:N_CFG * (i + 1)]
        if plain(ci):
            uv[i] = mrac_axis(ci, si, x[i], x[3 + i], r, adapt_on)
        else:
            uv[i] = mrac_axis_robust(ci, si, x[i], x[3 + i], r, adapt_on)
    if position_hedged(cfg):
        remember(st, uv, False)
    out[CMD_U1] = convert_thrust_first(uv, ref[REF_YAW], x[2], cfg[N_AX_CFG:C_SHAPE],
                                       out[CMD_QD:CMD_QD + 4], cfg[C_TAN_TILT], cfg[C_FMAX])
    out[CMD_U1] = thrust_along_body(out[CMD_U1], out[CMD_QD:CMD_QD + 4], x, cfg[C_FMAX])
    out[CMD_WD:CMD_WD + 3] = 0.0


@njit(cache=True)
def attitude_tick(law, x, cmd, out):
    """MRAC on q1, q2, q3 (eq. 31-41 with eq. 27 and 53) toward q_d, body moments
    J G(q)^-1 J^-1 V: out = [U1, U2, U3, U4]."""
    cfg, st, w = law.cfg, law.state, law.work
    q, qdot, v, m = w[0:4], w[4:7], w[7:10], w[10:13]
    measured_quaternion(x, q)
    quaternion_vector_rate(q, x, qdot)
    adapt_on = hedge_attitude(cfg, st, q, cmd)
    for i in range(3):
        si = st[N_STATE * i:N_STATE * (i + 1)]
        st[N_AX_STATE + i] = si[S_XM]
        ci = cfg[N_CFG * i:N_CFG * (i + 1)]
        if plain(ci):
            v[i] = mrac_axis(ci, si, q[1 + i], qdot[i], cmd[CMD_QD + 1 + i], adapt_on)
        else:
            v[i] = mrac_axis_robust(ci, si, q[1 + i], qdot[i], cmd[CMD_QD + 1 + i], adapt_on)
    body_moments(q, v, cfg[N_AX_CFG:], m)
    out[0] = cmd[CMD_U1]
    for c in range(3):  # (not out[1:4] = m: Numba compiles a slice assignment's error message)
        out[1 + c] = m[c]
    if attitude_hedged(cfg):
        remember(st, m, True)


def build_position(params, dt, x0, networks=None) -> Law:
    x0 = np.asarray(x0, dtype=float)
    return set_robust(make_law(POSITION.id, OUT_ATTITUDE, level_cfg(params, dt, "position"),
                               level_state(axis_initial_state, x0[:3]), work_size=3),
                      robust.default("paper", "position"))


def build_attitude(params, dt, x0, networks=None) -> Law:
    return set_robust(make_law(ATTITUDE.id, OUT_MOMENTS, level_cfg(params, dt, "attitude"),
                               level_state(axis_initial_state, initial_quaternion(x0)[1:4]),
                               work_size=13),
                      robust.default("paper", "attitude"))


POSITION = LawSpec(
    "mrac", 1, OUT_ATTITUDE, build_position, position_tick,
    ("ref_x", "ref_y", "ref_z") + axis_names("xyz", ADAPTIVE_NAMES), log_levels,
    "conventional MRAC (eq. 31-41) on x, y, z, LQR k_x, projection box", robust=set_robust)
ATTITUDE = LawSpec(
    "mrac-att", 11, OUT_MOMENTS, build_attitude, attitude_tick,
    ("ref_q1", "ref_q2", "ref_q3") + axis_names(("q1", "q2", "q3"), ADAPTIVE_NAMES), log_levels,
    "conventional MRAC (eq. 31-41, eq. 53) on q1, q2, q3, LQR k_x, projection box",
    robust=set_robust)


# ----- tuned profile (control/tuned.py): shaped reference input, matched gains, tilt limit ---
def build_position_tuned(params, dt, x0, networks=None) -> Law:
    from . import tuned

    x0 = np.asarray(x0, dtype=float)
    cfg = np.concatenate([tuned.level_cfg(params, dt, "position"),
                          hedge_cfg(params, "position", hedging.HEDGING)])
    return set_robust(make_law(POSITION.id, OUT_ATTITUDE, cfg,
                               np.r_[level_state(axis_initial_state, x0[:3]), np.zeros(3),
                                     prefilter.state_block()],
                               work_size=3 + prefilter.N_PF_WORK),
                      robust.default("tuned", "position"))


def build_attitude_tuned(params, dt, x0, networks=None) -> Law:
    from . import tuned

    cfg = np.concatenate([tuned.level_cfg(params, dt, "attitude"),
                          hedge_cfg(params, "attitude", hedging.HEDGING)])
    return set_robust(make_law(ATTITUDE.id, OUT_MOMENTS_PRIORITISED, cfg,
                               np.r_[level_state(axis_initial_state,
                                                 initial_quaternion(x0)[1:4]), np.zeros(4)],
                               work_size=13),
                      robust.default("tuned", "attitude"))


POSITION_TUNED = LawSpec(
    "mrac", 1, OUT_ATTITUDE, build_position_tuned, position_tick, POSITION.log_names,
    log_levels, "MRAC on x, y, z, tuned: shaped command, gains matched to a 6 rad/s model",
    robust=set_robust)
ATTITUDE_TUNED = LawSpec(
    "mrac-att", 11, OUT_MOMENTS_PRIORITISED, build_attitude_tuned, attitude_tick, ATTITUDE.log_names,
    log_levels, "MRAC on q1, q2, q3, tuned: gains matched to a 40 rad/s model",
    robust=set_robust)


# ----- the tuned laws as they were before issue 18 (the shipped tuned networks' teacher) ----
def pre_saturation(law: Law) -> Law:
    """A tuned MRAC law without issue 18's saturation handling: no hedging, no thrust budget,
    no reference prefilter and no attitude-lag lead (position), eq. 18 (attitude). The shipped tuned networks were
    trained on flights of these laws (learning/training.py flies them), so that training keeps
    reproducing them; retraining on the hedged laws is a separate step."""
    from . import tuned

    cfg = law.cfg.copy()
    if law.output == OUT_ATTITUDE:
        cfg[C_SHAPE + 2] = tuned.shaping(cfg[C_H])[2]  # no attitude-lag lead
        cfg[C_FMAX] = 0.0
        cfg[C_PF] = 0.0
        cfg[C_HEDGE] = 0.0
        return law._replace(cfg=cfg)
    cfg[C_ATT_HEDGE] = 0.0
    return law._replace(cfg=cfg, output=OUT_MOMENTS)


POSITION_TUNED_PRE = LawSpec(
    "mrac", 1, OUT_ATTITUDE, lambda *a, **k: pre_saturation(build_position_tuned(*a, **k)),
    position_tick, POSITION.log_names, log_levels,
    "tuned MRAC position law before issue 18 (training teacher)", robust=set_robust)
ATTITUDE_TUNED_PRE = LawSpec(
    "mrac-att", 11, OUT_MOMENTS, lambda *a, **k: pre_saturation(build_attitude_tuned(*a, **k)),
    attitude_tick, ATTITUDE.log_names, log_levels,
    "tuned MRAC attitude law before issue 18 (training teacher)", robust=set_robust)
