"""``indi``: incremental nonlinear dynamic inversion on differential-flatness feedforward.

E. Tal and S. Karaman, "Accurate tracking of aggressive quadrotor trajectories using
incremental nonlinear dynamic inversion and differential flatness", IEEE Transactions on
Control Systems Technology 29(3), 2021, pp. 1203-1218 (doi:10.1109/TCST.2020.3001117). A
position-level law that writes rotor speeds (``OUT_ROTORS``); it runs at Ts = 1 ms (the
plant's step of the shipped scenarios). Conventions are the plant's: z up, q body-to-world,
thrust along body z (Tal and Karaman write z down: their -g and -T signs flip here).

Measurements. The plant has no motor model and the law sees the 13-state x only, so the law
makes its sensors:

- accelerometer: the specific force f_m(k) = R_mid^T ((v(k) - v(k-1)) / Ts + g e3), the mean
  acceleration over the last tick seen in the body frame at the tick's middle attitude
  (R_mid = R of the normalised mean of q(k-1) and q(k));
- angular acceleration: (w(k) - w(k-1)) / Ts;
- rotor speeds: the speeds the law commanded at the last tick, as the allocation clipped them
  to [0, W_max] (what the plant flew over the tick the two differences above measure).

All three go through the same second-order Butterworth low-pass filter H(s) =
wc^2 / (s^2 + sqrt(2) wc s + wc^2), wc = 2 pi 30 Hz (the paper's filter order and cut-off),
discretised by the bilinear transform with the cut-off prewarped (so |H| = 1/sqrt(2) exactly at
30 Hz): filtering the measurements and the rotor feedback alike is INDI's synchronisation (the
increments below compare signals with the same lag).

Outer loop (Tal and Karaman sec. IV, acceleration command and incremental thrust vector):

    a_c   = a_ref + Kp (p_ref - p) + Kv (v_ref - v)
    a_f   = R f_f - g e3                   (filtered acceleration, world)
    tau_f = R e3 T(w_f) / m,  T(w) = b sum w_i^2  (filtered specific thrust, world)
    tau_c = tau_f + a_c - a_f              (= a_c + g e3 - R (f_f - e3 T(w_f) / m))
    T_c   = m tau_c . R e3

R (f_f - e3 T(w_f) / m) is the measured specific force that is not thrust: drag, ground effect,
the scenario's disturbance force. The desired attitude is the flat one of tau_c and the yaw
reference (b3_d = tau_c / |tau_c|, b2_d = b3_d x c1 / |.|, b1_d = b2_d x b3_d, c1 =
[cos psi, sin psi, 0]); its body-rate reference w_r from the jerk (differential flatness:
d tau_c / dt = j_ref, the formula of docs/se3.md, "full" feedforward). The reference row has no
snap, so the angular-acceleration reference alpha_r is 0.

Inner loop (sec. V, incremental moment):

    alpha_c = -K_R e_R - K_w (w - R^T R_d w_r)                (Lee's e_R, docs/se3.md)
    mu_c    = mu(w_f) + J (alpha_c - dw_f)                    mu(w): eq. 18's moments
    [U1, U2, U3, U4] = [T_c, mu_c] -> rotor speeds (eq. 18, clipped to [0, W_max])

Tal and Karaman's attitude error is their tilt-prioritised quaternion one; this law uses Lee's
e_R (the se3 baseline's, so that INDI and se3 differ only in the incremental parts). Output:
rotor speeds, because the law has to know the speeds it commands (after clipping) to feed them
back; the allocation is the loop's own (:func:`~quadmrac.model.plant.rotor_speeds_from_controls`
with the nominal parameters), so OUT_ROTORS changes nothing else.

Gains (``IndiGains``): Kp, Kv and K_R, K_w are those of the ``se3`` stack (Kp = (13, 13, 30),
Kv = (8, 8, 18), K_R = (544, 544, 100), K_w = (46.64, 46.64, 20)); docs/indi.md says why.

Logged: the filtered non-thrust force m R (f_f - e3 T(w_f) / m) (3, N, world), the filtered
unmodelled moment J dw_f - mu(w_f) (3, N m, body), e_R (3), T_c (N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numba_cache import njit
from . import se3
from .law import (OUT_ROTORS, REF_A, REF_J, REF_P, REF_V, REF_YAW, REF_YAW_RATE, Law, LawSpec,
                  make_law)
from ..model.params import P_B, P_D, P_L
from ..model.plant import rotor_speeds_from_controls
from .allocation import allocate_prioritised

INDI_ID = 22
PERIOD = 0.001  # [s]
CUTOFF_HZ = 30.0

# cfg
C_M, C_G, C_J, C_KP, C_KV, C_KR, C_KW, C_TS = 0, 1, 2, 5, 8, 11, 14, 17
C_FB = 18  # filter b0, b1, b2, a1, a2
C_PNOM = 23  # the nominal parameter array, params.N_PARAMS floats
# state: memories, the filters' two states per channel, logs
S_VP, S_QP, S_WP, S_RP = 0, 3, 7, 10  # v(k-1), q(k-1), w(k-1), rotor speeds commanded at k-1
S_FLT = 14  # 10 channels (f_m 3, dw 3, rotor speeds 4) x 2 filter states
N_CH = 10
S_DF, S_DM, S_ER, S_T = S_FLT + 2 * N_CH, S_FLT + 2 * N_CH + 3, S_FLT + 2 * N_CH + 6, \
    S_FLT + 2 * N_CH + 9
S_Y = S_T + 1  # the filters' outputs (10)
N_STATE = S_Y + N_CH
# work: R, R_mid, R_d (9 each), tau_c, d tau_c (3 each), u (4), rotor speeds (4), measured (10)
W_R, W_RM, W_RD, W_TC, W_DT, W_U, W_W, W_X = 0, 9, 18, 27, 30, 33, 37, 41
W_UA = W_X + N_CH  # the achieved U of the prioritising allocation (4)
N_WORK = W_UA + 4

LOG_NAMES = ("dist_fx", "dist_fy", "dist_fz", "dist_mx", "dist_my", "dist_mz", "eR_x", "eR_y",
             "eR_z", "thrust")


@dataclass(frozen=True)
class IndiGains:
    """Gains and the filter cut-off of the INDI law (module docstring)."""

    kp: tuple = (13.0, 13.0, 30.0)  # [1/s^2]
    kv: tuple = (8.0, 8.0, 18.0)  # [1/s]
    kr: tuple = (544.0, 544.0, 100.0)  # [1/s^2]
    kw: tuple = (46.64, 46.64, 20.0)  # [1/s]
    cutoff_hz: float = CUTOFF_HZ  # the measurement / rotor-feedback filter

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "kr", "kw"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise ValueError(f"indi {name} must be 3 finite numbers >= 0 (x, y, z), "
                                 f"got {getattr(self, name)!r}")
        if not (np.isfinite(self.cutoff_hz) and self.cutoff_hz > 0):
            raise ValueError(f"indi cutoff_hz must be a finite number > 0, got "
                             f"{self.cutoff_hz!r}")


def butterworth2(cutoff_hz: float, ts: float) -> np.ndarray:
    """[b0, b1, b2, a1, a2] of the 2nd-order Butterworth low-pass, bilinear transform with the
    cut-off prewarped: y(k) = b0 x(k) + b1 x(k-1) + b2 x(k-2) - a1 y(k-1) - a2 y(k-2)."""
    if not 0 < cutoff_hz < 0.5 / ts:
        raise ValueError(f"indi cutoff_hz must be in (0, {0.5 / ts:g}) Hz (below Nyquist at the "
                         f"law's {1 / ts:g} Hz), got {cutoff_hz!r}")
    k = np.tan(np.pi * cutoff_hz * ts)  # prewarped wc Ts / 2
    r2 = np.sqrt(2.0)
    n = 1.0 + r2 * k + k * k
    b0 = k * k / n
    return np.array([b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) / n, (1.0 - r2 * k + k * k) / n])


@njit(cache=True)
def filter_step(c, s, j, x):
    """One step of channel j of the filter (transposed direct form II; states s[2j], s[2j+1])."""
    y = c[0] * x + s[2 * j]
    s[2 * j] = c[1] * x - c[3] * y + s[2 * j + 1]
    s[2 * j + 1] = c[2] * x - c[4] * y
    return y


def filter_rest(c, x):
    """The two states of a channel at rest at the input x (output x: the DC gain is 1)."""
    return np.array([(1.0 - c[0]) * x, (c[2] - c[4]) * x])


def config(params, dt: float, gains: IndiGains = IndiGains()) -> np.ndarray:
    p = params.to_array()
    cfg = np.zeros(C_PNOM + p.size)
    cfg[C_M], cfg[C_G] = params.m, params.g
    cfg[C_J:C_J + 3] = params.Jxx, params.Jyy, params.Jzz
    cfg[C_KP:C_KP + 3], cfg[C_KV:C_KV + 3] = gains.kp, gains.kv
    cfg[C_KR:C_KR + 3], cfg[C_KW:C_KW + 3] = gains.kr, gains.kw
    cfg[C_TS] = dt
    cfg[C_FB:C_FB + 5] = butterworth2(gains.cutoff_hz, dt)
    cfg[C_PNOM:] = p
    return cfg


def initial_state(params, x0, cfg) -> np.ndarray:
    """Memories at x0 and every filter at rest: the accelerometer reading at rest
    (R0^T g e3, as on the ground or in hover), the hover rotor speed, zero angular
    acceleration."""
    x0 = np.asarray(x0, dtype=float)
    st = np.zeros(N_STATE)
    st[S_VP:S_VP + 3], st[S_QP:S_QP + 4], st[S_WP:S_WP + 3] = x0[3:6], x0[6:10], x0[10:13]
    w_hover = np.sqrt(params.m * params.g / (4.0 * params.b))
    st[S_RP:S_RP + 4] = w_hover
    r = np.empty(9)
    se3.rotation_matrix(x0, r)
    fm = params.g * r.reshape(3, 3)[2]  # R0^T g e3
    c = cfg[C_FB:C_FB + 5]
    rest = np.r_[fm, np.zeros(3), np.full(4, w_hover)]
    for j in range(N_CH):
        st[S_FLT + 2 * j:S_FLT + 2 * j + 2] = filter_rest(c, rest[j])
        st[S_Y + j] = rest[j]
    return st


@njit(cache=True)
def measure(law, x):
    """The filtered measurements of this tick into state[S_Y:S_Y+10]: specific force (body),
    angular acceleration, rotor speeds commanded at the last tick; memories updated."""
    cfg, st, wk = law.cfg, law.state, law.work
    ts, g = cfg[C_TS], cfg[C_G]
    c = cfg[C_FB:C_FB + 5]
    # the attitude in the middle of the last tick (the sign of q(k-1) aligned with q(k))
    s = 1.0 if (x[6] * st[S_QP] + x[7] * st[S_QP + 1] + x[8] * st[S_QP + 2]
                + x[9] * st[S_QP + 3]) >= 0.0 else -1.0
    q0, q1, q2, q3 = (x[6] + s * st[S_QP], x[7] + s * st[S_QP + 1], x[8] + s * st[S_QP + 2],
                      x[9] + s * st[S_QP + 3])
    qn = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    rm = wk[W_RM:W_RM + 9]
    se3.quat_matrix(q0 / qn, q1 / qn, q2 / qn, q3 / qn, rm)
    ax = (x[3] - st[S_VP]) / ts
    ay = (x[4] - st[S_VP + 1]) / ts
    az = (x[5] - st[S_VP + 2]) / ts + g
    m = wk[W_X:W_X + N_CH]
    for i in range(3):  # R_mid^T (a + g e3)
        m[i] = rm[i] * ax + rm[3 + i] * ay + rm[6 + i] * az
        m[3 + i] = (x[10 + i] - st[S_WP + i]) / ts
    for i in range(4):
        m[6 + i] = st[S_RP + i]
    for j in range(N_CH):
        st[S_Y + j] = filter_step(c, st[S_FLT:S_FLT + 2 * N_CH], j, m[j])
    for i in range(3):
        st[S_VP + i], st[S_WP + i] = x[3 + i], x[10 + i]
    for i in range(4):
        st[S_QP + i] = x[6 + i]


@njit(cache=True)
def tick(law, x, ref, out):
    """One INDI update (module docstring): out[0:4] = rotor speeds [rad/s]."""
    cfg, st, wk = law.cfg, law.state, law.work
    m = cfg[C_M]
    pn = cfg[C_PNOM:]
    b, l, d = pn[P_B], pn[P_L], pn[P_D]
    measure(law, x)
    y = st[S_Y:S_Y + N_CH]
    # thrust and moments of the filtered rotor speeds (eq. 18's forward map)
    s1, s2, s3, s4 = y[6] * y[6], y[7] * y[7], y[8] * y[8], y[9] * y[9]
    tf = b * (s1 + s2 + s3 + s4)
    mu0 = b * l * (s1 - s2 - s3 + s4)
    mu1 = b * l * (s1 + s2 - s3 - s4)
    mu2 = d * (-s1 + s2 - s3 + s4)
    r = wk[W_R:W_R + 9]
    se3.rotation_matrix(x, r)
    # outer loop: tau_c = a_c + g e3 - R (f_f - e3 T_f / m)
    nb0, nb1, nb2 = y[0], y[1], y[2] - tf / m  # non-thrust specific force, body
    tc, dt_ = wk[W_TC:W_TC + 3], wk[W_DT:W_DT + 3]
    for i in range(3):
        ext = r[3 * i] * nb0 + r[3 * i + 1] * nb1 + r[3 * i + 2] * nb2
        st[S_DF + i] = m * ext
        tc[i] = (ref[REF_A + i] + cfg[C_KP + i] * (ref[REF_P + i] - x[i])
                 + cfg[C_KV + i] * (ref[REF_V + i] - x[3 + i]) - ext)
        dt_[i] = ref[REF_J + i]
    tc[2] += cfg[C_G]
    t_c = m * (tc[0] * r[2] + tc[1] * r[5] + tc[2] * r[8])
    # flat attitude and rate reference of tau_c (docs/se3.md, "full" feedforward)
    rd = wk[W_RD:W_RD + 9]
    fn, nn, cy, sy = se3.desired_frame(tc, ref[REF_YAW], rd)
    wr0, wr1, wr2 = se3.desired_rates(rd, fn, nn, cy, sy, dt_, ref[REF_YAW_RATE])
    # inner loop: alpha_c from e_R, e_w; incremental moment
    se3.attitude_error(rd, r, st[S_ER:S_ER + 3])
    u = wk[W_U:W_U + 4]
    u[0] = t_c
    muf = (mu0, mu1, mu2)
    for i in range(3):
        ewi = x[10 + i] - (se3._col_dot(r, i, rd, 0) * wr0 + se3._col_dot(r, i, rd, 1) * wr1
                           + se3._col_dot(r, i, rd, 2) * wr2)
        alpha = -cfg[C_KR + i] * st[S_ER + i] - cfg[C_KW + i] * ewi
        jdw = cfg[C_J + i] * y[3 + i]
        st[S_DM + i] = jdw - muf[i]
        u[1 + i] = muf[i] + cfg[C_J + i] * alpha - jdw
    w = wk[W_W:W_W + 4]
    if law.icfg[0] == 1:  # the prioritising allocation (tuned profile)
        allocate_prioritised(u, pn, w, wk[W_UA:W_UA + 4])
    else:
        rotor_speeds_from_controls(u, pn, w)
    for i in range(4):
        out[i] = w[i]
        st[S_RP + i] = w[i]  # the next tick's rotor-speed feedback (clipped as flown)
    st[S_T] = t_c


@njit(cache=True)
def log_into(law, row):
    st = law.state
    for i in range(3):
        row[i] = st[S_DF + i]
        row[3 + i] = st[S_DM + i]
        row[6 + i] = st[S_ER + i]
    row[9] = st[S_T]


def _period(networks=None) -> float:
    return PERIOD


def spec(gains: IndiGains = IndiGains(), name: str = "indi",
         description: str | None = None, prioritised: bool = False) -> LawSpec:
    """A LawSpec of the law with other gains or cut-off (same tick and id: they are in cfg);
    ``prioritised``: allocate with control/allocation.py instead of eq. 18 (icfg[0] = 1)."""

    def build(params, dt, x0, networks=None) -> Law:
        cfg = config(params, dt, gains)
        return make_law(INDI_ID, OUT_ROTORS, cfg, initial_state(params, x0, cfg),
                        work_size=N_WORK, icfg=(1 if prioritised else 0,))

    if description is None:
        description = ("INDI on differential-flatness feedforward (Tal and Karaman 2021), "
                       f"modelled accelerometer and rotor feedback, {gains.cutoff_hz:g} Hz "
                       "filter, 1 kHz")
    return LawSpec(name, INDI_ID, OUT_ROTORS, build, tick, LOG_NAMES, log_into, description,
                   period=_period)


INDI = spec()
