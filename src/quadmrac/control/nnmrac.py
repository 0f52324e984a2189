"""FFNN-based MRAC for position (section III-B-2, III-E): a network gives the MRAC parameters.

One feed-forward network (12 inputs, 10 tanh hidden neurons, 9 linear outputs) replaces the
integrators of the conventional MRAC adaptation laws (:mod:`quadmrac.control.mrac`) on x, y, z.

Inputs, per axis i in (x, y, z), in this order (12):
    r_i - s_i            command error [m]            (the regressor of k_r)
    s_i'                 velocity [m/s]                (the regressor of theta_sdot)
    s_i - x_m,i          model-following error [m]     (what the laws integrate)
    r_i'                 desired velocity [m/s]
Outputs, per axis (9): [k_r, theta_sdot, theta_1], the adaptive parameters of eq. 41's
U_adaptive, clipped to the same projection box as the conventional MRAC.

Offline (``nnmrac-offline``): the network is trained on 5000 samples of these inputs and the
parameters the conventional MRAC's laws produced, logged while MRAC flew excitation paths
(:mod:`quadmrac.learning.training`), then frozen.

Online (``nnmrac-online``): the conventional adaptation laws (eq. 37) keep running in flight as
the teacher. Their parameters theta_T start at the network's first output and are integrated
with the laws at every position tick (same projection box). The network's output error is
e_o = theta_T - theta_NN; when max |e_o| > 0.0005 (section III-E) one back-propagation step
(eq. 54-55, corrected) moves the weights toward the teacher, below it nothing changes (a dead
zone). An earlier version took the laws' per-tick step h * law as the error; that step is
mostly below 0.0005, so the threshold blocked nearly every update. The step is normalised
(normalised LMS): the learning rate is divided by the largest squared gradient norm of an
output with respect to the weights, so that ``ONLINE_LEARNING_RATE`` is the fraction of the
way to the target the output moves in one update (0.5: half way). A fixed rate in weight
units overshot the target tenfold for inputs near the edge of the training range.

Tuned profile (``OFFLINE_TUNED``, ``ONLINE_TUNED`` and the ablations ``ZERO_TUNED``,
``TEACHER_TUNED``; law id 5, :func:`position_tick_tuned`; docs/neural-tuned.md): the tuned
MRAC's shaped command, matched gains and tilt limit; the tuned MRAC laws always run as the
teacher, and a 21-input network is residual (teacher's parameters + a bounded learned change).

Robust modifications (:mod:`quadmrac.control.robust`, docs/robust.md), one code per law: the
teacher's laws get it in MRAC form (mrac.adapt, from the axis configurations), the online
weight update in weight form: dead-zone = the 0.0005 threshold above (``nn_e0``), sigma /
e-mod = decay of the weights toward the offline ones, projection = a bound on |w - w0|.
Defaults: paper, the paper's dead-zone alone; tuned, e-modification (robust.DEFAULTS). The law
logs |w - w0| (``w_dev``).
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit
from .networks import (ffnn_forward_one, ffnn_online_update_one, flat_ranges,
                                 flat_weights)
from . import levels, mrac, prefilter, robust
from .conversion import thrust_along_body, convert, convert_thrust_first
from .law import (CMD_LIMITED, CMD_QD, CMD_U1, CMD_WD, CMD_WIDTH, OUT_ATTITUDE, REF_A, REF_J, REF_P, REF_V, REF_YAW, Law, LawSpec,
                  axis_names, make_law)

N_IN, N_OUT, N_HIDDEN = 12, 9, 10
INPUT_NAMES = [f"{ax}_{n}" for ax in "xyz" for n in ("cmd_err", "vel", "mf_err", "vel_des")]
OUTPUT_NAMES = [f"{ax}_{n}" for ax in "xyz" for n in mrac.ADAPTIVE_NAMES]
ONLINE_THRESHOLD = 0.0005
ONLINE_LEARNING_RATE = 0.5


def features(pos_des, vel_des, pos, vel, pos_ref) -> np.ndarray:
    """The network inputs for arrays of samples (n, 3) each -> (n, 12)."""
    parts = [pos_des - pos, vel, pos - pos_ref, vel_des]
    return np.stack(parts, axis=2).reshape(len(pos), N_IN)


S_TEACHER = mrac.N_STATE  # teacher parameters [k_r, theta_sdot, theta_1] after the MRAC state
N_STATE = mrac.N_STATE + 3


def axis_initial_state(x0=(0.0, 0.0)) -> np.ndarray:
    """The MRAC axis state plus the teacher's parameters (NaN: not started yet)."""
    return np.concatenate([mrac.axis_initial_state(x0), np.full(3, np.nan)])


