"""``se3``: geometric tracking on SE(3) (Lee, Leok, McClamroch 2010), the law RotorPy ships.

T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)",
49th IEEE CDC, 2010, pp. 5420-5425 (doi:10.1109/CDC.2010.5717652), in the form of RotorPy 3.0.0's
``rotorpy.controllers.quadrotor_control.SE3Control.update`` (the field's baseline). A
position-level law that writes the thrust and the body moments itself (``OUT_MOMENTS``: no
attitude law follows, allocation (eq. 18) does the rest). Our plant's conventions
(:mod:`quadmrac.model.plant`): z up, q scalar-first body-to-world, thrust along the body z axis,
w body rates, so R = R(q) and b3 = R e3 are RotorPy's ``R`` and ``b3``.

With e_p = p_d - p and e_v = v_d - v (RotorPy writes -kp (p - p_d): the same):

    F_des = m (a_d + Kp e_p + Kd e_v) + m g e3     [+ Cd v_d with ``drag_compensation``, off]
    U1    = F_des . R e3
    b3_d  = F_des / |F_des|,  c1 = [cos psi_d, sin psi_d, 0],
    b2_d  = (b3_d x c1) / |b3_d x c1|,  b1_d = b2_d x b3_d,  R_d = [b1_d b2_d b3_d]
    e_R   = 1/2 vee(R_d^T R - R^T R_d)
    e_w   = w - R^T R_d w_d
    M     = J (-kR e_R - kw e_w) + w x J w         [U2, U3, U4 = M; w x J w: ``gyroscopic``]
                                                   [+ Ca w with ``drag_compensation``, off]

The desired body rate w_d (``feedforward``):

- ``"full"`` (default): w_d = vee(R_d^T dR_d/dt), the exact rate of the frame R_d built above
  along the reference, with dF_des/dt taken as its feedforward part m j_d (+ Cd a_d with the
  drag compensation): the feedback terms' derivative is left out (as in Mellinger & Kumar 2011,
  whose h_w has the reference jerk only). With h_w = db3_d/dt = (dF - (b3_d . dF) b3_d) / |F_des|
  and n = b3_d x c1, dn/dt = h_w x c1 + b3_d x dc1/dt (dc1/dt = psi_dot [-sin psi, cos psi, 0]):

      w_d = [-h_w . b2_d,  h_w . b1_d,  -b1_d . (dn/dt) / |n|]

  The first two are Lee's / Mellinger's formula (with |F_des| where Mellinger has the measured
  thrust: the two agree on the path); the third is exact where Mellinger's psi_dot (e3 . b3_d)
  drops a term in the tilt rate (they agree at zero tilt and for tilt about c1 only).
- ``"rotorpy"``: what RotorPy 3.0.0 does ("this is oversimplified", its comment): w_d = [0, 0,
  psi_dot] compared with w directly (e_w = w - w_d, no transport R^T R_d), no jerk.

Lee's moment has two more feedforward terms, -J (w^ R^T R_d w_d - R^T R_d dw_d/dt); the reference
row carries no snap (dw_d/dt would need it) and RotorPy has neither, so neither is applied.
RotorPy does not compensate drag nor ground effect; neither does this law by default. On our
plant (eq. 17: Cd = 0.2 N s/m, Ca = 0.25 N m s/rad) drag is what the default law's error is
made of: ``drag_compensation`` adds the nominal drag, Cd v_d to F_des (Cd a_d to dF_des/dt) and
Ca w to M (docs/se3.md has the flights with and without).

Gains (``Se3Gains``, in ``cfg``): position Kp = diag(13, 13, 30) [1/s^2], Kd = diag(8, 8, 18)
[1/s], twice RotorPy's ``SE3Control`` defaults kp_pos = [6.5, 6.5, 15], kd_pos = [4, 4, 9]
(per unit mass: F = m (...)); attitude kR = 544 [1/s^2], kw = 46.64 [1/s] per unit inertia
(M = J (...), the same on the three body axes unless given per axis): RotorPy's ``kp_att`` /
``kd_att`` of its AscTec Hummingbird
(``rotorpy/vehicles/hummingbird_params.py``, 0.5 kg, the closest of its vehicles to Table 1's
0.468 kg; ``SE3Control`` falls back to 310 / 57 when ``quad_params`` has no such keys). m, g
and J are the nominal parameters (Table 1). The law runs at the scenario's position rate.

Logged: e_R (3), e_w (3), w_d (3) and U1 at the last tick (``FlightLog.adaptive``).
See docs/se3.md for the measured flights and tests/control/test_se3.py for the comparison with RotorPy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numba_cache import njit
from ..model.quaternion import matrix_into as quat_matrix  # R(q), row major

from .law import (OUT_MOMENTS, REF_A, REF_J, REF_P, REF_V, REF_YAW, REF_YAW_RATE, Law, LawSpec,
                  make_law)

SE3_ID = 20
FEEDFORWARD_MODES = ("rotorpy", "full")

# cfg layout
C_M, C_G, C_J, C_KP, C_KD, C_KR, C_KW, C_FF, C_DRAG, C_CD, C_CA, C_GYRO = (0, 1, 2, 5, 8, 11, 14,
                                                                        17, 18, 19, 22, 25)
N_CFG = 26
# state (what log_into reads): e_R, e_w, w_d, U1
S_ER, S_EW, S_WD, S_U1 = 0, 3, 6, 9
N_STATE = 10
# work: R (9, row major), R_d (9, row major), F, dF (3 each)
W_R, W_RD, W_F, W_DF = 0, 9, 18, 21
N_WORK = 24

LOG_NAMES = ("eR_x", "eR_y", "eR_z", "ew_x", "ew_y", "ew_z", "wd_x", "wd_y", "wd_z", "thrust")


@dataclass(frozen=True)
class Se3Gains:
    """Gains and switches of the SE(3) law (defaults: the module docstring's, with sources)."""

    kp: tuple = (13.0, 13.0, 30.0)  # [1/s^2], 2 x RotorPy's kp_pos default
    kd: tuple = (8.0, 8.0, 18.0)  # [1/s], 2 x RotorPy's kd_pos default
    kr: float | tuple = 544.0  # [1/s^2] per unit inertia (or 3 values, body x, y, z), RotorPy
    kw: float | tuple = 46.64  # [1/s] per unit inertia (or 3), RotorPy hummingbird kp/kd_att
    feedforward: str = "full"  # "full" (jerk + yaw rate, Lee) or "rotorpy" (w_d = [0, 0, psi_dot])
    drag_compensation: bool = False  # + Cd v_d in F_des, + Ca w in M (nominal); RotorPy has none
    gyroscopic: bool = True  # + w x J w in M (RotorPy has it)

    def __post_init__(self) -> None:
        if self.feedforward not in FEEDFORWARD_MODES:
            raise ValueError(f"se3 feedforward must be one of {', '.join(FEEDFORWARD_MODES)}, "
                             f"got {self.feedforward!r}")
        for name in ("kp", "kd", "kr", "kw"):
            if np.size(getattr(self, name)) not in ((1, 3) if name in ("kr", "kw") else (3,)):
                raise ValueError(f"se3 {name} must have 3 values (x, y, z)"
                                 + (" or one" if name in ("kr", "kw") else ""))


def config(params, gains: Se3Gains = Se3Gains()) -> np.ndarray:
    """The flat cfg of the law for nominal parameters ``params`` (QuadrotorParams)."""
    cfg = np.zeros(N_CFG)
    cfg[C_M], cfg[C_G] = params.m, params.g
    cfg[C_J:C_J + 3] = params.Jxx, params.Jyy, params.Jzz
    cfg[C_KP:C_KP + 3] = gains.kp
    cfg[C_KD:C_KD + 3] = gains.kd
    cfg[C_KR:C_KR + 3] = gains.kr
    cfg[C_KW:C_KW + 3] = gains.kw
    cfg[C_FF] = FEEDFORWARD_MODES.index(gains.feedforward)
    cfg[C_DRAG] = 1.0 if gains.drag_compensation else 0.0
    cfg[C_CD:C_CD + 3] = params.Cdx, params.Cdy, params.Cdz
    cfg[C_CA:C_CA + 3] = params.Cap, params.Caq, params.Car
    cfg[C_GYRO] = 1.0 if gains.gyroscopic else 0.0
    return cfg


@njit(cache=True)
def rotation_matrix(x, r):
    """R(q) (body to world, row major into ``r`` (9)) of the state's unit quaternion."""
    quat_matrix(x[6], x[7], x[8], x[9], r)


@njit(cache=True)
def _col_dot(a, i, b, j):
    """(column i of a) . (column j of b), both 3 x 3 row major."""
    return a[i] * b[j] + a[3 + i] * b[3 + j] + a[6 + i] * b[6 + j]


@njit(cache=True, inline="always")
def desired_frame(f, yaw, rd):
    """R_d (row major into ``rd``) of a desired force f and yaw: b3 = f / |f|,
    b2 = b3 x c1 / |b3 x c1| (c1 = [cos yaw, sin yaw, 0]), b1 = b2 x b3. Returns
    (|f|, |b3 x c1|, cos yaw, sin yaw) for :func:`desired_rates`."""
    fn = np.sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2])
    b3x, b3y, b3z = f[0] / fn, f[1] / fn, f[2] / fn
    cy, sy = np.cos(yaw), np.sin(yaw)
    nx, ny, nz = -b3z * sy, b3z * cy, b3x * sy - b3y * cy  # b3 x [cy, sy, 0]
    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
    b2x, b2y, b2z = nx / nn, ny / nn, nz / nn
    rd[0], rd[3], rd[6] = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    rd[1], rd[4], rd[7] = b2x, b2y, b2z
    rd[2], rd[5], rd[8] = b3x, b3y, b3z
    return fn, nn, cy, sy


