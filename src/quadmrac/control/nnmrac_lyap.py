"""``nnmrac-lyap``: a baseline linear law plus the classical neural adaptive element of MRAC.

The single-hidden-layer adaptive element of Calise & Rysdyk (1998) and Lavretsky & Wise,
*Robust and Adaptive Control* (2013), ch. 12, on top of the tuned profile's matched-gain law,
its weights integrated online from the Lyapunov-derived laws with e-modification and
projection; no offline training. Equations and their derivation: ``docs/nnmrac-lyap.md``.

Per axis i (x, y, z) the plant is m s'' = u - Cd s' + f_i(x) (f: every force the nominal
model misses: disturbances, drag growth, the attitude loop's lag). The baseline is the tuned
MRAC's law with its adaptive parameters at 0 (``control/tuned.py``):

    u_bl,i = k1 (r_i - s_i) - k2 s_i',   k1 = m wn^2, k2 = 2 zeta wn m - Cd,
    r_i = p_d + c_v v_d + c_a a_d + c_j j_d  (the shaped command),

so the nominal closed loop is the reference model x_m'' + 2 zeta wn x_m' + wn^2 x_m = wn^2 r.
The network estimates f and the law subtracts it (L&W's convention u_ad = -nu_ad):

    nu_ad = W^T sigma(V^T xbar),  sigma(z) = [1, tanh(z_1), ..., tanh(z_nh)]   (bias neuron)
    u = u_bl - nu_ad
    xbar = [1, (p - p_d) / S_E, v / S_V], each held in [-1, 1]                  (n_in = 7)

(no attitude input: through it the network's force feeds back on the desired tilt with a gain
1 / U1, which at the thrust floor of main-matched's landing made the attitude loop saturate the
rotors; docs/nnmrac-lyap.md).

With e_i = [s_i - x_m,i, s_i' - x_m,i'] the error obeys e_i' = A_m e_i + b (f_i - nu_ad,i) / m,
b = [0, 1]; P solves A_m^T P + P A_m = -I (SciPy at build time) and r = e^T P B is the row of
the three axes' Pb . e_i. The weight laws (forward Euler at the position-law rate):

    W' = Gamma_W Proj_W( (sigma - sigma' V^T xbar) r - kappa |r| W )
    V' = Gamma_V Proj_V( xbar (r W^T sigma') - kappa |r| (V - V0) )

Proj is the Pomet-Praly smooth projection on the Frobenius norm of each matrix (bound
``w_max``, ``v_max``, tolerance ``eps``), followed by a rescale onto the bound (the Euler step
of a tangent rate grows the norm by O(h^2)). The positive factor 1/m is folded into the gains.
A channel the conversion block clips (thrust floor: z, tilt limit: x and y) drops its
component of r from the update: its error is not the network's to remove.

Attitude: the tuned MRAC attitude law (``mrac.ATTITUDE_TUNED``), the one the tuned ``mrac``
stack flies, so that the comparison isolates the position law; it also adapts to the
doubled inertia of ``main-matched``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from ..numba_cache import njit
from . import levels, mrac, prefilter
from ..model.params import P_G, P_M
from .conversion import thrust_along_body, MIN_THRUST_FRACTION, convert_thrust_first
from .law import (CMD_LIMITED, CMD_QD, CMD_U1, CMD_WD, CMD_WIDTH, OUT_ATTITUDE, REF_A, REF_J, REF_P, REF_V, REF_YAW,
                  Law, LawSpec, make_law)

LAW_ID = 6
N_IN = 7  # [1, tracking error (3), velocity (3)]
INPUT_NAMES = ("bias", "ex", "ey", "ez", "vx", "vy", "vz")


@dataclass(frozen=True)
class LyapGains:
    """Adaptation rates, e-modification, projection bounds and network size.

    ``gamma_w``: rate of W (its bias row is the tuned MRAC's theta_1, with the same rate, 200);
    ``gamma_v`` rate of V; ``kappa`` e-modification; ``w_max`` [N] bound on |W|_F (each
    output |nu_ad,i| <= |W_:,i| |sigma| <= w_max sqrt(1 + n_hidden)); ``v_max`` bound on |V|_F;
    ``eps`` the projection's tolerance (identity for |theta| <= theta_max / sqrt(1 + eps));
    ``scales`` (S_E [m], S_V [m/s]) of the inputs; ``v0_std`` and ``seed`` of V's random start
    (W starts at 0: the first law is the baseline). Why these values: docs/nnmrac-lyap.md."""

    gamma_w: float = 200.0
    gamma_v: float = 10.0
    kappa: float = 0.1
    w_max: float = 10.0
    v_max: float = 10.0
    eps: float = 0.1
    n_hidden: int = 8
    scales: tuple = (0.5, 2.0)
    v0_std: float = 0.3
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("gamma_w", "gamma_v", "w_max", "v_max", "eps", "v0_std"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"LyapGains.{name} must be a finite number > 0, got {v!r}")
        if not (np.isfinite(self.kappa) and self.kappa >= 0):
            raise ValueError(f"LyapGains.kappa must be a finite number >= 0, got {self.kappa!r}")
        if not (isinstance(self.n_hidden, int) and self.n_hidden >= 1):
            raise ValueError(f"LyapGains.n_hidden must be an integer >= 1, got {self.n_hidden!r}")
        if len(self.scales) != 2 or not all(np.isfinite(s) and s > 0 for s in self.scales):
            raise ValueError(f"LyapGains.scales must be two finite numbers > 0 (S_E, S_V), "
                             f"got {self.scales!r}")


GAINS = LyapGains()


def lyapunov_P(model, q: float = 1.0) -> np.ndarray:
    """P of A_m^T P + P A_m = -q I for a second-order reference model."""
    return solve_continuous_lyapunov(model.A.T, -q * np.eye(2))


# ----- the kernels ------------------------------------------------------------------------
@njit(cache=True)
def forward(W, V, xbar, z, sig, dsig, nu, rest=False):
    """z = V^T xbar, sig = [1, tanh(z)], dsig = tanh'(z) (the non-bias diagonal of sigma'),
    nu = W^T sig.

    ``rest``: the hidden neurons zero at rest, sig = [1, tanh(z) - tanh(z0)] with z0 = V^T
    xbar0 the neurons' input at rest (xbar0 = [1, 0, ...]: no tracking error, no velocity,
    z0 = V's bias row), so that at rest nu is the bias row of W alone (``ZERO_AT_REST``)."""
    n_in, n_h = V.shape
    sig[0] = 1.0
    for j in range(n_h):
        a = 0.0
        for k in range(n_in):
            a += V[k, j] * xbar[k]
        z[j] = a
        t = np.tanh(a)
        sig[1 + j] = t - np.tanh(V[0, j]) if rest else t
        dsig[j] = 1.0 - t * t
    for i in range(W.shape[1]):
        a = 0.0
        for j in range(n_h + 1):
            a += W[j, i] * sig[j]
        nu[i] = a