@njit(cache=True)
def nn_position_update(online, cfg, st, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                       lr, x, pd, vd, uv, xin, yout, err):
    """:func:`nn_position_update_robust` with the paper's rule (the 0.0005 dead-zone) and
    the teacher's modification from ``cfg``."""
    rob = np.array([1.0 * robust.DEADZONE, ONLINE_THRESHOLD, 0.0, 1.0, 0.1])
    dummy = np.zeros(1)
    nn_position_update_robust(online, cfg, st, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                              lr, x, pd, vd, uv, xin, yout, err, rob, dummy, dummy, dummy)


@njit(cache=True, inline="always")  # the tick's views cost no refcount
def nn_position_update_robust(online, cfg, st, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                              lr, x, pd, vd, uv, xin, yout, err, rob, w, w0, w_prev):
    """One tick of the network MRAC on x, y, z: writes ``uv``; updates weights if online.

    ``st`` rows: the MRAC axis state (x_m, and the parameters in use, for the log) followed by
    the teacher's parameters (online only). ``rob``: the weight-form robust block
    (robust.as_array), ``w`` the flat weights (W1, b1, W2, b2 are views of it), ``w0`` the
    offline weights, ``w_prev`` scratch.
    """
    e2 = 0.0
    for i in range(3):
        xin[4 * i] = pd[i] - x[i]
        xin[4 * i + 1] = x[3 + i]
        xin[4 * i + 2] = x[i] - st[i, mrac.S_XM]
        xin[4 * i + 3] = vd[i]
    ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, yout)
    for i in range(3):
        c = cfg[i]
        kr = min(max(yout[3 * i], c[mrac.C_KRMIN]), c[mrac.C_KRMAX])
        tsd = min(max(yout[3 * i + 1], -c[mrac.C_THB]), c[mrac.C_THB])
        t1 = min(max(yout[3 * i + 2], -c[mrac.C_THB + 1]), c[mrac.C_THB + 1])
        st[i, mrac.S_KR] = kr
        st[i, mrac.S_TH] = tsd
        st[i, mrac.S_TH + 1] = t1
        s, sdot, r = x[i], x[3 + i], pd[i]
        e0 = s - st[i, mrac.S_XM]
        e1 = sdot - st[i, mrac.S_XM + 1]
        cmd = r - s
        uv[i] = (c[mrac.C_KX] + kr) * cmd - c[mrac.C_KX + 1] * sdot + tsd * sdot + t1
        if online:
            tp = st[i, S_TEACHER:S_TEACHER + 3]
            if np.isnan(tp[0]):  # first tick: the teacher starts where the network is
                tp[0], tp[1], tp[2] = kr, tsd, t1
            mrac.adapt(c, tp, 0, cmd, sdot, e0, e1)
            e2 += e0 * e0 + e1 * e1
            for k in range(3):
                err[3 * i + k] = tp[k] - yout[3 * i + k]
        mrac.ref_model_step(c, st[i, mrac.S_XM:mrac.S_XM + 2], r)
    if online:
        online_step(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, err, lr, rob, w, w0,
                    w_prev, cfg[0, mrac.C_H], np.sqrt(e2), xin, False)


