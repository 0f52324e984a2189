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
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..learning.networks import ffnn_forward_one, ffnn_online_update_one
from . import mrac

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
    """One tick of the network MRAC on x, y, z: writes ``uv``; updates weights if online.

    ``st`` rows: the MRAC axis state (x_m, and the parameters in use, for the log) followed by
    the teacher's parameters (online only).
    """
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
            h = c[mrac.C_H]
            sig = e0 * c[mrac.C_PB] + e1 * c[mrac.C_PB + 1]
            tp[0] = min(max(tp[0] - h * c[mrac.C_GR] * cmd * sig, c[mrac.C_KRMIN]), c[mrac.C_KRMAX])
            tp[1] = min(max(tp[1] - h * c[mrac.C_GT] * sdot * sig, -c[mrac.C_THB]), c[mrac.C_THB])
            tp[2] = min(max(tp[2] - h * c[mrac.C_GT + 1] * sig, -c[mrac.C_THB + 1]),
                        c[mrac.C_THB + 1])
            for k in range(3):
                err[3 * i + k] = tp[k] - yout[3 * i + k]
        mrac.ref_model_step(c, st[i, mrac.S_XM:mrac.S_XM + 2], r)
    if online:
        ffnn_online_update_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, xin, err,
                               lr / _max_grad_norm2(W1, b1, W2, x_min, x_max, xin),
                               ONLINE_THRESHOLD)


@njit(cache=True)
def _max_grad_norm2(W1, b1, W2, x_min, x_max, x):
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