@njit(cache=True)
def weight_rates(W, V, V0, xbar, z, sig, dsig, r, kappa, Wdot, Vdot, rest=False):
    """The unprojected rates without the Gammas:
    Wdot = (sigma - sigma' V^T xbar) r - kappa |r| W,
    Vdot = xbar (r W^T sigma') - kappa |r| (V - V0).

    ``rest`` (:func:`forward`'s hidden neurons zero at rest, sigma(V^T xbar) - sigma(V^T
    xbar0)): the same laws with that regressor's derivative in V, sigma'(z) xbar^T -
    sigma'(z0) xbar0^T: W's Taylor term is sigma'(z) z - sigma'(z0) z0, and V's bias row gets
    (sigma'(z) - sigma'(z0)) in place of sigma'(z).

    V's e-modification leaks toward its random start V0, not 0: toward 0 it slowly erases
    the hidden layer when nothing excites it (|V|_F fell from 2.0 to 0.08 over a 10 min
    disturbed hover), and at V = 0 the hidden rows of W have no drive left (tanh(z) - z
    tanh'(z) = O(z^3)). sigma' V^T xbar: the bias neuron's row of sigma' is 0, the others
    are dsig_j z_j."""
    n_in, n_h = V.shape
    m = W.shape[1]
    rn = 0.0
    for i in range(m):
        rn += r[i] * r[i]
    rn = np.sqrt(rn)
    for j in range(n_h + 1):
        a = sig[j] - (dsig[j - 1] * z[j - 1] if j > 0 else 0.0)
        if rest and j > 0:
            t0 = np.tanh(V[0, j - 1])
            a += (1.0 - t0 * t0) * V[0, j - 1]
        for i in range(m):
            Wdot[j, i] = a * r[i] - kappa * rn * W[j, i]
    for j in range(n_h):
        g = 0.0  # (r W^T sigma')_j = dsig_j sum_i r_i W[j + 1, i]
        for i in range(m):
            g += r[i] * W[j + 1, i]
        d0 = 0.0
        if rest:
            t0 = np.tanh(V[0, j])
            d0 = 1.0 - t0 * t0
        for k in range(n_in):
            dk = xbar[k] * dsig[j] - (d0 if k == 0 else 0.0)
            Vdot[k, j] = dk * g - kappa * rn * (V[k, j] - V0[k, j])


