"""Controller stacks: the cascade position law -> conversion block -> attitude law.

A stack is named by the user (``lqr``, ``mrac``, ...) and made of a position law and an
attitude law, each a compiled kernel working on plain arrays:

    position law (x, y, z)   -> virtual inputs [Ux, Uy, Uz]            (eq. 23)
    conversion (eq. 44-52)   -> U1, q_d
    attitude law (q1, q2, q3)-> virtual moments V                      (eq. 27)
    body_moments             -> [U2, U3, U4] = J G(q)^-1 J^-1 V

Every stack runs both reference models (eq. 38 on x, y, z with the desired position as
command; eq. 53 on q1, q2, q3 with q_d as command) so that model-following errors are
measured the same way for all of them; the MRAC-type laws also adapt against them.

LQR (eq. 56-69) tracks the desired trajectory itself: u = k1 (s_d - s) + k2 (s_d' - s'), with
s_d' from the trajectory for position and 0 for attitude (derivative on the measurement, no
kick when q_d jumps at a position update).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from ..model.params import QuadrotorParams
from . import lqr, mrac, nnmrac
from .conversion import body_moments, convert
from .reference import ATTITUDE_MODEL, POSITION_MODEL
from .rnnstr import rnnstr_step

LAW_LQR, LAW_MRAC, LAW_NN, LAW_RNNSTR = 0, 1, 2, 3


@dataclass(frozen=True)
class StackInfo:
    name: str
    position_law: int
    attitude_law: int
    description: str
    online: bool = False

    @property
    def neural(self) -> bool:
        return self.position_law == LAW_NN or self.attitude_law == LAW_RNNSTR


STACKS = {
    "lqr": StackInfo("lqr", LAW_LQR, LAW_LQR,
                     "LQR position and attitude laws (eq. 56-69), Q = I, R = 1"),
    "mrac": StackInfo("mrac", LAW_MRAC, LAW_MRAC,
                      "conventional MRAC (eq. 31-41) on x, y, z and q1, q2, q3, LQR k_x"),
    "nnmrac-offline": StackInfo("nnmrac-offline", LAW_NN, LAW_RNNSTR,
                                "FFNN-MRAC position (offline-trained, frozen) + RNN-STR attitude"),
    "nnmrac-online": StackInfo("nnmrac-online", LAW_NN, LAW_RNNSTR,
                               "FFNN-MRAC position updated online (eq. 54-55) + RNN-STR attitude",
                               online=True),
    # ablations (not in the paper's matrix): which half of a neural stack makes the difference
    "nnmrac-online+mrac-att": StackInfo("nnmrac-online+mrac-att", LAW_NN, LAW_MRAC,
                                        "ablation: online FFNN-MRAC position + MRAC attitude",
                                        online=True),
    "mrac+rnnstr-att": StackInfo("mrac+rnnstr-att", LAW_MRAC, LAW_RNNSTR,
                                 "ablation: MRAC position + RNN-STR attitude"),
}


class UnknownControllerError(ValueError):
    pass


def stack_info(name: str) -> StackInfo:
    if name not in STACKS:
        raise UnknownControllerError(
            f"unknown controller '{name}': allowed are {', '.join(STACKS)}")
    return STACKS[name]


def adaptive_names(name: str) -> list[str]:
    info = stack_info(name)
    names = []
    if info.position_law in (LAW_MRAC, LAW_NN):
        names += [f"{ax}_{n}" for ax in "xyz" for n in mrac.ADAPTIVE_NAMES]
    if info.attitude_law == LAW_MRAC:
        names += [f"{ax}_{n}" for ax in ("q1", "q2", "q3") for n in mrac.ADAPTIVE_NAMES]
    return names


def _dummy_nets(lead=()) -> tuple:
    one = tuple(np.zeros(lead + s) for s in ((1,), (1,), (1,), (1,), (1, 1), (1,), (1, 1), (1,)))
    return one[4], one[5], one[6], one[7], one[0], one[1], one[2], one[3]


@lru_cache(maxsize=64)
def _configs(params: QuadrotorParams, pos_h: float, att_h: float):
    """The laws' configuration arrays (LQR gains, Lyapunov P, discretised reference models):
    the same for every flight with these parameters and rates, so computed once (a campaign
    of 1000 vehicles otherwise spends most of its preparation in SciPy's Riccati solver)."""
    kp = lqr.position_gain(params)
    ka = lqr.attitude_gain(params)
    pos_cfg = np.stack([mrac.axis_config(kp[i, 2 * i:2 * i + 2], POSITION_MODEL,
                                         mrac.POSITION_GAINS, pos_h) for i in range(3)])
    att_cfg = np.stack([mrac.axis_config(ka[i, 2 * i:2 * i + 2], ATTITUDE_MODEL,
                                         mrac.ATTITUDE_GAINS, att_h) for i in range(3)])
    pos_cfg.flags.writeable = False
    att_cfg.flags.writeable = False
    return pos_cfg, att_cfg


def build(name: str, params: QuadrotorParams, pos_h: float, att_h: float,
          x0: np.ndarray, nets: dict | None = None) -> dict:
    """The arrays a stack's kernels read and update (configuration, initial state, networks).

    Network arrays are copies: the online rule changes them in place during a flight.
    """
    info = stack_info(name)
    pos_cfg, att_cfg = (a.copy() for a in _configs(params, pos_h, att_h))
    q = x0[6:10] if x0[6] >= 0 else -x0[6:10]
    init = nnmrac.axis_initial_state if info.position_law == LAW_NN else mrac.axis_initial_state
    pos_st = np.stack([init((x0[i], 0.0)) for i in range(3)])
    att_st = np.stack([mrac.axis_initial_state((q[1 + i], 0.0))
                       for i in range(3)])
    out = {"p_nom": params.to_array(), "pos_cfg": pos_cfg, "pos_st": pos_st,
           "att_cfg": att_cfg, "att_st": att_st, "pos_net": _dummy_nets(), "lr": 0.0,
           "att_nets": _dummy_nets((3,)), "att_mem": np.zeros((3, 2)), "u_lim": 0.0}
    if info.position_law == LAW_NN:
        out["pos_net"] = tuple(a.copy() for a in nets["position"].arrays())
        out["lr"] = float(nets.get("position_learning_rate", nnmrac.ONLINE_LEARNING_RATE))
    if info.attitude_law == LAW_RNNSTR:
        ctrl = nets["attitude_controllers"]
        out["att_nets"] = tuple(np.stack([c.arrays()[k] for c in ctrl]) for k in range(8))
        out["u_lim"] = float(nets["attitude_u_limit"])
        for i in range(3):  # y(k-1) = current value, u(k-1) = 0
            out["att_mem"][i, 0] = q[1 + i]
    return out


@njit(cache=True)
def position_update(law, p_nom, cfg, st, x, pd, vd, yaw_d, uv, q_d):
    """Position law at one tick: writes the virtual inputs ``uv`` and ``q_d``; returns U1."""
    for i in range(3):
        s, sdot = x[i], x[3 + i]
        if law == LAW_MRAC:
            uv[i] = mrac.mrac_axis(cfg[i], st[i], s, sdot, pd[i], True)
        else:
            uv[i] = cfg[i, mrac.C_KX] * (pd[i] - s) + cfg[i, mrac.C_KX + 1] * (vd[i] - sdot)
            mrac.ref_model_step(cfg[i], st[i, mrac.S_XM:mrac.S_XM + 2], pd[i])
    return convert(uv, yaw_d, x[2], p_nom, q_d)


@njit(cache=True)
def attitude_update(law, p_nom, cfg, st, x, q_d, v, u_out):
    """Attitude law at one tick: writes [U2, U3, U4] into u_out[1:4]."""
    q = _measured_quaternion(x)
    wx, wy, wz = x[10], x[11], x[12]
    # q_vec' = 1/2 (q0 w + q_v x w)  (eq. 7)
    qd1 = 0.5 * (q[0] * wx + q[2] * wz - q[3] * wy)
    qd2 = 0.5 * (q[0] * wy + q[3] * wx - q[1] * wz)
    qd3 = 0.5 * (q[0] * wz + q[1] * wy - q[2] * wx)
    qdot = (qd1, qd2, qd3)
    for i in range(3):
        s, sdot, r = q[1 + i], qdot[i], q_d[1 + i]
        if law == LAW_MRAC:
            v[i] = mrac.mrac_axis(cfg[i], st[i], s, sdot, r, True)
        else:
            v[i] = cfg[i, mrac.C_KX] * (r - s) - cfg[i, mrac.C_KX + 1] * sdot
            mrac.ref_model_step(cfg[i], st[i, mrac.S_XM:mrac.S_XM + 2], r)
    _apply_moments(q, v, p_nom, u_out)


@njit(cache=True)
def _measured_quaternion(x):
    """The plant's quaternion with the sign that makes q0 >= 0 (q and -q are one attitude)."""
    sgn = 1.0 if x[6] >= 0.0 else -1.0
    q = np.empty(4)
    for i in range(4):
        q[i] = sgn * x[6 + i]
    return q


@njit(cache=True)
def _apply_moments(q, v, p_nom, u_out):
    """[U2, U3, U4] = J G(q)^-1 J^-1 V into u_out[1:4]."""
    m = np.empty(3)
    body_moments(q, v, p_nom, m)
    u_out[1] = m[0]
    u_out[2] = m[1]
    u_out[3] = m[2]


@njit(cache=True)
def rnnstr_attitude_update(p_nom, cfg, st, mem, W1, b1, W2, b2, x_min, x_max, y_min, y_max, u_lim,
                           x, q_d, v, u_out):
    """RNN-STR attitude law at one tick (its networks' sample time): writes u_out[1:4]."""
    q = _measured_quaternion(x)
    for i in range(3):
        y, r = q[1 + i], q_d[1 + i]
        v[i] = rnnstr_step(W1[i], b1[i], W2[i], b2[i], x_min[i], x_max[i], y_min[i], y_max[i],
                           r, y, mem[i, 0], mem[i, 1], u_lim)
        mem[i, 0] = y
        mem[i, 1] = v[i]
        mrac.ref_model_step(cfg[i], st[i, mrac.S_XM:mrac.S_XM + 2], r)
    _apply_moments(q, v, p_nom, u_out)


@njit(cache=True)
def position_tick(law, online, p_nom, cfg, st, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                  lr, x, pd, vd, yaw_d, uv, q_d, xin, yout, err):
    """The position law of any stack at one tick, then the conversion block: returns U1 and
    writes ``q_d``. The network arrays and work vectors are only read by the LAW_NN law."""
    if law == LAW_NN:
        nnmrac.nn_position_update(online, cfg, st, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                                  lr, x, pd, vd, uv, xin, yout, err)
        return convert(uv, yaw_d, x[2], p_nom, q_d)
    return position_update(law, p_nom, cfg, st, x, pd, vd, yaw_d, uv, q_d)


@njit(cache=True)
def attitude_tick(law, p_nom, cfg, st, mem, W1, b1, W2, b2, x_min, x_max, y_min, y_max, u_lim,
                  x, q_d, v, u_out):
    """The attitude law of any stack at one tick: writes [U2, U3, U4] into u_out[1:4]."""
    if law == LAW_RNNSTR:
        rnnstr_attitude_update(p_nom, cfg, st, mem, W1, b1, W2, b2, x_min, x_max, y_min, y_max,
                               u_lim, x, q_d, v, u_out)
    else:
        attitude_update(law, p_nom, cfg, st, x, q_d, v, u_out)
