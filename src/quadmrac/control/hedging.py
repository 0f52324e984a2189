"""Saturation handling of the tuned MRAC-family laws (issue 18): pseudo-control hedging of
the reference models (Johnson and Calise; docs/paper-map.md, "A known limit"). Jumps of the
path are the reference prefilter's (control/prefilter.py): the laws act on all of the error.

**Hedging.** The MRAC position law's cfg ends with [flag, k_h x 3] at ``C_HEDGE``, the
attitude law's at ``C_ATT_HEDGE`` (after the nominal parameters); k_h = beta / wn^2 per axis
(:func:`hedge_cfg`). The reference model is moved back by what the limits removed from the last
command: x_m'' gets -beta (nu_demanded - nu_achieved), i.e. its command r becomes
r - k_h (nu_d - nu_a) (:func:`hedge_model`). What was achieved is the allocation's achieved U,
handed back by the loop in the command vector (``CMD_UACH``, control/law.py); the last demand
sits in the law's state at ``S_HEDGE`` (position: [Ux, Uy, Uz]; attitude: [U2, U3, U4], then 1
once set). A caller with a command vector shorter than ``CMD_WIDTH`` hands nothing back: no
hedge.
"""

from __future__ import annotations


import numpy as np

from ..numba_cache import njit
from ..model.params import P_G, P_JXX, P_M
from ..model.plant import ground_effect_factor
from . import tuned
from .law import CMD_LIMITED, CMD_QD, CMD_U1, CMD_UACH, CMD_WIDTH
from .levels import C_ATT_HEDGE, C_BD, C_HEDGE, C_SHAPE, N_AX_CFG, N_CFG, N_STATE
from .levels import S_HEDGE, S_XM

#: the tuned MRAC laws hedge their reference models; False builds them without (for
#: measurements: read when a law is built)
HEDGING = True
HEDGE_POSITION_MODE = 1  # 1: the force along the commanded q_d; 2: along the measured attitude
HEDGE_TOL = 1e-6  # [N]: a conversion that changed the force demand by more is limited
FREEZE = False  # hedged laws also skip adaptation on a limited tick (compile-time switch)


def hedge_cfg(params, level: str, on: bool) -> np.ndarray:
    """[flag, k_h x 3] of a level: k_h = beta / wn^2 of the profile's reference models
    (position beta = 1/m, attitude 1/(2 J)); off: zeros."""
    if not on:
        return np.zeros(4)
    if level == "position":
        flag = float(HEDGE_POSITION_MODE)
        wn = tuned.POSITION_MODEL.wn
        beta = [1.0 / params.m] * 3
    else:
        wn = tuned.ATTITUDE_MODEL.wn
        beta = [0.5 / j for j in (params.Jxx, params.Jyy, params.Jzz)]
        flag = 1.0
    return np.array([flag, *(b / wn ** 2 for b in beta)])


@njit(cache=True)
def hedge_model(cfg, st, i, k_h, d):
    """Move axis i's reference model back by k_h d through its input matrix (the last tick's
    step with r - k_h d in place of r: the model is linear in r)."""
    ci = N_CFG * i
    xm = N_STATE * i + S_XM
    st[xm] -= cfg[ci + C_BD] * k_h * d
    st[xm + 1] -= cfg[ci + C_BD + 1] * k_h * d


@njit(cache=True)
def position_hedged(cfg):
    """Whether a position law's cfg asks for hedging."""
    return cfg.shape[0] > C_HEDGE + 3 and cfg[C_HEDGE] != 0.0


@njit(cache=True)
def hedge_position(cfg, st, x, out):
    """At the start of a position tick: move the three reference models back by what the last
    command lost (the force the achieved U1 makes along the commanded q_d, or with mode 2 along
    the measured attitude, minus the weight, against the last demand). Returns whether the
    adaptation runs this tick (False only with FREEZE, on a limited tick)."""
    if not (position_hedged(cfg) and out.shape[0] >= CMD_WIDTH and out[CMD_U1] > 0.0):
        return True
    # the attitude loop's lag is the adaptation's to see, not the hedge's
    p = cfg[N_AX_CFG:C_SHAPE]
    f = out[CMD_UACH] * ground_effect_factor(x[2], p)
    if cfg[C_HEDGE] == 2.0:  # along the measured attitude: the inner loop hedged too
        q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    else:
        q0, q1, q2, q3 = out[CMD_QD], out[CMD_QD + 1], out[CMD_QD + 2], out[CMD_QD + 3]
    n0 = 2.0 * (q1 * q3 + q0 * q2)
    n1 = 2.0 * (q2 * q3 - q0 * q1)
    n2 = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    d0 = st[S_HEDGE] - f * n0
    d1 = st[S_HEDGE + 1] - f * n1
    d2 = st[S_HEDGE + 2] - (f * n2 - p[P_M] * p[P_G])
    hedge_model(cfg, st, 0, cfg[C_HEDGE + 1], d0)
    hedge_model(cfg, st, 1, cfg[C_HEDGE + 2], d1)
    hedge_model(cfg, st, 2, cfg[C_HEDGE + 3], d2)
    return not FREEZE or (out[CMD_LIMITED] == 0.0
                          and d0 * d0 + d1 * d1 + d2 * d2 <= HEDGE_TOL ** 2)


@njit(cache=True)
def attitude_hedged(cfg):
    """Whether an attitude law's cfg asks for hedging."""
    return cfg.shape[0] > C_ATT_HEDGE + 3 and cfg[C_ATT_HEDGE] != 0.0


@njit(cache=True)
def hedge_attitude(cfg, st, q, cmd):
    """At the start of an attitude tick (``q``: the measured quaternion, q0 >= 0): move the
    three reference models back by the pseudo-control the limits removed,
    V = J G(q) J^-1 (U_demanded - U_achieved). Returns whether the adaptation runs."""
    if not (attitude_hedged(cfg) and cmd.shape[0] >= CMD_WIDTH and st[S_HEDGE + 3] != 0.0):
        return True
    p = cfg[N_AX_CFG:]
    w0 = (st[S_HEDGE] - cmd[CMD_UACH + 1]) / p[P_JXX]
    w1 = (st[S_HEDGE + 1] - cmd[CMD_UACH + 2]) / p[P_JXX + 1]
    w2 = (st[S_HEDGE + 2] - cmd[CMD_UACH + 3]) / p[P_JXX + 2]
    a, b, c = q[1], q[2], q[3]
    hedge_model(cfg, st, 0, cfg[C_ATT_HEDGE + 1], p[P_JXX] * (q[0] * w0 + b * w2 - c * w1))
    hedge_model(cfg, st, 1, cfg[C_ATT_HEDGE + 2], p[P_JXX + 1] * (q[0] * w1 + c * w0 - a * w2))
    hedge_model(cfg, st, 2, cfg[C_ATT_HEDGE + 3], p[P_JXX + 2] * (q[0] * w2 + a * w1 - b * w0))
    return not FREEZE or cmd[CMD_LIMITED] == 0.0


@njit(cache=True)
def remember(st, demand, flag):
    """Keep the tick's demand (3) for the next tick's hedge; ``flag``: also mark it set."""
    for i in range(3):
        st[S_HEDGE + i] = demand[i]
    if flag:
        st[S_HEDGE + 3] = 1.0