@njit(cache=True)
def projection(theta, y, theta_max, eps):
    """Pomet-Praly projection of the rate ``y`` at ``theta`` (flat arrays of one weight matrix;
    in place on y), scalar Gamma.

    f = ((1 + eps) |theta|^2 - theta_max^2) / (eps theta_max^2) (0 at
    |theta| = theta_max / sqrt(1 + eps), 1 at theta_max); where f > 0 and y points outward,
    y <- y - f theta (theta . y) / |theta|^2 (grad f is parallel to theta); else y."""
    t2 = 0.0
    ty = 0.0
    for a in range(theta.size):
        t2 += theta[a] * theta[a]
        ty += theta[a] * y[a]
    tm2 = theta_max * theta_max
    f = ((1.0 + eps) * t2 - tm2) / (eps * tm2)
    if f > 0.0 and ty > 0.0:
        c = f * ty / t2
        for a in range(theta.size):
            y[a] -= c * theta[a]


@njit(cache=True)
def projected_step(theta, y, gamma, h, theta_max, eps):
    """theta <- theta + h gamma Proj(theta, y), then onto |theta| <= theta_max (the Euler step
    of a tangent rate grows the norm by h^2 |y|^2 / (2 |theta|); continuous time needs no
    rescale)."""
    projection(theta, y, theta_max, eps)
    n2 = 0.0
    for a in range(theta.size):
        theta[a] += h * gamma * y[a]
        n2 += theta[a] * theta[a]
    if n2 > theta_max * theta_max:
        s = theta_max / np.sqrt(n2)
        for a in range(theta.size):
            theta[a] *= s


@njit(cache=True)
def limited(uv, mg, tan_tilt):
    """Which channels the conversion block (control/conversion.py) changes in the force
    ``uv``: bit 1 the vertical (its thrust floor of MIN_THRUST_FRACTION m g), bit 2 the
    horizontal (its tilt limit, on the floored vertical force)."""
    out = 0
    fz = uv[2] + mg
    if not (fz > MIN_THRUST_FRACTION * mg):
        fz = MIN_THRUST_FRACTION * mg
        out |= 1
    if uv[0] * uv[0] + uv[1] * uv[1] > (tan_tilt * fz) ** 2:
        out |= 2
    return out


# ----- the law (contract: control/law.py) ----------------------------------------------------
# cfg:   the tuned MRAC position cfg (three axis configurations, nominal parameters, shaping,
#        tan tilt; the axes' adaptive rates are unused), then
#        [gamma_w, gamma_v, kappa, w_max, v_max, eps, S_E, S_V, Pb0, Pb1], V0 (n_in x n_h)
# icfg:  [n_in, n_hidden]
# state: three MRAC axis states (x_m; k_r, theta stay 0), the reference outputs (3), W
#        ((n_h + 1) x 3), V (n_in x n_h), u_ad = -nu_ad (3)
# work:  xbar, z, sig, dsig, r (3), nu (3), uv (3), Wdot, Vdot
# anti-windup (compile-time switch): no weight step on an allocation-limited tick. Off,
# measured: on, the helical start-up (3 % of samples limited) costs 0.34 -> 0.44 cm; the
# conversion's limits (above) and the hedged attitude model are enough on the steps
HOLD = False
# zero at rest (compile-time switch, issue 18's steps; forward): the hidden neurons output
# tanh(z) - tanh(z0), 0 at rest (no tracking error, no velocity), so that the force the
# network holds at rest is its bias row alone, the tuned MRAC's theta_1. Without it the hidden
# rows learnt in a transient keep a force at rest (W_h . tanh(z0)) that their own law hardly
# moves there (its regressor tanh(z0) - z0 tanh'(z0) = O(z0^3)), left to the bias row to
# integrate away on the slow tail of the bias adaptation (docs/bench.md, "The steps")
ZERO_AT_REST = True
C_G = levels.N_POS_CFG
C_GW, C_GV, C_KAPPA, C_WMAX, C_VMAX, C_EPS, C_SCALE, C_PB = (C_G + k for k in (0, 1, 2, 3, 4, 5,
                                                                           6, 8))
