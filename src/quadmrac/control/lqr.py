"""LQR position and attitude laws (eq. 56-69); their gains are designed in
:mod:`quadmrac.control.levels` (shared with the MRAC laws, which start from them):

each axis is the double integrator of the error z = [e, e_dot] with input gain b (eq. 63, 68:
drag left out of A, as in the paper): z_dot = [[0, 1], [0, 0]] z + [0, b] u. With Q = I and
R = 1 (eq. 64) SciPy's continuous Riccati solver gives k = R^-1 B^T P; the paper prints its
magnitude, [1, 1.3914] (position, b = -1/m), [1, 1.0097] (roll and pitch, b = -1/(2 Jxx)) and
[1, 1.0174] (yaw, b = -1/(2 Jzz)). Since e = desired - actual and b < 0, the law
u = -k z equals u = |k1| e + |k2| e_dot: a force (position) or moment (attitude) that pushes
the state toward the desired one.
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit
from ..model.params import P_CDX, P_M
from . import levels, mrac, prefilter
from .conversion import thrust_along_body, body_moments, convert_thrust_first
from .law import (CMD_QD, CMD_U1, CMD_WD, OUT_ATTITUDE, OUT_MOMENTS, OUT_MOMENTS_PRIORITISED, REF_A, REF_J, REF_P, REF_V, REF_YAW,
                  Law, LawSpec, make_law)


# ----- the laws (contract: control/law.py; layout of control/mrac.py's levels) ---------------
# LQR tracks the desired trajectory itself; it also runs the reference models (eq. 38 / 53)
# so that model-following errors are measured the same way for every stack.


_C_FF = levels.N_POS_CFG  # 1: feedforward m a_d + Cd v_d (tuned), 0: none (the paper's LQR)


@njit(cache=True)
def position_tick(law, x, ref, out):
    """u = ff (m a_d + Cd v_d) + k1 (p_d - p) + k2 (v_d - v) per axis, then the conversion
    block with the cfg's tilt limit; the reference model runs on the (shaped, for the tuned
    cfg) command for the log. The tuned cfg acts on the prefiltered reference
    (control/prefilter.py), whose a_d carries the attitude-lag lead (tuned.lead). The
    paper's cfg: ff = 0, no shaping, 35 deg, no prefilter."""
    cfg, st, uv = law.cfg, law.state, law.work
    p = cfg[mrac.N_AX_CFG:mrac.C_SHAPE]
    s = mrac.C_SHAPE
    c_v, c_a, c_j, ff = cfg[s], cfg[s + 1], cfg[s + 2], cfg[_C_FF]
    ref = prefilter.reference(law, x, ref)
    for i in range(3):
        c = cfg[mrac.N_CFG * i:mrac.N_CFG * (i + 1)]
        si = st[mrac.N_STATE * i:mrac.N_STATE * (i + 1)]
        st[mrac.N_AX_STATE + i] = si[mrac.S_XM]
        pd, vd, ad = ref[REF_P + i], ref[REF_V + i], ref[REF_A + i]
        uv[i] = (ff * (p[P_M] * ad + p[P_CDX + i] * vd) + c[mrac.C_KX] * (pd - x[i])
                 + c[mrac.C_KX + 1] * (vd - x[3 + i]))
        mrac.ref_model_step(c, si[mrac.S_XM:mrac.S_XM + 2],
                            pd + c_v * vd + c_a * ad + c_j * ref[REF_J + i])
    out[CMD_U1] = convert_thrust_first(uv, ref[REF_YAW], x[2], p, out[CMD_QD:CMD_QD + 4],
                                       cfg[mrac.C_TAN_TILT], cfg[mrac.C_FMAX])
    out[CMD_U1] = thrust_along_body(out[CMD_U1], out[CMD_QD:CMD_QD + 4], x, cfg[mrac.C_FMAX])
    out[CMD_WD:CMD_WD + 3] = 0.0


