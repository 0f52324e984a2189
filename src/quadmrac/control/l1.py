"""``l1``: L1 adaptive augmentation of the ``se3`` law (L1Quad, Wu et al. 2023).

Z. Wu, S. Cheng, P. Zhao, A. Gahlawat, K. A. Ackerman, A. Lakshmanan, C. Yang, J. Yu and
N. Hovakimyan, "L1Quad: L1 adaptive augmentation of geometric control for agile quadrotors with
performance guarantees", arXiv:2302.07208 (2023; IEEE TCST 2025). The baseline is this
package's ``se3`` law (:mod:`quadmrac.control.se3`, Lee et al. 2010) with the gains of the
``se3`` stack; L1 adds three blocks, run at the law's tick Ts (1 ms: the plant's step):

State predictor (z = [v, w]; world-frame v, body w; forward Euler over one tick, as L1Quad's
implementation), with the command u = [U1, M] of the previous tick:

    v_hat(k) = v_hat(k-1) + Ts (-g e3 + R(k-1) e3 U1(k-1) / m + sigma_v(k-1) + As_v v_tilde(k-1))
    w_hat(k) = w_hat(k-1) + Ts (J^-1 (M(k-1) - w x J w) + sigma_w(k-1) + As_w w_tilde(k-1))
    v_tilde = v_hat - v,  w_tilde = w_hat - w

Piecewise-constant adaptation law (L1Quad eq. for sigma_hat = -B^-1 Phi^-1 mu, with
Phi = As^-1 (e^(As Ts) - I), mu = e^(As Ts) z_tilde; As diagonal, so per component):

    sigma_v = -As_v e^(As_v Ts) / (e^(As_v Ts) - 1) v_tilde      [m/s^2, world frame]
    sigma_w = -As_w e^(As_w Ts) / (e^(As_w Ts) - 1) w_tilde      [rad/s^2, body frame]

L1Quad writes the translational uncertainty in body coordinates, a matched part along b3
(sigma_m1 = m b3 . sigma_v) and an unmatched part along b1, b2 (sigma_um = m [b1 b2]^T sigma_v);
[b1 b2 b3] spans R^3, so the world-frame m sigma_v above is exactly R [sigma_um; sigma_m1].

Low-pass filter (first order, exact discretisation at Ts, as L1Quad's implementation):

    f_hat(k) = a_f f_hat(k-1) + (1 - a_f) m sigma_v(k),   a_f = exp(-w_f Ts)    [N, world]
    M_hat(k) = a_m M_hat(k-1) + (1 - a_m) J sigma_w(k),   a_m = exp(-w_m Ts)    [N m, body]

Compensation. L1Quad compensates the matched channels only: U1 = U1_b - b3 . f_hat and
M = M_b - M_hat (``force_mode = "matched"``). The disturbances of the shipped scenarios are
world-frame forces on x, y and z; their lateral part is unmatched (no thrust along b1, b2) and
L1Quad's law leaves it to the baseline's PD. The default (``force_mode = "full"``) feeds the
whole filtered force estimate into se3's desired force instead, F_des = F_des,b - f_hat, so that
the attitude turns the thrust against it: the standard way a disturbance-force estimate enters
a geometric controller (the estimated force term of Goodarzi, Lee and Lee, "Geometric adaptive
tracking control of a quadrotor UAV on SE(3) for agile maneuvers", J. Dyn. Sys. Meas. Control
137(9), 2015, and of the disturbance observer in Tal and Karaman's INDI, docs/indi.md). With
the full mode the jerk feedforward that forms se3's desired body rate also carries the filter's
own derivative, df_hat/dt = w_f (m sigma_v - f_hat) (``estimate_rate``, on): without it the
attitude (about 23 rad/s) lags the estimate it is asked to follow. Both are done by handing se3
a shifted reference row, a_d - f_hat / m and j_d - (df_hat/dt) / m: se3.py is unchanged.

The predictor is fed the command that the rotors will make: the law's [U1, M] through the
allocation (eq. 18, rotor speeds clipped to [0, W_max]) and back (nominal b, l, d), so the
estimate does not wind up while a rotor saturates.

What the estimate holds: every force and moment the nominal model (-g e3 + R e3 U1 / m;
J^-1 (M - w x J w)) lacks: the scenario's disturbance force, drag (eq. 17: Cd v, Ca w: se3
does not compensate it, L1 estimates it), ground effect, and the matched uncertainty (J = 2 J0
shows as a moment).

Parameters (``L1Gains``): As_v = -5, As_w = -10 [1/s] (the values of a public Crazyflie port
of L1Quad, ``controller_l1.c``; at Ts = 1 ms the estimate is ~ -z_tilde / Ts whatever As is,
and a constant disturbance is estimated as e^(As Ts) of itself, 99.5 %); w_f = 20 rad/s
(force), w_m = 50 rad/s (moments): below the baseline's attitude bandwidth (kR = 544 1/s^2 ->
23 rad/s) for the force, which goes through the attitude, and at the moment loop's (kw = 46.64
1/s) for the moments; docs/l1.md has the reasons and the flights.

Logged: f_hat (3, N, world), M_hat (3, N m, body), v_tilde (3, m/s), U1 sent (N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numba_cache import njit
from . import se3
from .allocation import allocate_prioritised
from .law import OUT_MOMENTS, OUT_MOMENTS_PRIORITISED, REF_A, REF_J, REF_WIDTH, Law, LawSpec, make_law
from ..model.plant import controls_from_rotor_speeds, rotor_speeds_from_controls

L1_ID = 21
PERIOD = 0.001  # [s]: the law's tick, the shipped scenarios' plant step
FORCE_MODES = ("matched", "full")

# cfg: se3's cfg first (se3.tick reads it from index 0), then L1's
C_SE3 = 0
C_ASV, C_ASW, C_GV, C_GW, C_TS, C_AF, C_AM, C_WF, C_MODE, C_RATE = (se3.N_CFG + i
                                                                  for i in range(10))
C_AR = se3.N_CFG + 10  # the rate feedforward's low-pass: e^(-w_r Ts), or -1: unfiltered
C_PNOM = se3.N_CFG + 11  # the nominal parameter array (allocation), params.N_PARAMS floats
# state: se3's state first, then the predictor, estimates and memories
S_VH, S_WH = se3.N_STATE, se3.N_STATE + 3  # v_hat, w_hat
S_VT, S_WT = S_VH + 6, S_VH + 9  # v_tilde, w_tilde of the last tick
S_SV, S_SW = S_VH + 12, S_VH + 15  # sigma_v, sigma_w (raw, per unit mass / inertia)
S_FH, S_MH = S_VH + 18, S_VH + 21  # filtered f_hat [N, world], M_hat [N m, body]
S_VD, S_WD = S_VH + 24, S_VH + 27  # the nominal model's vdot, wdot at the last tick's command
S_U1, S_STARTED = S_VH + 30, S_VH + 31
S_FD = S_VH + 32  # the low-passed d f_hat/dt [N/s] (rate_filter > 0)
N_STATE = S_VH + 35
# work: se3's work first, then R (9), the shifted reference row, u (4), rotor speeds (4)
W_R = se3.N_WORK
W_REF = W_R + 9
W_U = W_REF + REF_WIDTH
W_W = W_U + 4
N_WORK = W_W + 4

LOG_NAMES = ("fhat_x", "fhat_y", "fhat_z", "Mhat_x", "Mhat_y", "Mhat_z", "vtilde_x",
             "vtilde_y", "vtilde_z", "thrust")


@dataclass(frozen=True)
class L1Gains:
    """L1 parameters (module docstring); ``baseline``: the se3 gains it augments."""

    as_v: float = -5.0  # [1/s], Hurwitz: < 0
    as_w: float = -10.0  # [1/s]
    w_f: float = 20.0  # [rad/s] force filter cut-off
    w_m: float = 50.0  # [rad/s] moment filter cut-off
    force_mode: str = "full"  # "full" (f_hat into F_des) or "matched" (L1Quad: b3 . f_hat off U1)
    estimate_rate: bool = True  # full mode: d f_hat/dt into se3's jerk feedforward
    rate_filter: float = 0.0  # [rad/s] first-order low-pass of that d f_hat/dt (0: none)
    baseline: se3.Se3Gains = se3.Se3Gains(kr=(544.0, 544.0, 100.0), kw=(46.64, 46.64, 20.0))

    def __post_init__(self) -> None:
        for name in ("as_v", "as_w"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v < 0):
                raise ValueError(f"l1 {name} must be a finite number < 0 (Hurwitz), got {v!r}")
        for name in ("w_f", "w_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"l1 {name} must be a finite cut-off > 0 [rad/s], got {v!r}")
        if not (np.isfinite(self.rate_filter) and self.rate_filter >= 0):
            raise ValueError(f"l1 rate_filter must be a finite cut-off >= 0 [rad/s] (0: none), "
                             f"got {self.rate_filter!r}")
        if self.force_mode not in FORCE_MODES:
            raise ValueError(f"l1 force_mode must be one of {', '.join(FORCE_MODES)}, "
                             f"got {self.force_mode!r}")


def adaptation_gain(a_s: float, ts: float) -> float:
    """Phi^-1 e^(As Ts) of the piecewise-constant law for a scalar As: sigma = -gain z_tilde."""
    e = np.exp(a_s * ts)
    return a_s * e / (e - 1.0)


def config(params, dt: float, gains: L1Gains = L1Gains()) -> np.ndarray:
    p = params.to_array()
    cfg = np.zeros(C_PNOM + p.size)
    cfg[:se3.N_CFG] = se3.config(params, gains.baseline)
    cfg[C_ASV], cfg[C_ASW], cfg[C_TS] = gains.as_v, gains.as_w, dt
    cfg[C_GV], cfg[C_GW] = adaptation_gain(gains.as_v, dt), adaptation_gain(gains.as_w, dt)
    cfg[C_AF], cfg[C_AM] = np.exp(-gains.w_f * dt), np.exp(-gains.w_m * dt)
    cfg[C_WF] = gains.w_f
    cfg[C_MODE] = FORCE_MODES.index(gains.force_mode)
    cfg[C_RATE] = 1.0 if gains.estimate_rate else 0.0
    cfg[C_AR] = np.exp(-gains.rate_filter * dt) if gains.rate_filter > 0 else -1.0
    cfg[C_PNOM:] = p
    return cfg


@njit(cache=True)
def tick(law, x, ref, out):
    """One L1 update (module docstring): predictor, adaptation, filter, se3, compensation."""
    cfg, st, wk = law.cfg, law.state, law.work
    ts, m = cfg[C_TS], cfg[se3.C_M]
    jx, jy, jz = cfg[se3.C_J], cfg[se3.C_J + 1], cfg[se3.C_J + 2]
    # 1. predictor over the last tick, then the prediction error at this one
    if st[S_STARTED] != 0.0:
        for i in range(3):
            st[S_VH + i] += ts * (st[S_VD + i] + st[S_SV + i] + cfg[C_ASV] * st[S_VT + i])
            st[S_WH + i] += ts * (st[S_WD + i] + st[S_SW + i] + cfg[C_ASW] * st[S_WT + i])
    else:  # first tick: the predictor starts on the state
        for i in range(3):
            st[S_VH + i], st[S_WH + i] = x[3 + i], x[10 + i]
        st[S_STARTED] = 1.0
    # 2. piecewise-constant adaptation (As scalar per channel: Phi^-1 mu = gain * z_tilde)
    gv, gw = cfg[C_GV], cfg[C_GW]
    af, am = cfg[C_AF], cfg[C_AM]
    jj = (jx, jy, jz)
    for i in range(3):
        st[S_VT + i] = st[S_VH + i] - x[3 + i]
        st[S_WT + i] = st[S_WH + i] - x[10 + i]
        st[S_SV + i] = -gv * st[S_VT + i]
        st[S_SW + i] = -gw * st[S_WT + i]
        # 3. low-pass filter of the estimates (force [N] world, moment [N m] body)
        st[S_FH + i] = af * st[S_FH + i] + (1.0 - af) * m * st[S_SV + i]
        st[S_MH + i] = am * st[S_MH + i] + (1.0 - am) * jj[i] * st[S_SW + i]
    # 4. the baseline on a reference row shifted by the force estimate (full mode)
    r = wk[W_R:W_R + 9]
    ref2 = wk[W_REF:W_REF + REF_WIDTH]
    for i in range(REF_WIDTH):
        ref2[i] = ref[i]
    full = cfg[C_MODE] != 0.0
    if full:
        for i in range(3):
            ref2[REF_A + i] -= st[S_FH + i] / m
            if cfg[C_RATE] != 0.0:  # the filter's derivative, w_f (m sigma_v - f_hat)
                d = cfg[C_WF] * (m * st[S_SV + i] - st[S_FH + i])
                ar = cfg[C_AR]
                if ar >= 0.0:  # low-passed (rate_filter): sigma_v is raw -v_tilde / Ts
                    st[S_FD + i] = ar * st[S_FD + i] + (1.0 - ar) * d
                    d = st[S_FD + i]
                ref2[REF_J + i] -= d / m
    base = Law(law.id, law.output, cfg[:se3.N_CFG], law.icfg, st[:se3.N_STATE],
               wk[:se3.N_WORK])
    se3.tick(base, x, ref2, out)
    se3.rotation_matrix(x, r)
    if not full:  # L1Quad: the thrust channel takes the matched part b3 . f_hat
        out[0] -= st[S_FH] * r[2] + st[S_FH + 1] * r[5] + st[S_FH + 2] * r[8]
    for i in range(3):
        out[1 + i] -= st[S_MH + i]
    # 5. what the rotors will make of it (allocation, clipped): the predictor's next input
    u, w = wk[W_U:W_U + 4], wk[W_W:W_W + 4]
    for i in range(4):
        u[i] = out[i]
    pn = cfg[C_PNOM:]
    if law.output == OUT_MOMENTS_PRIORITISED:  # the allocation the loop will make
        allocate_prioritised(out, pn, w, u)
    else:
        rotor_speeds_from_controls(u, pn, w)
        controls_from_rotor_speeds(w, pn, u)
    g = cfg[se3.C_G]
    for i in range(3):
        st[S_VD + i] = r[3 * i + 2] * u[0] / m
    st[S_VD + 2] -= g
    wx, wy, wz = x[10], x[11], x[12]
    st[S_WD] = (u[1] - (wy * jz * wz - wz * jy * wy)) / jx
    st[S_WD + 1] = (u[2] - (wz * jx * wx - wx * jz * wz)) / jy
    st[S_WD + 2] = (u[3] - (wx * jy * wy - wy * jx * wx)) / jz
    st[S_U1] = out[0]


@njit(cache=True)
def log_into(law, row):
    st = law.state
    for i in range(3):
        row[i] = st[S_FH + i]
        row[3 + i] = st[S_MH + i]
        row[6 + i] = st[S_VT + i]
    row[9] = st[S_U1]


def _period(networks=None) -> float:
    return PERIOD


def spec(gains: L1Gains = L1Gains(), name: str = "l1", description: str | None = None,
         output: int = OUT_MOMENTS) -> LawSpec:
    """A LawSpec of the law with other parameters (same tick and id: they are in cfg);
    ``output``: OUT_MOMENTS (eq. 18 follows) or OUT_MOMENTS_PRIORITISED."""

    def build(params, dt, x0, networks=None) -> Law:
        return make_law(L1_ID, output, config(params, dt, gains), np.zeros(N_STATE),
                        work_size=N_WORK)

    if description is None:
        description = (f"L1 adaptive augmentation of se3 (Wu et al. 2023, L1Quad), "
                       f"{gains.force_mode} force estimate, filters {gains.w_f:g} / "
                       f"{gains.w_m:g} rad/s, 1 kHz")
    return LawSpec(name, L1_ID, output, build, tick, LOG_NAMES, log_into, description,
                   period=_period)


L1 = spec()