@njit(cache=True, inline="always")
def online_step(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, err, lr, rob, w, w0, w_prev,
                h, e_norm, x_rest, at_rest):
    """The online rule (eq. 54-55, normalised) with the robust modification ``rob`` =
    [code, nn_e0, nn_sigma, nn_bound, eps]: the dead-zone is the update's threshold, the other
    modifications act on the weights after the step (robust.weights_modify). ``at_rest``: the
    network's change is net(x) - net(x_rest) (tuned, ZERO_AT_REST) and the step follows its
    gradient, g(x) - g(x_rest): the update at x with the error, then at x_rest with -error."""
    code = int(rob[0])
    if code == robust.PROJECTION:  # (an element loop, not w_prev[:] = w: Numba compiles a
        for iw in range(w.shape[0]):  # slice assignment's error message into its callers)
            w_prev[iw] = w[iw]
    g = lr / max_grad_norm2(W1, b1, W2, x_min, x_max, xin)
    if ffnn_online_update_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, err, g,
                              robust.threshold(code, rob[1])) and at_rest:
        for j in range(err.shape[0]):
            err[j] = -err[j]
        ffnn_online_update_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, x_rest, err, g, 0.0)
        for j in range(err.shape[0]):
            err[j] = -err[j]
    if code != robust.NONE and code != robust.DEADZONE:
        robust.weights_modify(code, w, w_prev, w0, h, rob[2], e_norm, rob[3], rob[4])


@njit(cache=True, inline="always")  # views made by the laws' ticks cost no refcount
def max_grad_norm2(W1, b1, W2, x_min, x_max, x):
    """max_j |d yn_j / d theta|^2 for the normalised outputs yn of a one-hidden-layer net."""
    n_h, n_in = W1.shape
    xn2 = 1.0
    for i in range(n_in):
        xn = 2.0 * (x[i] - x_min[i]) / (x_max[i] - x_min[i]) - 1.0
        xn2 += xn * xn
    best = 0.0
    hh = np.empty(n_h)
    for k in range(n_h):
        a = b1[k]
        for i in range(n_in):
            a += W1[k, i] * (2.0 * (x[i] - x_min[i]) / (x_max[i] - x_min[i]) - 1.0)
        hh[k] = np.tanh(a)
    for j in range(W2.shape[0]):
        g = 1.0
        for k in range(n_h):
            d = 1.0 - hh[k] * hh[k]
            g += hh[k] * hh[k] + W2[j, k] * W2[j, k] * d * d * xn2
        if g > best:
            best = g
    return best


# ----- the laws (contract: control/law.py) --------------------------------------------------
# cfg:   three MRAC axis configurations, the nominal parameters, [online, lr], the network's
#        input and target ranges (x_min, x_max, y_min, y_max), the robust block
#        (robust.N_NN), the offline weights w0 (n_w)
# icfg:  [n_in, n_hidden, n_out]
# state: three axis states (N_STATE each), the reference-model outputs at the last tick (3),
#        the network's weights W1, b1, W2, b2 (changed in flight by the online rule)
# work:  xin (n_in), yout (n_out), err (n_out), uv (3) [tuned: rr (3)], w_prev (n_w)
_C_ONLINE = levels.N_POS_CFG  # after the nominal parameters, the shaping and the tilt
_S_REF = 3 * N_STATE
_S_NET = _S_REF + 3


@njit(cache=True, inline="always")
def _blocks(law, o, extra):
    """(robust block, flat weights, offline weights, w_prev scratch) of a network law whose
    ranges start at cfg[o] and whose work has ``extra`` floats after xin, yout, err."""
    n_in, n_h, n_out = law.icfg[0], law.icfg[1], law.icfg[2]
    n_w = n_h * n_in + n_h + n_out * n_h + n_out
    r = o + 2 * n_in + 2 * n_out
    wk = n_in + 2 * n_out + extra
    return (law.cfg[r:r + robust.N_NN], law.state[_S_NET:_S_NET + n_w],
            law.cfg[r + robust.N_NN:r + robust.N_NN + n_w], law.work[wk:wk + n_w])