C_V0 = C_PB + 2  # then V's start V0 (n_in x n_h), the e-modification's centre
S_REF = mrac.N_AX_STATE
S_W = S_REF + 3


def sizes(n_in: int, n_h: int) -> dict:
    """Offsets of the state's and work's parts for a network n_in -> n_h -> 3 (the reference
    prefilter's state and work last, control/prefilter.py)."""
    n_w, n_v = (n_h + 1) * 3, n_in * n_h
    s_v = S_W + n_w
    s_u = s_v + n_v
    return {"n_w": n_w, "n_v": n_v, "s_v": s_v, "s_u": s_u,
            "n_state": s_u + 3 + prefilter.N_PF_STATE,
            "n_work": n_in + n_h + (n_h + 1) + n_h + 3 + 3 + 3 + n_w + n_v + prefilter.N_PF_WORK}


@njit(cache=True)
def tick(law, x, ref, out):
    """Baseline + neural adaptive element on x, y, z, weight update, reference models, then
    the conversion block with the tuned tilt limit: out = [U1, q_d, 0, 0, 0]."""
    cfg, st, w = law.cfg, law.state, law.work
    n_in, n_h = law.icfg[0], law.icfg[1]
    n_w, n_v = (n_h + 1) * 3, n_in * n_h
    s_v = S_W + n_w
    s_u = s_v + n_v
    W = st[S_W:s_v].reshape((n_h + 1, 3))
    V = st[s_v:s_u].reshape((n_in, n_h))
    o = 0
    xbar = w[o:o + n_in]
    o += n_in
    z = w[o:o + n_h]
    o += n_h
    sig = w[o:o + n_h + 1]
    o += n_h + 1
    dsig = w[o:o + n_h]
    o += n_h
    r = w[o:o + 3]
    nu = w[o + 3:o + 6]
    uv = w[o + 6:o + 9]
    o += 9
    Wdot = w[o:o + n_w].reshape((n_h + 1, 3))
    Vdot = w[o + n_w:o + n_w + n_v].reshape((n_in, n_h))
    sh = mrac.C_SHAPE
    c_v, c_a, c_j = cfg[sh], cfg[sh + 1], cfg[sh + 2]
    pb0, pb1 = cfg[C_PB], cfg[C_PB + 1]
    se, sv = cfg[C_SCALE], cfg[C_SCALE + 1]
    ref = prefilter.reference(law, x, ref)
    xbar[0] = 1.0
    for i in range(3):  # each input held in [-1, 1]: see docs/nnmrac-lyap.md, "Inputs"
        xbar[1 + i] = min(max((x[i] - ref[REF_P + i]) / se, -1.0), 1.0)
        xbar[4 + i] = min(max(x[3 + i] / sv, -1.0), 1.0)
    forward(W, V, xbar, z, sig, dsig, nu, ZERO_AT_REST)
    for i in range(3):
        c = cfg[mrac.N_CFG * i:mrac.N_CFG * (i + 1)]
        xm = st[mrac.N_STATE * i + mrac.S_XM:mrac.N_STATE * i + mrac.S_XM + 2]
        st[S_REF + i] = xm[0]
        rr = (ref[REF_P + i] + c_v * ref[REF_V + i]
              + c_a * ref[REF_A + i] + c_j * ref[REF_J + i])
        r[i] = pb0 * (x[i] - xm[0]) + pb1 * (x[3 + i] - xm[1])
        uv[i] = c[mrac.C_KX] * (rr - x[i]) - c[mrac.C_KX + 1] * x[3 + i] - nu[i]
        st[s_u + i] = -nu[i]
        mrac.ref_model_step(c, xm, rr)
    # a channel the conversion clips (thrust floor: z; tilt limit: x, y) does not get the
    # force asked for, and its error is not the network's to remove (main-matched's landing
    # asks for more than free fall): its component of r is dropped from the update, which
    # would otherwise wind the weights up onto their bound
    mg = cfg[mrac.N_AX_CFG + P_M] * cfg[mrac.N_AX_CFG + P_G]
    lim = limited(uv, mg, cfg[mrac.C_TAN_TILT])
    if lim & 1:
        r[2] = 0.0
    if lim & 2:
        r[0] = 0.0
        r[1] = 0.0
    if HOLD and out.shape[0] >= CMD_WIDTH and out[CMD_LIMITED] != 0.0:  # allocation limited the
        for i in range(3):  # last command: none of this error is the network's either
            r[i] = 0.0
    h = cfg[mrac.C_H]
    V0 = cfg[C_V0:C_V0 + n_v].reshape((n_in, n_h))
    weight_rates(W, V, V0, xbar, z, sig, dsig, r, cfg[C_KAPPA], Wdot, Vdot, ZERO_AT_REST)
    projected_step(st[S_W:s_v], w[o:o + n_w], cfg[C_GW], h, cfg[C_WMAX], cfg[C_EPS])
    projected_step(st[s_v:s_u], w[o + n_w:o + n_w + n_v], cfg[C_GV], h, cfg[C_VMAX], cfg[C_EPS])
    out[CMD_U1] = convert_thrust_first(uv, ref[REF_YAW], x[2], cfg[mrac.N_AX_CFG:sh],
                                       out[CMD_QD:CMD_QD + 4], cfg[mrac.C_TAN_TILT],
                                       cfg[mrac.C_FMAX])
    out[CMD_U1] = thrust_along_body(out[CMD_U1], out[CMD_QD:CMD_QD + 4], x, cfg[mrac.C_FMAX])
    out[CMD_WD:CMD_WD + 3] = 0.0


