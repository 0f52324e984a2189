"""The conversion block (eq. 44-52): virtual inputs [Ux, Uy, Uz] -> total thrust U1 and q_d.

Derived for quadmrac's convention (q body-to-world, thrust along the third column of R(q)):

    [Ux, Uy, Uz + m g] = U1 f_GE R(q_d) e_z                       (eq. 21-22, re-derived)

so U1 = |[Ux, Uy, Uz + m g]| / f_GE (eq. 44, unchanged). The desired attitude is the tilt that
turns e_z onto n = F/|F| (shortest arc) followed by the heading psi_d about body z:

    q_d = q_tilt (x) [cos(psi_d/2), 0, 0, sin(psi_d/2)],
    q_tilt = [sqrt((1 + n_z)/2), -n_y / sqrt(2 (1 + n_z)), n_x / sqrt(2 (1 + n_z)), 0].

Its components are q0 = a cos(psi/2), q3 = a sin(psi/2) with a = sqrt((1 + n_z)/2), which is
eq. 48 for q0^2 + q3^2 and tends to the paper's eq. 45 (q3 = sin(psi/2)) as the tilt goes to
zero; q1, q2 solve eq. 49 with the signs of our convention. The paper's literal eq. 45-52 is
unit as long as eq. 48's radicand is >= 0, but it is exact for the transposed rotation (its
thrust tilts the wrong way in a physical convention) and its radicand turns negative for
headings near +-180 deg with tilt; this form has neither problem. psi_d is wrapped into
[-pi, pi) so that q0 >= 0, the sign the attitude laws use for the measured quaternion.

Two limits the paper does not state keep the cascade safe (docs/paper-map.md):
- a downward total force (Uz + m g <= 0) has no upright solution: the vertical component is
  limited to at least ``MIN_THRUST_FRACTION`` m g, so the vehicle falls but stays upright;
- the tilt of the commanded thrust is limited to ``MAX_TILT_RAD`` by scaling [Ux, Uy] down.
  Without it a large lateral demand makes |F| (hence U1) large while the attitude loop still
  lags behind, and the vertical thrust shoots the vehicle upward (seen with MRAC on the
  survey before this limit existed).

The tuned profile adds thrust first (:func:`convert_thrust_first`): the vertical force is
limited to the thrust budget ``f_max`` (a fraction of the rotors' maximum, tuned.py) and
keeps priority; the horizontal force gets what the budget leaves, |F_h| <= sqrt(f_max^2 -
F_z^2), and the tilt limit. A lateral demand then never takes the thrust that holds the
altitude (with the 60 deg limit alone, a climb and a large lateral demand together ask for
more than the rotors make, and the allocation takes it from wherever it can).
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit
from ..model.params import P_G, P_JXX, P_JYY, P_JZZ, P_M, QuadrotorParams
from ..model.plant import ground_effect_factor

MIN_THRUST_FRACTION = 0.1
# thrust_along_body keeps at least this fraction of U1 (a vehicle 84 deg or more off its q_d)
ALONG_BODY_FLOOR = 0.1
MAX_TILT_RAD = np.deg2rad(35.0)
TAN_MAX_TILT = float(np.tan(MAX_TILT_RAD))


@njit(cache=True)
def convert(uv, yaw, z, p, q_out):
    """U1 from eq. 44 and q_d (written to ``q_out``) for virtual inputs ``uv`` at altitude z."""
    return convert_limited(uv, yaw, z, p, q_out, TAN_MAX_TILT)


@njit(cache=True)
def convert_limited(uv, yaw, z, p, q_out, tan_max_tilt):
    """:func:`convert` with the tilt limit given as tan(max tilt) (the tuned profile's)."""
    mg = p[P_M] * p[P_G]
    fx, fy = uv[0], uv[1]
    fz = uv[2] + mg
    if not (fz > MIN_THRUST_FRACTION * mg):
        fz = MIN_THRUST_FRACTION * mg
    horizontal = np.sqrt(fx * fx + fy * fy)
    if horizontal > tan_max_tilt * fz:
        scale = tan_max_tilt * fz / horizontal
        fx *= scale
        fy *= scale
    return _thrust_attitude(fx, fy, fz, yaw, z, p, q_out)


@njit(cache=True, inline="always")
def _thrust_attitude(fx, fy, fz, yaw, z, p, q_out):
    """U1 and q_d (into ``q_out``) of the total force [fx, fy, fz] (already limited)."""
    norm = np.sqrt(fx * fx + fy * fy + fz * fz)
    nx, ny, nz = fx / norm, fy / norm, fz / norm
    a = np.sqrt(0.5 * (1.0 + nz))
    t1 = -ny / (2.0 * a)
    t2 = nx / (2.0 * a)
    yaw = yaw - 2.0 * np.pi * np.floor((yaw + np.pi) / (2.0 * np.pi))  # wrap to [-pi, pi)
    c, s = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    # q_tilt (x) q_yaw with q_tilt = [a, t1, t2, 0], q_yaw = [c, 0, 0, s]
    q_out[0] = a * c
    q_out[1] = t1 * c + t2 * s
    q_out[2] = t2 * c - t1 * s
    q_out[3] = a * s
    return norm / ground_effect_factor(z, p)


@njit(cache=True)
def convert_thrust_first(uv, yaw, z, p, q_out, tan_max_tilt, f_max):
    """:func:`convert_limited` with the vertical force first: for ``f_max`` > 0 (a total
    thrust budget [N], out of ground effect) F_z is limited to f_max f_GE(z) and the horizontal
    force to what is left, sqrt((f_max f_GE)^2 - F_z^2), before the tilt limit; ``f_max`` <= 0
    is :func:`convert_limited` exactly."""
    if not (f_max > 0.0):
        return convert_limited(uv, yaw, z, p, q_out, tan_max_tilt)
    budget = f_max * ground_effect_factor(z, p)
    mg = p[P_M] * p[P_G]
    fz = uv[2] + mg
    if not (fz > MIN_THRUST_FRACTION * mg):
        fz = MIN_THRUST_FRACTION * mg
    fz = min(fz, budget)
    h_max = min(tan_max_tilt * fz, np.sqrt(max(budget * budget - fz * fz, 0.0)))
    fx, fy = uv[0], uv[1]
    horizontal = np.sqrt(fx * fx + fy * fy)
    if horizontal > h_max:
        scale = h_max / horizontal
        fx *= scale
        fy *= scale
    return _thrust_attitude(fx, fy, fz, yaw, z, p, q_out)


def conversion(uv, yaw: float, z: float, params: QuadrotorParams | None = None):
    """(U1, q_d) for virtual inputs ``uv`` = [Ux, Uy, Uz] (N), heading ``yaw`` and altitude z."""
    p = (params or QuadrotorParams()).to_array()
    q = np.empty(4)
    u1 = convert(np.ascontiguousarray(uv, dtype=float), float(yaw), float(z), p, q)
    return u1, q


@njit(cache=True)
def body_moments(q, v, p, out):
    """Body moments U = J G(q)^-1 J^-1 V (G = q0 I + [q_v]x), so that q_vec'' follows eq. 27.

    Eq. 27 models each vector component q_i as driven by its own moment V_i, which holds at
    q = identity (G = I, U = V). Since q_vec' = 1/2 G(q) w and J w' = U - Ca w, the moments
    U = J G^-1 J^-1 V give q_vec'' = 1/2 J^-1 V - (rate terms) exactly at zero body rates,
    away from the identity too (e.g. at the helical path's yaw of -0.5 rad); the rate terms
    (drag, G') are left to the feedback. G^-1 = q0 I + q_v q_v^T / q0 - [q_v]x for a unit
    quaternion with q0 > 0.
    """
    jx, jy, jz = p[P_JXX], p[P_JYY], p[P_JZZ]
    w0, w1, w2 = v[0] / jx, v[1] / jy, v[2] / jz
    q0, a, b, c = q[0], q[1], q[2], q[3]
    if q0 < 1e-6:
        q0 = 1e-6
    dot = (a * w0 + b * w1 + c * w2) / q0
    # [q_v]x w = (b w2 - c w1, c w0 - a w2, a w1 - b w0)
    out[0] = jx * (q0 * w0 + a * dot - (b * w2 - c * w1))
    out[1] = jy * (q0 * w1 + b * dot - (c * w0 - a * w2))
    out[2] = jz * (q0 * w2 + c * dot - (a * w1 - b * w0))
    return out


@njit(cache=True)
def thrust_along_body(u1, q_d, x, f_max):
    """The thrust-first conversion's U1 (``f_max`` > 0; else ``u1`` as it is) taken along the
    measured body z axis: U1 (n_d . b3), n_d and b3 the third columns of R(q_d) and of the
    state's R(q) (Lee et al. 2010's f = F . R e3), at least ``ALONG_BODY_FLOOR`` U1.

    Without it U1 = |F| is the thrust for the commanded tilt whatever the vehicle's tilt: a
    vehicle still level under a 60 deg q_d gets 2 F_z upward, the z law answers by lowering
    F_z, the collective and with it the roll/pitch authority of the prioritising allocation
    (max |U2| = l U1) fall, the attitude swings slower and the position law stays at its tilt
    limits: a limit cycle between +-60 deg (issue 18, docs/paper-map.md)."""
    if not (f_max > 0.0):
        return u1
    a0, a1, a2, a3 = q_d[0], q_d[1], q_d[2], q_d[3]
    b0, b1, b2, b3 = x[6], x[7], x[8], x[9]
    c = (4.0 * (a1 * a3 + a0 * a2) * (b1 * b3 + b0 * b2)
         + 4.0 * (a2 * a3 - a0 * a1) * (b2 * b3 - b0 * b1)
         + (a0 * a0 - a1 * a1 - a2 * a2 + a3 * a3) * (b0 * b0 - b1 * b1 - b2 * b2 + b3 * b3))
    return u1 * max(c, ALONG_BODY_FLOOR)