@njit(cache=True)
def position_tick(law, x, ref, out):
    """The network gives the MRAC parameters of x, y, z (online: it follows the adaptation
    laws past the 0.0005 dead zone), then the conversion block: out = [U1, q_d, 0, 0, 0]."""
    cfg, st, w = law.cfg, law.state, law.work
    n_in, n_h, n_out = law.icfg[0], law.icfg[1], law.icfg[2]
    o = _C_ONLINE + 2
    x_min, x_max, y_min, y_max = flat_ranges(cfg, o, n_in, n_out)
    s = _S_NET
    W1, b1, W2, b2 = flat_weights(st, s, n_in, n_h, n_out)
    xin, yout, err = w[0:n_in], w[n_in:n_in + n_out], w[n_in + n_out:n_in + 2 * n_out]
    uv = w[n_in + 2 * n_out:n_in + 2 * n_out + 3]
    axes = st[:3 * N_STATE].reshape((3, N_STATE))
    for i in range(3):
        st[_S_REF + i] = axes[i, mrac.S_XM]
    rob, wf, w0, w_prev = _blocks(law, o, 3)
    nn_position_update_robust(cfg[_C_ONLINE] != 0.0, cfg[:mrac.N_AX_CFG].reshape((3, mrac.N_CFG)),
                              axes, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                              cfg[_C_ONLINE + 1], x, ref[REF_P:REF_P + 3], ref[REF_V:REF_V + 3],
                              uv, xin, yout, err, rob, wf, w0, w_prev)
    out[CMD_U1] = convert(uv, ref[REF_YAW], x[2], cfg[mrac.N_AX_CFG:mrac.C_SHAPE],
                          out[CMD_QD:CMD_QD + 4])
    out[CMD_WD:CMD_WD + 3] = 0.0


@njit(cache=True)
def log_into(law, row):
    """Reference-model outputs, the parameters in use [k_r, theta] per axis, |w - w0|."""
    st = law.state
    for a in range(3):
        row[a] = st[_S_REF + a]
        for c in range(mrac.N_ADAPTIVE):
            row[3 + mrac.N_ADAPTIVE * a + c] = st[N_STATE * a + mrac.S_KR + c]
    rob, wf, w0, w_prev = _blocks(law, _C_ONLINE + 2, 0)
    row[3 + 3 * mrac.N_ADAPTIVE] = robust.deviation(wf, w0)


def _net_law(law_id: int, level_cfg, flag: float, axes_state, networks, extra_work: int,
             profile: str) -> Law:
    """A network law's arrays: cfg = [level cfg, flag, lr, the net's ranges, robust block,
    offline weights], state = [axes' states, the net's weights], work = [xin, yout, err,
    extra, w_prev]; the profile's default robust modification."""
    if networks is None or "position" not in networks:
        raise ValueError("the NN-MRAC position law needs the trained networks (load_weights)")
    net = networks["position"]
    lr = float(networks.get("position_learning_rate", ONLINE_LEARNING_RATE))
    w0 = np.concatenate([net.W1.ravel(), net.b1, net.W2.ravel(), net.b2])
    cfg = np.concatenate([level_cfg, [float(flag), lr], net.x_min, net.x_max, net.y_min, net.y_max,
                          np.zeros(robust.N_NN), w0])
    state = np.concatenate([axes_state, w0])
    n_h, n_in = net.W1.shape
    n_out = net.W2.shape[0]
    law = make_law(law_id, OUT_ATTITUDE, cfg, state,
                   work_size=n_in + 2 * n_out + extra_work + w0.size, icfg=(n_in, n_h, n_out))
    return set_robust(law, robust.default(profile, "position"))


def set_robust(law: Law, r) -> Law:
    """``law`` with modification ``r``: the teacher's laws (axis configurations) and the
    online weight update (the robust block after the ranges)."""
    law = mrac.set_robust(law, r)
    n_in, n_out = int(law.icfg[0]), int(law.icfg[2])
    o = _C_ONLINE + 2 + 2 * n_in + 2 * n_out
    law.cfg[o:o + robust.N_NN] = robust.as_array(r)
    return law


def _build(params, dt, x0, networks, online: bool) -> Law:
    x0 = np.asarray(x0, dtype=float)
    return _net_law(OFFLINE.id, mrac.level_cfg(params, dt, "position"), online,
                    mrac.level_state(axis_initial_state, x0[:3]), networks, 3, "paper")


def build_offline(params, dt, x0, networks=None) -> Law:
    return _build(params, dt, x0, networks, online=False)


def build_online(params, dt, x0, networks=None) -> Law:
    return _build(params, dt, x0, networks, online=True)