@njit(cache=True)
def log_into(law, row):
    """Reference-model outputs, |W|_F, |V|_F, |u_ad|, u_ad (3)."""
    st = law.state
    n_in, n_h = law.icfg[0], law.icfg[1]
    s_v = S_W + (n_h + 1) * 3
    s_u = s_v + n_in * n_h
    for a in range(3):
        row[a] = st[S_REF + a]
    wn = 0.0
    for k in range(S_W, s_v):
        wn += st[k] * st[k]
    vn = 0.0
    for k in range(s_v, s_u):
        vn += st[k] * st[k]
    un = 0.0
    for a in range(3):
        un += st[s_u + a] * st[s_u + a]
        row[6 + a] = st[s_u + a]
    row[3], row[4], row[5] = np.sqrt(wn), np.sqrt(vn), np.sqrt(un)


def initial_V(gains: LyapGains = GAINS) -> np.ndarray:
    """V's seeded random start, N(0, v0_std^2) per entry, scaled onto v_max / 2 if larger
    (all-zero V and W would leave the hidden rows without a drive: sigma - sigma' V^T xbar is
    0 at V = 0 for tanh, and r W^T sigma' is 0 at W = 0)."""
    v = np.random.default_rng(gains.seed).normal(0.0, gains.v0_std, (N_IN, gains.n_hidden))
    n = np.linalg.norm(v)
    return v * min(1.0, 0.5 * gains.v_max / n)


def build(params, dt, x0, networks=None, gains: LyapGains = GAINS) -> Law:
    from . import tuned

    x0 = np.asarray(x0, dtype=float)
    pb = lyapunov_P(tuned.POSITION_MODEL) @ np.array([0.0, 1.0])
    v0 = initial_V(gains).ravel()
    cfg = np.concatenate([tuned.level_cfg(params, dt, "position"),
                          [gains.gamma_w, gains.gamma_v, gains.kappa, gains.w_max, gains.v_max,
                           gains.eps, *gains.scales, *pb], v0])
    n_h = gains.n_hidden
    sz = sizes(N_IN, n_h)
    state = np.concatenate([mrac.level_state(mrac.axis_initial_state, x0[:3]),
                            np.zeros(sz["n_w"]), v0, np.zeros(3), prefilter.state_block()])
    return make_law(LAW_ID, OUT_ATTITUDE, cfg, state, work_size=sz["n_work"], icfg=(N_IN, n_h))


LOG_NAMES = ("ref_x", "ref_y", "ref_z", "W_fro", "V_fro", "u_ad_norm", "u_ad_x", "u_ad_y",
             "u_ad_z")
POSITION_TUNED = LawSpec(
    "nnmrac-lyap", LAW_ID, OUT_ATTITUDE, build, tick, LOG_NAMES, log_into,
    "tuned baseline + single-hidden-layer adaptive element u_ad = -W^T sigma(V^T xbar), "
    "Lyapunov laws with e-modification and projection (Lavretsky & Wise ch. 12)")