@njit(cache=True, inline="always")
def desired_rates(rd, fn, nn, cy, sy, df, yaw_rate):
    """The body rates of R_d (:func:`desired_frame`) when the desired force changes at df and
    the yaw at yaw_rate: db3 = h = (df - (b3.df) b3) / |f|, dn = h x c1 + b3 x dc1."""
    b1x, b1y, b1z = rd[0], rd[3], rd[6]
    b2x, b2y, b2z = rd[1], rd[4], rd[7]
    b3x, b3y, b3z = rd[2], rd[5], rd[8]
    s = b3x * df[0] + b3y * df[1] + b3z * df[2]
    hx, hy, hz = (df[0] - s * b3x) / fn, (df[1] - s * b3y) / fn, (df[2] - s * b3z) / fn
    dcx, dcy = -yaw_rate * sy, yaw_rate * cy
    dnx = -hz * sy - b3z * dcy
    dny = hz * cy + b3z * dcx
    dnz = hx * sy - hy * cy + b3x * dcy - b3y * dcx
    return (-(hx * b2x + hy * b2y + hz * b2z), hx * b1x + hy * b1y + hz * b1z,
            -(b1x * dnx + b1y * dny + b1z * dnz) / nn)


@njit(cache=True, inline="always")
def attitude_error(rd, r, er):
    """e_R = 1/2 vee(A - A^T), A = R_d^T R, A_ij = (R_d e_i) . (R e_j), into ``er``."""
    er[0] = 0.5 * (_col_dot(rd, 2, r, 1) - _col_dot(rd, 1, r, 2))
    er[1] = 0.5 * (_col_dot(rd, 0, r, 2) - _col_dot(rd, 2, r, 0))
    er[2] = 0.5 * (_col_dot(rd, 1, r, 0) - _col_dot(rd, 0, r, 1))


