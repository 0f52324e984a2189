"""RNN-STR attitude law in flight (RNN-based self-tuning regulator): section III-D, eq. 27, 53.

One trained controller network per quaternion axis i = 0, 1, 2 (q1, q2, q3,
``AXIS_NAMES``), a discrete-time law at the sample time ``H`` = 0.05 s::

    u(k) = clip(net([r(k), y(k), y(k-1), u(k-1)]), -u_lim, u_lim)

r(k) is the desired q_i, y(k) and y(k-1) the measured q_i at this and the previous tick,
u(k-1) the previous (clipped) output. u is the axis moment V [N m] of eq. 27 (the quantity
the LQR/MRAC attitude laws output), held until the next tick; u_lim is the weights'
``u_limit``, ``U_LIM`` = 1.1 N m as trained. The net is a
:class:`~quadmrac.control.networks.FFNN` 4 -> 10 tanh -> 1, passed as the arrays of
``FFNN.arrays()``. :func:`rnnstr_step` (allocation-free form :func:`rnnstr_step_into`) is
called by the law's tick (:data:`ATTITUDE`, the contract of control/law.py) once every
sample time of the networks per axis, with y(k-1) and u(k-1) kept from the previous tick;
the body moments are J G(q)^-1 J^-1 V as for the other attitude laws, and the eq. 53
reference model runs beside it for the model-following log. The output limit is a clip, in
training and flight alike.

The tuned profile (``ATTITUDE_TUNED``, ``ATTITUDE_ONLINE_TUNED``; docs/neural-tuned.md, "Wind
and saturation") flies behind the prioritising allocation with u(k-1) = the moment the rotors
made when it limited (:func:`unwind`), and takes y(k-1) from the gyro (:func:`previous_output`,
exact for eq. 27) instead of the last tick's attitude measurement.

Layout. cfg: three MRAC-layout axis configurations (the reference model at the law's period),
the nominal parameters, [u_lim], [gyro on, (a, b, c) per axis] (``_C_RATE``, zeros but in
the tuned law), per axis the input and target ranges (x_min, x_max, y_min, y_max). icfg: [n_in, n_hidden, n_out]. state: three axis states, the reference-model outputs
at the last tick (3), the memories [y(k-1), u(k-1)] per axis (6), per axis the weights W1, b1,
W2, b2. work: q (4), v (3), moments (3).

`nnmrac-online` flies :data:`ATTITUDE_ONLINE` / :data:`ATTITUDE_ONLINE_TUNED` instead: the same
tick with the controller networks updated in flight (section III-E; the last section below).

How the networks are made (identification data of eq. 27, the NARX plant-model network, the
controller trained through the frozen plant model so that the loop follows eq. 53) is in
:mod:`quadmrac.learning.rnnstr_training`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from ..numba_cache import njit
from .networks import ffnn_forward_one, ffnn_online_update_one, flat_ranges, flat_weights
from . import mrac, robust
from .nnmrac import max_grad_norm2
from .conversion import body_moments
from ..model.params import P_JXX, P_JYY, P_JZZ, QuadrotorParams
from .law import (CMD_LIMITED, CMD_QD, CMD_U1, CMD_UACH, CMD_WIDTH, OUT_MOMENTS, OUT_MOMENTS_PRIORITISED,
                  Law, LawSpec, make_law)

H = 0.05  # sample time [s] (section III-D)
U_LIM = 1.1  # axis moment limit [N m]: 75 % of rated speed in eq. 18 (section III-D)
AXIS_NAMES = ("q1", "q2", "q3")


@njit(cache=True, inline="always")  # views made by the laws' ticks cost no refcount
def rnnstr_step_into(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y, y_prev, u_prev, u_lim,
                     x_work, out_work):
    """Controller step without allocation: ``x_work`` (4,) and ``out_work`` (1,) are scratch.

    u = clip(net([r, y, y_prev, u_prev]), -u_lim, u_lim); a NaN output stays NaN.
    """
    x_work[0] = r
    x_work[1] = y
    x_work[2] = y_prev
    x_work[3] = u_prev
    ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, x_work, out_work)
    u = out_work[0]
    if u > u_lim:
        u = u_lim
    elif u < -u_lim:
        u = -u_lim
    return u


@njit(cache=True, inline="always")  # views made by the laws' ticks cost no refcount
def rnnstr_step(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y, y_prev, u_prev, u_lim):
    """Controller step for the flight loop: u(k) = clip(net([r, y, y_prev, u_prev]), +-u_lim).

    Arguments in the order of ``FFNN.arrays()`` then the signals: r(k) desired q_i, y(k) and
    y(k-1) measured q_i, u(k-1) the previous (clipped) axis moment. Allocates two tiny scratch
    arrays; :func:`rnnstr_step_into` is the allocation-free form.
    """
    return rnnstr_step_into(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y, y_prev, u_prev,
                            u_lim, np.empty(4), np.empty(1))


# ----- the law (contract: control/law.py) --------------------------------------------------
_C_ULIM = mrac.N_AX_CFG + 21  # after the nominal parameters (N_PARAMS = 21)
_C_RATE = _C_ULIM + 1  # [on, (a, b, c) per axis]: y(k-1) from the gyro (rate_coefficients)
_C_NETS = _C_RATE + 10
_S_REF = mrac.N_AX_STATE
_S_MEM = _S_REF + 3
_S_NETS = _S_MEM + 6


@njit(cache=True, inline="always")
def axis_moments(q, u, p, out):
    """The axis moments V = J G(q) J^-1 U of body moments U: the inverse of
    :func:`~quadmrac.control.conversion.body_moments` (G = q0 I + [q_v]x)."""
    jx, jy, jz = p[P_JXX], p[P_JYY], p[P_JZZ]
    w0, w1, w2 = u[0] / jx, u[1] / jy, u[2] / jz
    q0, a, b, c = q[0], q[1], q[2], q[3]
    out[0] = jx * (q0 * w0 + b * w2 - c * w1)
    out[1] = jy * (q0 * w1 + c * w0 - a * w2)
    out[2] = jz * (q0 * w2 + a * w1 - b * w0)
    return out


@njit(cache=True, inline="always")
def unwind(law, q, cmd, v):
    """Anti-windup of the tuned law behind the prioritising allocation: when the last
    allocation could not make the demand, u(k-1) (the networks' input, as eq. 27's plant
    saw it) becomes the axis moment the rotors made (``CMD_UACH`` through
    :func:`axis_moments`), not the one asked for. ``v`` (3,) scratch. No-op otherwise."""
    if (law.output == OUT_MOMENTS_PRIORITISED and cmd.shape[0] >= CMD_WIDTH
            and cmd[CMD_LIMITED] != 0.0):
        axis_moments(q, cmd[CMD_UACH + 1:CMD_UACH + 4], law.cfg[mrac.N_AX_CFG:_C_ULIM], v)
        for i in range(3):
            law.state[_S_MEM + 2 * i + 1] = v[i]


def axis_constants(axis: int, params: QuadrotorParams) -> tuple[float, float]:
    """(J, Ca) of axis 0, 1, 2 (q1, q2, q3): (Jxx, Cap), (Jyy, Caq), (Jzz, Car)."""
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2 (q1, q2, q3), got {axis!r}")
    return ((params.Jxx, params.Cap), (params.Jyy, params.Caq), (params.Jzz, params.Car))[axis]


def plant_discrete(axis: int, params: QuadrotorParams,
                   h: float = H) -> tuple[np.ndarray, np.ndarray]:
    """(Ad (2, 2), Bd (2,)) of eq. 27 for ``axis``, state [q, q'], exact ZOH at h.

    x(k+1) = Ad x(k) + Bd V(k), from ``expm`` of the augmented matrix [[A, B], [0, 0]] h.
    """
    if not h > 0:
        raise ValueError(f"sample time must be > 0, got {h!r}")
    J, ca = axis_constants(axis, params)
    m = np.zeros((3, 3))
    m[0, 1] = 1.0
    m[1, 1] = -ca / J
    m[1, 2] = 0.5 / J
    e = expm(m * h)
    return np.ascontiguousarray(e[:2, :2]), e[:2, 2].copy()


def rate_coefficients(params, h: float) -> np.ndarray:
    """(a, b, c) per axis (3, 3) with y(k-1) = a y(k) + b y'(k) + c u(k-1) exactly for eq. 27
    discretised at h (a ZOH input u(k-1) over the last period): the first row of
    Ad^-1 ([y, y'](k) - Bd u(k-1)). The tuned law's y(k-1) input from the gyro."""
    out = np.empty((3, 3))
    for i in range(3):
        ad, bd = plant_discrete(i, params, h)
        inv = np.linalg.inv(ad)
        out[i] = [inv[0, 0], inv[0, 1], -(inv @ bd)[0]]
    return out


@njit(cache=True, inline="always")
def previous_output(cfg, st, q, qdot, i):
    """The network's y(k-1) input of axis i: the last tick's q_i, or (tuned, ``GYRO_RATE``)
    from this tick's q_i, its rate from the gyro and u(k-1) (:func:`rate_coefficients`)."""
    if cfg[_C_RATE] == 0.0:
        return st[_S_MEM + 2 * i]
    c = _C_RATE + 1 + 3 * i
    return cfg[c] * q[1 + i] + cfg[c + 1] * qdot[i] + cfg[c + 2] * st[_S_MEM + 2 * i + 1]


@njit(cache=True)
def attitude_tick(law, x, cmd, out):
    """out = [U1, U2, U3, U4] from the three axis controller networks."""
    cfg, st, w = law.cfg, law.state, law.work
    n_in, n_h, n_out = law.icfg[0], law.icfg[1], law.icfg[2]
    n_rng = 2 * n_in + 2 * n_out
    n_w = n_h * n_in + n_h + n_out * n_h + n_out
    q, v, m = w[0:4], w[4:7], w[7:10]
    mrac.measured_quaternion(x, q)
    unwind(law, q, cmd, v)
    mrac.quaternion_vector_rate(q, x, m)  # m: scratch until the moments below
    u_lim = cfg[_C_ULIM]
    for i in range(3):
        c = _C_NETS + i * n_rng
        x_min, x_max, y_min, y_max = flat_ranges(cfg, c, n_in, n_out)
        s = _S_NETS + i * n_w
        W1, b1, W2, b2 = flat_weights(st, s, n_in, n_h, n_out)
        y, r = q[1 + i], cmd[CMD_QD + 1 + i]
        mem = st[_S_MEM + 2 * i:_S_MEM + 2 * i + 2]
        v[i] = rnnstr_step(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y,
                           previous_output(cfg, st, q, m, i), mem[1], u_lim)
        mem[0] = y
        mem[1] = v[i]
        si = st[mrac.N_STATE * i:mrac.N_STATE * (i + 1)]
        st[_S_REF + i] = si[mrac.S_XM]
        mrac.ref_model_step(cfg[mrac.N_CFG * i:mrac.N_CFG * (i + 1)], si[mrac.S_XM:mrac.S_XM + 2], r)
    body_moments(q, v, cfg[mrac.N_AX_CFG:_C_ULIM], m)
    out[0] = cmd[CMD_U1]
    for c in range(3):  # (not out[1:4] = m: Numba compiles a slice assignment's error message)
        out[1 + c] = m[c]


def build(params, dt, x0, networks=None, tuned_profile: bool = False) -> Law:
    if networks is None or "attitude_controllers" not in networks:
        raise ValueError("the RNN-STR attitude law needs the trained networks (load_weights)")
    ctrl = networks["attitude_controllers"]
    q = mrac.initial_quaternion(x0)
    mem = np.zeros(6)
    mem[0::2] = q[1:4]  # y(k-1) = the current value, u(k-1) = 0
    if tuned_profile:  # the reference model beside the law is the tuned one (40 rad/s)
        from . import tuned

        level = tuned.level_cfg(params, dt, "attitude")
    else:
        level = mrac.level_cfg(params, dt, "attitude")
    rate = np.zeros(10)
    if tuned_profile and GYRO_RATE:
        rate[0] = 1.0
        rate[1:] = rate_coefficients(params, float(networks["attitude_sample_time"])).ravel()
    cfg = [level, [float(networks["attitude_u_limit"])], rate]
    cfg += [np.concatenate([c.x_min, c.x_max, c.y_min, c.y_max]) for c in ctrl]
    state = [mrac.level_state(mrac.axis_initial_state, q[1:4]), mem]
    state += [np.concatenate([c.W1.ravel(), c.b1, c.W2.ravel(), c.b2]) for c in ctrl]
    n_h, n_in = ctrl[0].W1.shape
    out = OUT_MOMENTS_PRIORITISED if tuned_profile and PRIORITISED else OUT_MOMENTS
    return make_law(ATTITUDE.id, out, np.concatenate(cfg), np.concatenate(state),
                    work_size=10, icfg=(n_in, n_h, ctrl[0].W2.shape[0]))


#: the tuned RNN-STR laws' allocation: the prioritising one (docs/neural-tuned.md, "Wind and
#: saturation"), with u(k-1) = the axis moment the rotors made when it limited (:func:`unwind`).
#: Without that anti-windup the tuned nnmrac-offline saturated a rotor in 98 % of the helical
#: flight (25 cm: the yaw network asking 2-3 N m the allocation gives last); with eq. 18
#: (shipped until 2026-12-20) the 5 m/s wind + moderate turbulence failed 4/5 (online) and 5/5
#: (offline) seeds of the quick bench.
PRIORITISED = True

#: the tuned law's y(k-1) input from the gyro (:func:`previous_output`) instead of the last
#: tick's measured attitude; the paper law keeps the paper's inputs.
GYRO_RATE = True


def period(networks) -> float:
    """The networks' own sample time [s]."""
    return float(networks["attitude_sample_time"])


ATTITUDE = LawSpec("rnnstr-att", 12, OUT_MOMENTS, build, attitude_tick,
                   ("ref_q1", "ref_q2", "ref_q3"), mrac.log_reference,
                   "RNN-STR attitude (section III-D): NARX-trained controller networks, 20 Hz",
                   neural=True, period=period)


def build_tuned(params, dt, x0, networks=None) -> Law:
    return build(params, dt, x0, networks, tuned_profile=True)


# the tuned profile: the same tick; networks trained at the tuned attitude rate (200 Hz) to
# follow the tuned attitude model (40 rad/s, zeta 0.9): learning/training_configs.py, weights/tuned
ATTITUDE_TUNED = LawSpec("rnnstr-att", 12,
                         OUT_MOMENTS_PRIORITISED if PRIORITISED else OUT_MOMENTS,
                         build_tuned, attitude_tick,
                         ATTITUDE.log_names, mrac.log_reference,
                         "RNN-STR attitude, tuned: networks at 200 Hz following a 40 rad/s "
                         "model", neural=True, period=period)


# ----- online learning of the controller networks (section III-E; issue 10, item 6) ------
# Section III-E applies the online rule (eq. 54-55, "when the output error exceeds +-0.0005")
# to the position FFNN and to these networks; `nnmrac-online` flies it in both profiles, with
# one tick and the profile in cfg. The tick of ATTITUDE plus, before each axis' step, one
# normalised back-propagation step on the input that made u(k-1) when the model-following
# error e = y_m(k) - y(k) exceeds ONLINE_THRESHOLD: the output u(k-1) moves by
# ONLINE_LEARNING_RATE of e_u = k1 e. The paper never says how a quaternion error becomes an
# error of the network's output (a moment); k1 is the proportional gain of the profile's own
# attitude law on that same error (the law's axis cfg: paper eq. 69, k1 = 1 N m; tuned
# 2 J wn^2, the matched gain), i.e. the change of u the profile's linear law would make to
# remove e; eq. 27's input gain is positive, so the sign is right. Below the threshold nothing
# changes (a dead zone); no step when u(k-1) was clipped (that error is not the network's).
# Extra cfg after ATTITUDE's: [lr, threshold, k1 (3), leak], then the offline weights (for the log
# of how far the weights moved). Extra state after the networks: the last input of each axis
# (4 x 3), a flag (the first tick has no previous input), the number of steps taken.
#
# Leak inside the dead zone (tuned, ``REST_LEAK`` [1/s]; issue 18's steps): on a tick whose
# error is inside the dead zone the weights relax toward the offline ones,
# w - w0 <- (w - w0) / (1 + h REST_LEAK), so that what the rule learnt from errors past it is
# kept only while such errors recur. Without it a change learnt in a transient stays for
# good once the errors are back under the threshold: the 0.5 m step's transient takes 79
# steps of the q2 network (|w - w0| / |w0| = 1.8e-5), which left an attitude offset at rest
# worth -1.1 mN of x force (an attitude error under 0.0005, never unlearnt), which the
# position teacher integrates away only on the slow tail of its bias adaptation
# (docs/bench.md, "The steps"). Paper: 0 (the rule as printed). The weights dict's
# "attitude_rest_leak" overrides it (as "attitude_learning_rate" the rate).
ONLINE_THRESHOLD = 0.0005
ONLINE_LEARNING_RATE = 0.01  # tuned: 0.1 made the helix (NaN) and the matched survey (28 m) diverge
ONLINE_LOG_NAMES = ("ref_q1", "ref_q2", "ref_q3", "dw_q1", "dw_q2", "dw_q3", "online_steps")
REST_LEAK = 2.0
_N_ON_CFG = 6  # lr, threshold, k1 (3), the leak inside the dead zone [1/s]
_N_ON_STATE = 14  # inputs (12), flag, steps


@njit(cache=True)
def attitude_tick_online(law, x, cmd, out):
    """:func:`attitude_tick` with online learning of the controller networks."""
    cfg, st = law.cfg, law.state
    n_in, n_h, n_out = law.icfg[0], law.icfg[1], law.icfg[2]
    n_rng = 2 * n_in + 2 * n_out
    n_w = n_h * n_in + n_h + n_out * n_h + n_out
    c_on = _C_NETS + 3 * n_rng
    lr, thr = cfg[c_on], cfg[c_on + 1]
    s_on = _S_NETS + 3 * n_w
    # the robust modification (last N_NN of cfg; robust.as_array): a dead-zone replaces the
    # threshold; sigma / e-mod leak every tick towards the offline weights w0, projection
    # bounds |w - w0| (robust.weights_modify), per axis network
    rob = cfg[cfg.shape[0] - robust.N_NN:]
    code = int(rob[0])
    if code == robust.DEADZONE:
        thr = rob[1]
    c_w0 = c_on + _N_ON_CFG
    w_prev = law.work[11:11 + n_w]
    q = law.work[0:4]
    mrac.measured_quaternion(x, q)
    err = law.work[10:11]
    unwind(law, q, cmd, law.work[4:7])  # u(k-1) as made (tuned, prioritising allocation)
    mrac.quaternion_vector_rate(q, x, law.work[7:10])
    # tuned (prioritising allocation): no step either when the allocation limited u(k-1)
    held = (law.output == OUT_MOMENTS_PRIORITISED and cmd.shape[0] >= CMD_WIDTH
            and cmd[CMD_LIMITED] != 0.0)
    if st[s_on + 12] != 0.0:
        for i in range(3):
            e = st[mrac.N_STATE * i + mrac.S_XM] - q[1 + i]  # y_m(k) - y(k)
            wv = st[_S_NETS + i * n_w:_S_NETS + (i + 1) * n_w]
            if code == robust.PROJECTION:
                for iw in range(n_w):  # (an element loop: see attitude_tick)
                    w_prev[iw] = wv[iw]
            # no step when u(k-1) was clipped: its error is not the network's to learn
            if abs(e) > thr and abs(st[_S_MEM + 2 * i + 1]) < cfg[_C_ULIM] and not held:
                c = _C_NETS + i * n_rng
                x_min, x_max, y_min, y_max = flat_ranges(cfg, c, n_in, n_out)
                s = _S_NETS + i * n_w
                W1, b1, W2, b2 = flat_weights(st, s, n_in, n_h, n_out)
                xp = st[s_on + 4 * i:s_on + 4 * i + 4]
                err[0] = cfg[c_on + 2 + i] * e
                g = max_grad_norm2(W1, b1, W2, x_min, x_max, xp)
                if ffnn_online_update_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xp, err,
                                          lr / g, 0.0):
                    st[s_on + 13] += 1.0
            elif abs(e) <= thr and cfg[c_on + 5] > 0.0:  # inside the dead zone: the leak
                k = 1.0 / (1.0 + cfg[mrac.N_CFG * i + mrac.C_H] * cfg[c_on + 5])
                w0 = cfg[c_w0 + i * n_w:c_w0 + (i + 1) * n_w]
                for j in range(n_w):
                    wv[j] = w0[j] + k * (wv[j] - w0[j])
            if code != robust.NONE and code != robust.DEADZONE:
                robust.weights_modify(code, wv, w_prev, cfg[c_w0 + i * n_w:c_w0 + (i + 1) * n_w],
                                      cfg[mrac.N_CFG * i + mrac.C_H], rob[2], abs(e), rob[3],
                                      rob[4])
    for i in range(3):  # the inputs of this tick's steps, for the next tick's update
        mem = st[_S_MEM + 2 * i:_S_MEM + 2 * i + 2]
        st[s_on + 4 * i] = cmd[CMD_QD + 1 + i]
        st[s_on + 4 * i + 1] = q[1 + i]
        st[s_on + 4 * i + 2] = previous_output(cfg, st, q, law.work[7:10], i)
        st[s_on + 4 * i + 3] = mem[1]
    st[s_on + 12] = 1.0
    attitude_tick(law, x, cmd, out)


@njit(cache=True)
def log_online(law, row):
    """Reference-model outputs, then per axis |W - W0| / |W0| over the network's weights and
    biases (W0: the offline weights), then the number of online steps taken so far."""
    mrac.log_reference(law, row)
    cfg, st = law.cfg, law.state
    n_in, n_h, n_out = law.icfg[0], law.icfg[1], law.icfg[2]
    n_w = n_h * n_in + n_h + n_out * n_h + n_out
    c_w0 = _C_NETS + 3 * (2 * n_in + 2 * n_out) + _N_ON_CFG
    for i in range(3):
        d2 = 0.0
        w2 = 0.0
        for j in range(n_w):
            w0 = cfg[c_w0 + i * n_w + j]
            d = st[_S_NETS + i * n_w + j] - w0
            d2 += d * d
            w2 += w0 * w0
        row[3 + i] = np.sqrt(d2 / w2) if w2 > 0.0 else np.sqrt(d2)
    row[6] = st[_S_NETS + 3 * n_w + 13]


def build_online(params, dt, x0, networks=None, tuned_profile: bool = False) -> Law:
    """The online law of a profile: :func:`build` plus [lr, threshold, k1] (k1 read from the
    profile's own attitude axis configurations) and the offline weights."""
    base = build(params, dt, x0, networks, tuned_profile)
    lr = float(networks.get("attitude_learning_rate", ONLINE_LEARNING_RATE))
    k1 = [base.cfg[mrac.N_CFG * i + mrac.C_KX] for i in range(3)]
    n_w = sum(c.W1.size + c.b1.size + c.W2.size + c.b2.size
              for c in networks["attitude_controllers"])
    w0 = base.state[_S_NETS:_S_NETS + n_w]
    leak = float(networks.get("attitude_rest_leak", REST_LEAK)) if tuned_profile else 0.0
    cfg = np.concatenate([base.cfg, [lr, ONLINE_THRESHOLD], k1, [leak], w0, np.zeros(robust.N_NN)])
    state = np.concatenate([base.state, np.zeros(_N_ON_STATE)])
    n_in, n_h, n_out = (int(v) for v in base.icfg[:3])
    n_axis = n_h * n_in + n_h + n_out * n_h + n_out  # one axis' network (w_prev in work)
    law = make_law(ATTITUDE_ONLINE.id, base.output, cfg, state, work_size=11 + n_axis,
                   icfg=base.icfg)
    return set_robust_online(law, robust.default("tuned" if tuned_profile else "paper",
                                                 "attitude"))


def set_robust_online(law: Law, r) -> Law:
    """``law`` (an online attitude law) with the robust modification ``r`` of its networks'
    update (:func:`quadmrac.control.robust.as_array`, the last block of its cfg)."""
    law.cfg[law.cfg.shape[0] - robust.N_NN:] = robust.as_array(r)
    return law


def build_online_tuned(params, dt, x0, networks=None) -> Law:
    return build_online(params, dt, x0, networks, tuned_profile=True)


ATTITUDE_ONLINE = LawSpec(
    "rnnstr-att-online", 13, OUT_MOMENTS, build_online, attitude_tick_online,
    ONLINE_LOG_NAMES, log_online,
    "RNN-STR attitude, controller networks updated online past the 0.0005 dead zone "
    "(section III-E)", neural=True, period=period, robust=set_robust_online)

# the tuned profile: the same tick; the tuned networks, reference model and gain k1
ATTITUDE_ONLINE_TUNED = LawSpec(
    "rnnstr-att-online", 13, OUT_MOMENTS_PRIORITISED if PRIORITISED else OUT_MOMENTS,
    build_online_tuned, attitude_tick_online,
    ONLINE_LOG_NAMES, log_online,
    "RNN-STR attitude, tuned, controller networks updated online past the 0.0005 dead zone",
    neural=True, period=period, robust=set_robust_online)
