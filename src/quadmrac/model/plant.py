"""The quadrotor plant: eq. 17 ("paper") and the full rigid body, eq. 9-10 ("rigid_body").

State ``x = [p(3), v(3), q(4), w(3)]``: world position and velocity (z up), the body-to-world
unit quaternion (scalar first, Hamilton), body rates. SI units.

Rotors (what eq. 18 implies). With U2 = b l (W1^2 - W2^2 - W3^2 + W4^2),
U3 = b l (W1^2 + W2^2 - W3^2 - W4^2) and U4 = d (-W1^2 + W2^2 - W3^2 + W4^2) (the inverse of
eq. 18), rotor i sits at body (x, y):

    rotor 1: (-l, +l)   spins +z (counter-clockwise seen from above)
    rotor 2: (-l, -l)   spins -z (clockwise)
    rotor 3: (+l, -l)   spins +z
    rotor 4: (+l, +l)   spins -z

so that l is the moment arm about both body axes, a rotor spinning about +z pushes the body
about -z (reaction torque -d W^2), and the rotors' net angular momentum along body z is
J_p (W1 - W2 + W3 - W4) = -J_p Omega_r with the paper's Omega_r of eq. 19.

U = [U1..U4] are the thrust and moments the rotors make out of ground effect (U = M W^2).
Ground effect multiplies all four by f_GE(z) (eq. 16, 17a-f). The allocation inverts M only;
the conversion block divides U1 by f_GE (eq. 44), so eq. 18's extra 1/f_GE is not applied twice
(see docs/paper-map.md).

The numerical core is compiled with Numba and reads the flat parameter array of
:mod:`quadmrac.model.params`, so parameters may change from one step to the next.
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit
from .params import (
    P_B, P_CAP, P_CAQ, P_CAR, P_CDX, P_CDY, P_CDZ, P_D, P_DRAG, P_G, P_GAMMA,
    P_GROUND_EFFECT, P_JP, P_JXX, P_JYY, P_JZZ, P_L, P_M, P_MODEL, P_R, P_WMAX,
    QuadrotorParams,
)

N_STATE = 13
_ZERO3 = np.zeros(3)


def hover_state(position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> np.ndarray:
    """A state at rest at ``position`` with heading ``yaw``."""
    x = np.zeros(N_STATE)
    x[0:3] = position
    x[6] = np.cos(yaw / 2)
    x[9] = np.sin(yaw / 2)
    return x


# The kernels a plant step runs (derivative_into, rk4_step_into) are compiled without Numba's
# runtime (NRT): no reference counting of the arrays and rows they are handed or slice, which
# cost most of a step (measured: docs/design-changes.md, "The plant step without Numba's
# runtime"). Such a function must not allocate an array and must never return one (its
# callers, compiled with the runtime, would free it twice): they write into ``out`` and return
# nothing; _derivative and _rk4_step are the same with ``out`` returned, for Python.
kernel = njit(cache=True, _nrt=False)


@kernel
def ground_effect_factor(z, p):
    """f_GE(z) of eq. 15: 1 / (1 - gamma (R / 4z)^2) for 0.5 R <= z <= 6 R, else 1."""
    if p[P_GROUND_EFFECT] == 0.0:
        return 1.0
    r = p[P_R]
    if z < 0.5 * r or z > 6.0 * r:
        return 1.0
    k = r / (4.0 * z)
    return 1.0 / (1.0 - p[P_GAMMA] * k * k)


@kernel
def controls_from_rotor_speeds(w, p, out):
    """U = M W^2 (out of ground effect): the forward map of the rotors, inverse of eq. 18."""
    b, l, d = p[P_B], p[P_L], p[P_D]
    s1, s2, s3, s4 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
    out[0] = b * (s1 + s2 + s3 + s4)
    out[1] = b * l * (s1 - s2 - s3 + s4)
    out[2] = b * l * (s1 + s2 - s3 - s4)
    out[3] = d * (-s1 + s2 - s3 + s4)


@kernel
def rotor_speeds_from_controls(u, p, out):
    """Allocation, eq. 18 without its 1/f_GE: W_i^2 from U, then W_i limited to [0, W_max]."""
    b, l, d, wmax = p[P_B], p[P_L], p[P_D], p[P_WMAX]
    a1 = u[0] / (4.0 * b)
    a2 = u[1] / (4.0 * b * l)
    a3 = u[2] / (4.0 * b * l)
    a4 = u[3] / (4.0 * d)
    s = (a1 + a2 + a3 - a4, a1 - a2 + a3 + a4, a1 - a2 - a3 - a4, a1 + a2 - a3 + a4)
    for i in range(4):
        si = s[i]
        if not (si > 0.0):  # negative or NaN radicand: the rotor stops
            out[i] = 0.0
        else:
            wi = np.sqrt(si)
            out[i] = wi if wi < wmax else wmax


@kernel
def derivative_into(x, w_rotor, p, force, torque, out):
    """dx/dt of eq. 1-20 (or the rigid body, P_MODEL = 1) into ``out``."""
    m, g = p[P_M], p[P_G]
    jxx, jyy, jzz = p[P_JXX], p[P_JYY], p[P_JZZ]
    drag = p[P_DRAG]
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    vx, vy, vz = x[3], x[4], x[5]

    b, l, d = p[P_B], p[P_L], p[P_D]
    s1, s2, s3, s4 = w_rotor[0] ** 2, w_rotor[1] ** 2, w_rotor[2] ** 2, w_rotor[3] ** 2
    f = ground_effect_factor(x[2], p)
    thrust = f * b * (s1 + s2 + s3 + s4)
    mx = f * b * l * (s1 - s2 - s3 + s4)
    my = f * b * l * (s1 + s2 - s3 - s4)
    mz = f * d * (-s1 + s2 - s3 + s4)

    # thrust direction: third column of R(q) (body to world)
    ex = 2.0 * (q1 * q3 + q0 * q2)
    ey = 2.0 * (q2 * q3 - q0 * q1)
    ez = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    ax = (thrust * ex + force[0] - drag * p[P_CDX] * vx) / m
    ay = (thrust * ey + force[1] - drag * p[P_CDY] * vy) / m
    az = (thrust * ez + force[2] - drag * p[P_CDZ] * vz) / m - g

    tx = mx + torque[0] - drag * p[P_CAP] * wx
    ty = my + torque[1] - drag * p[P_CAQ] * wy
    tz = mz + torque[2] - drag * p[P_CAR] * wz
    if p[P_MODEL] == 1.0:  # rigid body: - w x (J w) - w x h_rotors
        hz = p[P_JP] * (w_rotor[0] - w_rotor[1] + w_rotor[2] - w_rotor[3])
        tx -= wy * (jzz * wz + hz) - wz * jyy * wy
        ty -= wz * jxx * wx - wx * (jzz * wz + hz)
        tz -= wx * jyy * wy - wy * jxx * wx

    if x[2] <= 0.0 and vz <= 0.0 and az <= 0.0:  # resting on the ground
        for i in range(N_STATE):
            out[i] = 0.0
        return

    out[0], out[1], out[2] = vx, vy, vz
    out[3], out[4], out[5] = ax, ay, az
    out[6] = 0.5 * (-q1 * wx - q2 * wy - q3 * wz)
    out[7] = 0.5 * (q0 * wx + q2 * wz - q3 * wy)
    out[8] = 0.5 * (q0 * wy + q3 * wx - q1 * wz)
    out[9] = 0.5 * (q0 * wz + q1 * wy - q2 * wx)
    out[10] = tx / jxx
    out[11] = ty / jyy
    out[12] = tz / jzz


@njit(cache=True)
def _derivative(x, w_rotor, p, force, torque, out):
    derivative_into(x, w_rotor, p, force, torque, out)
    return out


@njit(cache=True)
def _rk4_step(x, w_rotor, p, dt, force, torque, out):
    """One RK4 step with rotor speeds, parameters and external force/torque held (for Python:
    allocates its scratch space and returns ``out``; compiled callers use rk4_step_into)."""
    rk4_step_into(x, w_rotor, p, dt, force, torque, out, np.empty((5, N_STATE)))
    return out


@kernel
def rk4_step_into(x, w_rotor, p, dt, force, torque, out, work):
    """One RK4 step from x into ``out`` (scratch space ``work``, (5, 13)), the quaternion
    renormalised and the ground contact applied: what the flight loop runs every plant step."""
    k1, k2, k3, k4, tmp = work[0], work[1], work[2], work[3], work[4]
    derivative_into(x, w_rotor, p, force, torque, k1)
    for i in range(N_STATE):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    derivative_into(tmp, w_rotor, p, force, torque, k2)
    for i in range(N_STATE):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    derivative_into(tmp, w_rotor, p, force, torque, k3)
    for i in range(N_STATE):
        tmp[i] = x[i] + dt * k3[i]
    derivative_into(tmp, w_rotor, p, force, torque, k4)
    for i in range(N_STATE):
        out[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = np.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    for i in range(6, 10):
        out[i] /= n
    if out[2] < 0.0:  # touch-down: the ground stops the vehicle (inelastic contact)
        out[2] = 0.0
        for i in (3, 4, 5, 10, 11, 12):
            out[i] = 0.0


@njit(cache=True)
def _rk4_batch(x, w_rotor, p, dt, force, torque, out):
    work = np.empty((5, N_STATE))
    for k in range(x.shape[0]):
        rk4_step_into(x[k], w_rotor[k], p[k], dt, force[k], torque[k], out[k], work)
    return out


def _vec(a, n, name):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    return a


class Quadrotor:
    """The plant for one parameter set. ``step`` and ``derivative`` take a state and rotor speeds.

    ``params`` may be overridden per call with a flat parameter array (for schedules), and a
    world-frame ``force`` [N] and body-frame ``torque`` [N m] can be added.
    """

    def __init__(self, params: QuadrotorParams | None = None, **overrides):
        params = params or QuadrotorParams()
        self.params = params.with_(**overrides) if overrides else params
        self.p = self.params.to_array()

    def _p(self, p):
        return self.p if p is None else _vec(p, self.p.size, "params")

    def derivative(self, x, rotor_speeds, params=None, force=None, torque=None):
        out = np.empty(N_STATE)
        return _derivative(
            _vec(x, N_STATE, "state"), _vec(rotor_speeds, 4, "rotor_speeds"), self._p(params),
            _ZERO3 if force is None else _vec(force, 3, "force"),
            _ZERO3 if torque is None else _vec(torque, 3, "torque"), out,
        )

    def step(self, x, rotor_speeds, dt, params=None, force=None, torque=None):
        """RK4 step of length ``dt`` [s], quaternion renormalised, ground contact enforced."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        out = np.empty(N_STATE)
        return _rk4_step(
            _vec(x, N_STATE, "state"), _vec(rotor_speeds, 4, "rotor_speeds"), self._p(params),
            float(dt), _ZERO3 if force is None else _vec(force, 3, "force"),
            _ZERO3 if torque is None else _vec(torque, 3, "torque"), out,
        )

    def step_batch(self, x, rotor_speeds, dt, params=None, force=None, torque=None):
        """RK4 step for N vehicles at once: arrays with a leading axis of length N."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        n = x.shape[0]
        w = np.ascontiguousarray(rotor_speeds, dtype=np.float64)
        p = np.broadcast_to(self.p if params is None else params, (n, self.p.size))
        f = np.zeros((n, 3)) if force is None else np.broadcast_to(force, (n, 3))
        t = np.zeros((n, 3)) if torque is None else np.broadcast_to(torque, (n, 3))
        out = np.empty_like(x)
        return _rk4_batch(x, w, np.ascontiguousarray(p), float(dt),
                          np.ascontiguousarray(f, dtype=np.float64),
                          np.ascontiguousarray(t, dtype=np.float64), out)

    def allocate(self, u, params=None):
        """Rotor speeds [rad/s] for U = [U1..U4], limited to [0, W_max] (eq. 18)."""
        out = np.empty(4)
        rotor_speeds_from_controls(_vec(u, 4, "U"), self._p(params), out)
        return out

    def controls(self, rotor_speeds, params=None):
        """[U1..U4] that rotor speeds make out of ground effect (eq. 16 with f_GE = 1)."""
        out = np.empty(4)
        controls_from_rotor_speeds(_vec(rotor_speeds, 4, "rotor_speeds"), self._p(params), out)
        return out

    def ground_effect(self, z: float, params=None) -> float:
        return ground_effect_factor(float(z), self._p(params))

    def applied(self, rotor_speeds, z: float, params=None):
        """[thrust, Mx, My, Mz] the rotors really apply at altitude z: f_GE(z) M W^2."""
        return self.controls(rotor_speeds, params) * self.ground_effect(z, params)