@njit(cache=True)
def tick(law, x, ref, out):
    """One SE(3) update (module docstring): out[0:4] = [U1, M]."""
    cfg, st, wk = law.cfg, law.state, law.work
    r, rd, f, df = wk[W_R:W_R + 9], wk[W_RD:W_RD + 9], wk[W_F:W_F + 3], wk[W_DF:W_DF + 3]
    m = cfg[C_M]
    drag = cfg[C_DRAG] != 0.0
    for i in range(3):
        f[i] = m * (ref[REF_A + i] + cfg[C_KP + i] * (ref[REF_P + i] - x[i])
                    + cfg[C_KD + i] * (ref[REF_V + i] - x[3 + i]))
        df[i] = m * ref[REF_J + i]
        if drag:
            f[i] += cfg[C_CD + i] * ref[REF_V + i]
            df[i] += cfg[C_CD + i] * ref[REF_A + i]
    f[2] += m * cfg[C_G]
    rotation_matrix(x, r)
    u1 = f[0] * r[2] + f[1] * r[5] + f[2] * r[8]

    fn, nn, cy, sy = desired_frame(f, ref[REF_YAW], rd)
    attitude_error(rd, r, st[S_ER:S_ER + 3])

    # desired body rates and e_w
    yaw_rate = ref[REF_YAW_RATE]
    if cfg[C_FF] == 0.0:  # RotorPy: w_d = [0, 0, psi_dot], e_w = w - w_d
        st[S_WD], st[S_WD + 1], st[S_WD + 2] = 0.0, 0.0, yaw_rate
        for i in range(3):
            st[S_EW + i] = x[10 + i] - st[S_WD + i]
    else:  # exact rate of R_d with dF = m j_d (+ Cd a_d)
        wd0, wd1, wd2 = desired_rates(rd, fn, nn, cy, sy, df, yaw_rate)
        st[S_WD], st[S_WD + 1], st[S_WD + 2] = wd0, wd1, wd2
        # R^T R_d w_d: (R^T R_d)_ij = (R e_i) . (R_d e_j)
        for i in range(3):
            t = (_col_dot(r, i, rd, 0) * wd0 + _col_dot(r, i, rd, 1) * wd1
                 + _col_dot(r, i, rd, 2) * wd2)
            st[S_EW + i] = x[10 + i] - t

    out[0] = u1
    for i in range(3):
        out[1 + i] = cfg[C_J + i] * (-cfg[C_KR + i] * st[S_ER + i] - cfg[C_KW + i] * st[S_EW + i])
    jx, jy, jz = cfg[C_J], cfg[C_J + 1], cfg[C_J + 2]
    wx, wy, wz = x[10], x[11], x[12]
    if cfg[C_GYRO] != 0.0:  # + w x J w
        out[1] += wy * jz * wz - wz * jy * wy
        out[2] += wz * jx * wx - wx * jz * wz
        out[3] += wx * jy * wy - wy * jx * wx
    if drag:  # + Ca w: the plant's rotational drag (eq. 17)
        for i in range(3):
            out[1 + i] += cfg[C_CA + i] * x[10 + i]
    st[S_U1] = u1