_LOG = ("ref_x", "ref_y", "ref_z") + axis_names("xyz", mrac.ADAPTIVE_NAMES) + ("w_dev",)
OFFLINE = LawSpec("nnmrac-offline", 2, OUT_ATTITUDE, build_offline, position_tick, _LOG, log_into,
                  "FFNN-MRAC position (offline-trained, frozen)", neural=True, robust=set_robust)
ONLINE = LawSpec("nnmrac-online", 2, OUT_ATTITUDE, build_online, position_tick, _LOG, log_into,
                 "FFNN-MRAC position updated online (eq. 54-55)", neural=True, robust=set_robust)


# ----- tuned profile (docs/neural-tuned.md) ---------------------------------------------------
# The network gives the tuned MRAC's parameters (mrac.position_tick_tuned: shaped command,
# matched gains, tilt limit). The tuned MRAC adaptation laws always run beside it (the
# teacher, in the law's state after the axis states); modes (cfg): 0 offline (network output
# used), 1 online (network output used, weights follow the teacher past the dead zone), 2
# ablation: parameters 0 (the network is not used), 3 ablation: the teacher's parameters.
# Inputs: the 12 features (with the shaped command r in place of p_d) and, for a network with
# 21 inputs, the teacher's 9 parameters (the integrator states the 12 features cannot see);
# such a network is residual: parameters = teacher's + network output (trained on the change
# the teacher makes over the next TUNED_LEAD_S seconds, learning/training.py), so that outside
# its training range it adds a bounded correction to the tuned MRAC instead of replacing it
# (its inputs are held inside the training range, its change inside the targets' range).
# Online, the output follows the teacher past the dead zone as in the paper profile.
MODE_OFFLINE, MODE_ONLINE, MODE_ZERO, MODE_TEACHER = 0, 1, 2, 3
N_IN_TUNED = 21
_C_TUNED = levels.N_POS_CFG  # after the nominal parameters and [c_v, c_a, c_j, tan_tilt, ...]
# anti-windup (compile-time switches): skip the teacher's adaptation / the network's online
# step on a tick whose last command the allocation limited
# Off: with the RNN-STR attitude on eq. 18 (rnnstr.PRIORITISED) they cost the helical
# start-up and fix nothing measured (docs/paper-map.md, "A known limit")
HOLD_TEACHER = False
HOLD_NETWORK = False
# zero at rest (compile-time switch, issue 18's steps): the residual network's change is
# taken relative to its output at rest, the same teacher parameters with the 12 features
# (errors, velocities) 0, where the teacher makes no change (the training target) but the
# fitted network is a few mN off (theta_1 x: -1.7 mN at hover, -2.1 mN after a 0.5 m step,
# y: +0.6 mN). The teacher integrates such a bias away only on the slow tail of its bias
# adaptation (about 9 s), which the steps' settled window sees (docs/bench.md, "The steps").
# Online, the rule steps along the gradient of that change, g(x) - g(x_rest) (its update at x
# with the error e, then at x_rest with -e): a step along g(x) alone, as the plain rule takes,
# is not the gradient of the change it makes, and the weights drifted without bound in the
# drift test (e-mod: max |w - w0| 176 after 10 min and still rising, against 4.3 with it)
ZERO_AT_REST = True


def features_tuned(r, pos, vel, pos_ref, vel_des, teacher=None) -> np.ndarray:
    """Inputs of the tuned network for arrays (n, 3) each (+ teacher (n, 9)): (n, 12 or 21)."""
    x = features(r, vel_des, pos, vel, pos_ref)
    return x if teacher is None else np.concatenate([x, teacher], axis=1)