@njit(cache=True)
def attitude_tick(law, x, cmd, out):
    """v = k1 (q_d,i - q_i) - k2 q_i' per axis (derivative on the measurement: no kick when
    q_d jumps at a position update), body moments J G(q)^-1 J^-1 v."""
    cfg, st, w = law.cfg, law.state, law.work
    q, qdot, v, m = w[0:4], w[4:7], w[7:10], w[10:13]
    mrac.measured_quaternion(x, q)
    mrac.quaternion_vector_rate(q, x, qdot)
    for i in range(3):
        c = cfg[mrac.N_CFG * i:mrac.N_CFG * (i + 1)]
        si = st[mrac.N_STATE * i:mrac.N_STATE * (i + 1)]
        st[mrac.N_AX_STATE + i] = si[mrac.S_XM]
        r = cmd[CMD_QD + 1 + i]
        v[i] = c[mrac.C_KX] * (r - q[1 + i]) - c[mrac.C_KX + 1] * qdot[i]
        mrac.ref_model_step(c, si[mrac.S_XM:mrac.S_XM + 2], r)
    body_moments(q, v, cfg[mrac.N_AX_CFG:], m)
    out[0] = cmd[CMD_U1]
    for c in range(3):  # (not out[1:4] = m: Numba compiles a slice assignment's error message)
        out[1 + c] = m[c]


def build_position(params, dt, x0, networks=None) -> Law:
    x0 = np.asarray(x0, dtype=float)
    return make_law(POSITION.id, OUT_ATTITUDE, np.r_[mrac.level_cfg(params, dt, "position"), 0.0],
                    mrac.level_state(mrac.axis_initial_state, x0[:3]), work_size=3)


def build_attitude(params, dt, x0, networks=None) -> Law:
    return make_law(ATTITUDE.id, OUT_MOMENTS, mrac.level_cfg(params, dt, "attitude"),
                    mrac.level_state(mrac.axis_initial_state, mrac.initial_quaternion(x0)[1:4]),
                    work_size=13)


POSITION = LawSpec("lqr", 0, OUT_ATTITUDE, build_position, position_tick,
                   ("ref_x", "ref_y", "ref_z"), mrac.log_reference,
                   "LQR position law (eq. 56-65), Q = I, R = 1")
ATTITUDE = LawSpec("lqr-att", 10, OUT_MOMENTS, build_attitude, attitude_tick,
                   ("ref_q1", "ref_q2", "ref_q3"), mrac.log_reference,
                   "LQR attitude law (eq. 66-69), Q = I, R = 1")


# ----- tuned profile (control/tuned.py) ------------------------------------------------------
def build_position_tuned(params, dt, x0, networks=None) -> Law:
    from . import tuned

    x0 = np.asarray(x0, dtype=float)
    return make_law(POSITION.id, OUT_ATTITUDE, np.r_[tuned.level_cfg(params, dt, "position"), 1.0],
                    np.r_[mrac.level_state(mrac.axis_initial_state, x0[:3]),
                          prefilter.state_block()], work_size=3 + prefilter.N_PF_WORK)


def build_attitude_tuned(params, dt, x0, networks=None) -> Law:
    from . import tuned

    return make_law(ATTITUDE.id, OUT_MOMENTS_PRIORITISED, tuned.level_cfg(params, dt, "attitude"),
                    mrac.level_state(mrac.axis_initial_state, mrac.initial_quaternion(x0)[1:4]),
                    work_size=13)


POSITION_TUNED = LawSpec("lqr", 0, OUT_ATTITUDE, build_position_tuned, position_tick,
                         ("ref_x", "ref_y", "ref_z"), mrac.log_reference,
                         "PD + feedforward (m a_d + Cd v_d), gains matched to a 6 rad/s model")
ATTITUDE_TUNED = LawSpec("lqr-att", 10, OUT_MOMENTS_PRIORITISED, build_attitude_tuned, attitude_tick,
                         ("ref_q1", "ref_q2", "ref_q3"), mrac.log_reference,
                         "PD on q1, q2, q3, gains matched to a 40 rad/s model")