@njit(cache=True)
def log_into(law, row):
    for i in range(N_STATE):
        row[i] = law.state[i]


def spec(gains: Se3Gains = Se3Gains(), name: str = "se3",
         description: str | None = None, output: int = OUT_MOMENTS) -> LawSpec:
    """A LawSpec of this law with other gains or switches (same tick and id: they are in cfg),
    e.g. ``spec(Se3Gains(drag_compensation=True), "se3-drag")``; ``output``: OUT_MOMENTS
    (eq. 18 follows) or OUT_MOMENTS_PRIORITISED (the prioritising allocation follows)."""

    def build(params, dt, x0, networks=None) -> Law:
        return make_law(SE3_ID, output, config(params, gains), np.zeros(N_STATE),
                        work_size=N_WORK)

    if description is None:
        description = ("geometric SE(3) tracking (Lee, Leok, McClamroch 2010; RotorPy's "
                       f"SE3Control), {gains.feedforward} feedforward"
                       + (", drag compensation" if gains.drag_compensation else ""))
    return LawSpec(name, SE3_ID, output, build, tick, LOG_NAMES, log_into, description)


SE3 = spec()
#: RotorPy 3.0.0's law exactly (w_d = [0, 0, psi_dot], no jerk), RotorPy's gains (544 / 46.64 on
#: yaw too: it flips under sin(3t) N on this vehicle, see docs/se3.md).
SE3_ROTORPY = spec(Se3Gains(feedforward="rotorpy"), name="se3-rotorpy")