@njit(cache=True)
def position_tick_tuned(law, x, ref, out):
    """Tuned NN-MRAC on x, y, z then the conversion with the tuned tilt limit."""
    cfg, st, w = law.cfg, law.state, law.work
    n_in, n_h, n_out = law.icfg[0], law.icfg[1], law.icfg[2]
    mode = int(cfg[_C_TUNED])
    lr = cfg[_C_TUNED + 1]
    o = _C_TUNED + 2
    x_min, x_max, y_min, y_max = flat_ranges(cfg, o, n_in, n_out)
    s = _S_NET
    W1, b1, W2, b2 = flat_weights(st, s, n_in, n_h, n_out)
    xin, yout, err = w[0:n_in], w[n_in:n_in + n_out], w[n_in + n_out:n_in + 2 * n_out]
    uv = w[n_in + 2 * n_out:n_in + 2 * n_out + 3]
    rr = w[n_in + 2 * n_out + 3:n_in + 2 * n_out + 6]
    axes = st[:3 * N_STATE].reshape((3, N_STATE))
    pc = mrac.N_AX_CFG
    c_v, c_a, c_j, tan_tilt = cfg[pc + 21], cfg[pc + 22], cfg[pc + 23], cfg[pc + 24]
    ref = prefilter.reference(law, x, ref)
    for i in range(3):
        st[_S_REF + i] = axes[i, mrac.S_XM]
        rr[i] = (ref[REF_P + i] + c_v * ref[REF_V + i] + c_a * ref[REF_A + i]
                 + c_j * ref[REF_J + i])
    # the teacher: the tuned MRAC laws (their parameters after this tick's update); neither
    # it nor the network learns from a tick whose last command the allocation limited
    held = HOLD_TEACHER and out.shape[0] >= CMD_WIDTH and out[CMD_LIMITED] != 0.0
    held_net = HOLD_NETWORK and out.shape[0] >= CMD_WIDTH and out[CMD_LIMITED] != 0.0
    e2 = 0.0
    for i in range(3):
        c = cfg[mrac.N_CFG * i:mrac.N_CFG * (i + 1)]
        s_, sdot = x[i], x[3 + i]
        e0, e1 = s_ - axes[i, mrac.S_XM], sdot - axes[i, mrac.S_XM + 1]
        if not held:
            mrac.adapt(c, axes[i], S_TEACHER, rr[i] - s_, sdot, e0, e1)
        e2 += e0 * e0 + e1 * e1
    residual = n_in > 12 and (mode == MODE_OFFLINE or mode == MODE_ONLINE)
    if n_in > 12:
        for i in range(3):
            for k in range(3):
                j = 12 + 3 * i + k
                xin[j] = axes[i, S_TEACHER + k]
                if residual:  # held inside the training range
                    xin[j] = min(max(xin[j], x_min[j]), x_max[j])
    if residual and ZERO_AT_REST:  # the network at rest, into err (rewritten below)
        for j in range(12):
            xin[j] = min(max(0.0, x_min[j]), x_max[j])
        ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, err)
        if mode == MODE_ONLINE:  # kept for the online step at rest (work after uv, rr)
            for j in range(n_in):
                w[n_in + 2 * n_out + 6 + j] = xin[j]
    for i in range(3):
        xin[4 * i] = rr[i] - x[i]
        xin[4 * i + 1] = x[3 + i]
        xin[4 * i + 2] = x[i] - axes[i, mrac.S_XM]
        xin[4 * i + 3] = ref[REF_V + i]
    if mode == MODE_ZERO:
        for j in range(n_out):
            yout[j] = 0.0
    elif mode == MODE_TEACHER:
        for i in range(3):
            for k in range(3):
                yout[3 * i + k] = axes[i, S_TEACHER + k]
    elif residual:  # inputs held inside the training range
        for j in range(12):
            xin[j] = min(max(xin[j], x_min[j]), x_max[j])
        ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, yout)
        for i in range(3):  # the teacher's parameters + the network's change (within its
            for k in range(3):  # range; less its change at rest: ZERO_AT_REST)
                j = 3 * i + k
                if ZERO_AT_REST:
                    yout[j] -= err[j]
                yout[j] = min(max(yout[j], y_min[j]), y_max[j]) + axes[i, S_TEACHER + k]
    else:
        ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, yout)
    for i in range(3):
        c = cfg[mrac.N_CFG * i:mrac.N_CFG * (i + 1)]
        kr = min(max(yout[3 * i], c[mrac.C_KRMIN]), c[mrac.C_KRMAX])
        tsd = min(max(yout[3 * i + 1], -c[mrac.C_THB]), c[mrac.C_THB])
        t1 = min(max(yout[3 * i + 2], -c[mrac.C_THB + 1]), c[mrac.C_THB + 1])
        axes[i, mrac.S_KR] = kr
        axes[i, mrac.S_TH] = tsd
        axes[i, mrac.S_TH + 1] = t1
        uv[i] = (c[mrac.C_KX] + kr) * (rr[i] - x[i]) - c[mrac.C_KX + 1] * x[3 + i] + tsd * x[3 + i] + t1
        for k in range(3):
            err[3 * i + k] = axes[i, S_TEACHER + k] - yout[3 * i + k]
        mrac.ref_model_step(c, axes[i, mrac.S_XM:mrac.S_XM + 2], rr[i])
    if mode == MODE_ONLINE and not held_net:
        rob, wf, w0, w_prev = _blocks(law, o, 6 + n_in)
        online_step(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, err, lr, rob, wf, w0,
                    w_prev, cfg[mrac.C_H], np.sqrt(e2),
                    w[n_in + 2 * n_out + 6:n_in + 2 * n_out + 6 + n_in], ZERO_AT_REST)
    out[CMD_U1] = convert_thrust_first(uv, ref[REF_YAW], x[2],
                                       cfg[mrac.N_AX_CFG:mrac.N_AX_CFG + 21],
                                       out[CMD_QD:CMD_QD + 4], tan_tilt, cfg[mrac.C_FMAX])
    out[CMD_U1] = thrust_along_body(out[CMD_U1], out[CMD_QD:CMD_QD + 4], x, cfg[mrac.C_FMAX])
    out[CMD_WD:CMD_WD + 3] = 0.0


def _build_tuned(params, dt, x0, networks, mode: int) -> Law:
    from . import tuned

    x0 = np.asarray(x0, dtype=float)
    axes = np.concatenate([np.concatenate([mrac.axis_initial_state((v, 0.0)), np.zeros(3)])
                           for v in x0[:3]])  # the teacher starts at the nominal values, 0
    n_in = 0 if networks is None or "position" not in networks else networks["position"].W1.shape[1]
    law = _net_law(OFFLINE_TUNED.id, tuned.level_cfg(params, dt, "position"), mode,
                   np.concatenate([axes, x0[:3]]), networks, 6 + n_in, "tuned")  # uv, rr, x_rest
    # the prefilter's state and work after everything else (control/prefilter.py)
    return law._replace(state=np.r_[law.state, prefilter.state_block()],
                        work=np.zeros(law.work.size + prefilter.N_PF_WORK))


def build_offline_tuned(params, dt, x0, networks=None) -> Law:
    return _build_tuned(params, dt, x0, networks, MODE_OFFLINE)


def build_online_tuned(params, dt, x0, networks=None) -> Law:
    return _build_tuned(params, dt, x0, networks, MODE_ONLINE)


def build_zero_tuned(params, dt, x0, networks=None) -> Law:
    return _build_tuned(params, dt, x0, networks, MODE_ZERO)


def build_teacher_tuned(params, dt, x0, networks=None) -> Law:
    return _build_tuned(params, dt, x0, networks, MODE_TEACHER)


OFFLINE_TUNED = LawSpec("nnmrac-offline", 5, OUT_ATTITUDE, build_offline_tuned,
                        position_tick_tuned, _LOG, log_into,
                        "FFNN-MRAC position, tuned (offline-trained, frozen)", neural=True,
                        robust=set_robust)
ONLINE_TUNED = LawSpec("nnmrac-online", 5, OUT_ATTITUDE, build_online_tuned, position_tick_tuned,
                       _LOG, log_into, "FFNN-MRAC position, tuned, updated online", neural=True,
                        robust=set_robust)
ZERO_TUNED = LawSpec("nnmrac-zero", 5, OUT_ATTITUDE, build_zero_tuned, position_tick_tuned,
                     _LOG, log_into, "ablation: tuned NN-MRAC with parameters 0", neural=True,
                        robust=set_robust)
TEACHER_TUNED = LawSpec("nnmrac-teacher", 5, OUT_ATTITUDE, build_teacher_tuned,
                        position_tick_tuned, _LOG, log_into,
                        "ablation: tuned NN-MRAC with the teacher's parameters", neural=True,
                        robust=set_robust)
