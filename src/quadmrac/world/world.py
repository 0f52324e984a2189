"""The world step: what acts on the vehicle at each plant step, as a compiled function of time
and state, evaluated inside the flight loop.

:func:`world_step` writes, for time t and plant state x, the true plant parameters p(t) (the
matched-uncertainty schedule of section IV-C changes inertia and drags with time), the
world-frame disturbance force [N] and the body-frame disturbance torque [N m]. They are held
over the RK4 step [t, t + dt), as the time-only disturbances always were.

Disturbances are rows of a component table (:data:`N_COLS` columns)::

    [kind, target, on_x, on_y, on_z, a, b, c]

kind :data:`SINE` (a sin(b t + c)), :data:`STEP` (a from t >= b on), :data:`BIAS` (a), or
:data:`NONE` (padding, so that vehicles of a batch with fewer components share one table
shape); target 0 = force, 1 = torque; on_* = 1 for the axes it acts on.

The realistic world of issue 12 (world/environment.py) is the ``wind`` table and the flat
``env`` array (layout below): the world step adds the wind's drag force Cd v_wind and the
payload's mass and inertia change; :func:`world_rotors` (rotor faults) and
:func:`world_measure` (sensors, with the delay line ``buf`` the loop fills) are the two steps
the loop gained for them.

The parameter schedule is ``[active, inertia_factor, drag_rate, rot_drag_rate, start]``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .. import budget
from ..model.plant import kernel
from ..model.params import (P_CAP, P_CAQ, P_CAR, P_CDX, P_CDY, P_CDZ, P_DRAG, P_JXX, P_JYY,
                            P_JZZ, P_M)

NONE, SINE, STEP, BIAS = -1, 0, 1, 2
KINDS = {"sine": SINE, "step": STEP, "bias": BIAS}
TARGET_FORCE, TARGET_TORQUE = 0, 1
N_COLS = 8
N_SCHED = 5

# World.env: the realistic world of issue 12 (world/environment.py), flat:
# [wind on, wind dt] [4 x (fault type, effectiveness, stuck speed, start)]
# [payload on, time, dm, dJxx, dJyy, dJzz] [sensors on, sigma p, v, attitude, rates,
# delay steps, (unused: the seed travels as an integer, World.seed)]
E_WIND, E_WIND_DT, E_FAULT, E_PAYLOAD, E_SENS = 0, 1, 2, 18, 24
N_ENV = 31
F_NONE, F_LOSS, F_STUCK, F_DEAD = 0, 1, 2, 3


class World(NamedTuple):
    """The arrays of one flight's world: nominal (true, at t = 0) parameters, the parameter
    schedule, the disturbance component table (at least one row), ``now``: what acts over
    the current plant step, [p (as p0), force (3), torque (3)], written by the world step;
    ``wind``: world-frame wind velocity every ``env[E_WIND_DT]`` s (one zero row: no wind);
    ``env``: faults, payload and sensors (:data:`N_ENV`, layout above); ``buf``: the
    sensors' delay line of true states (delay steps + 1, 13); ``seed``: (1,) int64, the seed of
    the sensors' noise stream (:func:`sensor_seed`: never through a float).

    ``now`` is an array handed in rather than made inside the loop: the plant step reads its
    parameters, force and torque from an argument array, never written between world steps,
    and the batch kernel (whose arguments Numba marks noalias) then keeps them in registers
    across the four RK4 stages (a quarter of a vehicle-step faster; benchmarks/README.md)."""

    p0: np.ndarray
    sched: np.ndarray
    table: np.ndarray
    now: np.ndarray
    wind: np.ndarray
    env: np.ndarray
    buf: np.ndarray
    seed: np.ndarray


def sensor_seed(seed: int) -> int:
    """The seed of the sensors' noise stream for a scenario's integer ``seed``. Numba's
    generator (Mersenne Twister) takes a 32-bit seed: below 2^32 the seed itself, above it
    the seed's 64 bits (mod 2^64) mixed down to 32 by SplitMix64's finaliser, so that seeds
    that differ in any bit (2^62 + 1 and 2^62 + 2) give different noise; two seeds above 2^32
    share a stream with probability 2^-32."""
    seed = int(seed)
    if 0 <= seed < 2**32:
        return seed
    z = seed % 2**64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) % 2**64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) % 2**64
    return (z ^ (z >> 31)) & 0xFFFFFFFF


def env_array(env=None, seed: int = 0, dt: float = 0.001) -> np.ndarray:
    """World.env for an :class:`~quadmrac.world.environment.Environment` (or None). ``seed``
    is not stored here (a float array): :func:`make_world` takes it."""
    from .environment import FAULT_TYPES, WIND_DT

    e = np.zeros(N_ENV)
    e[E_WIND_DT] = WIND_DT
    if env is None:
        return e
    e[E_WIND] = 1.0 if env.wind is not None else 0.0
    for f in env.faults:
        c = E_FAULT + 4 * (f.rotor - 1)
        e[c:c + 4] = FAULT_TYPES[f.type], f.effectiveness, f.speed_rad_s, f.start_s
    if env.payload is not None:
        e[E_PAYLOAD:E_PAYLOAD + 6] = (1.0, env.payload.time_s, env.payload.mass_kg,
                                      *env.payload.inertia_kg_m2)
    if env.sensors is not None:
        sn = env.sensors
        delay = round(sn.delay_s / dt)
        if abs(delay * dt - sn.delay_s) > 1e-9:
            raise ValueError(f"sensors.delay_s must be a whole number of plant steps "
                             f"dt = {dt:g} s, got {sn.delay_s!r}")
        e[E_SENS:E_SENS + 6] = (1.0, sn.position_sigma_m, sn.velocity_sigma_m_s,
                                sn.attitude_sigma_rad, sn.rate_sigma_rad_s, delay)
    return e


def make_world(p0, uncertainty=None, disturbance=None, n_rows: int | None = None,
               wind=None, env=None, seed: int = 0) -> World:
    """A :class:`World` from a parameter array, an optional
    :class:`~quadmrac.world.disturbances.ParameterSchedule`, an optional
    :class:`~quadmrac.world.disturbances.Disturbance` (``n_rows``: pad the table to this
    size), a wind table (:func:`~quadmrac.world.environment.wind_table`) and an
    :func:`env_array`; ``seed``: the scenario's integer seed (the sensors' stream)."""
    sched = np.zeros(N_SCHED)
    if uncertainty is not None:
        sched[0] = 1.0
        sched[1:] = uncertainty.as_array()
    rows = [] if disturbance is None else [component_row(c) for c in disturbance.components]
    n = max(len(rows), 1) if n_rows is None else n_rows
    if len(rows) > n:
        raise ValueError(f"the disturbance has {len(rows)} components, more than {n} rows")
    table = np.zeros((n, N_COLS))
    table[:, 0] = NONE
    if rows:
        table[:len(rows)] = rows
    p0 = np.ascontiguousarray(p0, dtype=float).copy()
    wind = np.zeros((1, 3)) if wind is None else np.ascontiguousarray(wind, dtype=float)
    env = env_array() if env is None else np.ascontiguousarray(env, dtype=float)
    budget.check(f"sensors.delay_s ({env[E_SENS + 5]:.3g} plant steps of delay line)",
                 8 * 13 * (env[E_SENS + 5] + 1), hint="delay the sensors less")
    buf = np.zeros((int(env[E_SENS + 5]) + 1, 13))
    return World(p0, sched, table, np.concatenate([p0, np.zeros(6)]), wind, env, buf,
                 np.array([sensor_seed(seed)], dtype=np.int64))


def component_row(c) -> np.ndarray:
    """The table row of one Sine, Step or Bias component."""
    from .disturbances import AXES

    row = np.zeros(N_COLS)
    name = type(c).__name__.lower()
    row[0] = KINDS[name]
    row[1] = TARGET_FORCE if c.target == "force" else TARGET_TORQUE
    for a in c.axes:
        row[2 + AXES.index(a)] = 1.0
    if name == "sine":
        row[5:8] = c.amplitude, c.frequency_rad_s, c.phase
    elif name == "step":
        row[5:7] = c.amplitude, c.time
    else:
        row[5] = c.value
    return row


@kernel
def world_params(p0, sched, t, p, env=None):
    """The true parameters at time t into ``p`` (section IV-C schedule when active, and a
    payload change from its time on)."""
    for i in range(p0.shape[0]):  # an element loop: cheaper than p[:] = p0 here
        p[i] = p0[i]
    if env is not None and env[E_PAYLOAD] != 0.0 and t >= env[E_PAYLOAD + 1]:
        p[P_M] = p0[P_M] + env[E_PAYLOAD + 2]
        p[P_JXX] = p0[P_JXX] + env[E_PAYLOAD + 3]
        p[P_JYY] = p0[P_JYY] + env[E_PAYLOAD + 4]
        p[P_JZZ] = p0[P_JZZ] + env[E_PAYLOAD + 5]
    if sched[0] == 0.0:
        return
    on = t >= sched[4]
    dt = t - sched[4] if on else 0.0
    kj = sched[1] if on else 1.0
    kd = 1.0 + sched[2] * dt
    ka = 1.0 + sched[3] * dt
    p[P_JXX] *= kj
    p[P_JYY] *= kj
    p[P_JZZ] *= kj
    p[P_CDX] = p0[P_CDX] * kd
    p[P_CDY] = p0[P_CDY] * kd
    p[P_CDZ] = p0[P_CDZ] * kd
    p[P_CAP] = p0[P_CAP] * ka
    p[P_CAQ] = p0[P_CAQ] * ka
    p[P_CAR] = p0[P_CAR] * ka


@kernel
def world_step(world, t, x, p, force, torque):
    """Parameters, force and torque acting over the plant step starting at time t in state x."""
    world_params(world.p0, world.sched, t, p, world.env)
    for a in range(3):
        force[a] = 0.0
        torque[a] = 0.0
    tab = world.table
    for r in range(tab.shape[0]):
        kind = tab[r, 0]
        if kind == SINE:
            v = tab[r, 5] * np.sin(tab[r, 6] * t + tab[r, 7])
        elif kind == STEP:
            v = tab[r, 5] if t >= tab[r, 6] else 0.0
        elif kind == BIAS:
            v = tab[r, 5]
        else:
            continue
        for a in range(3):
            if tab[r, 2 + a] != 0.0:
                if tab[r, 1] == TARGET_FORCE:
                    force[a] += v
                else:
                    torque[a] += v
    if world.env[E_WIND] != 0.0:  # drag on air-relative velocity: + Cd v_wind
        wt = world.wind
        u = t / world.env[E_WIND_DT]
        i = min(int(u), wt.shape[0] - 2)
        fr = min(u - i, 1.0)
        for a in range(3):
            vw = wt[i, a] + fr * (wt[i + 1, a] - wt[i, a])
            force[a] += p[P_DRAG] * p[P_CDX + a] * vw


@kernel
def world_rotors(world, t, w, out):
    """The rotor speeds the plant sees for commanded ``w`` at time t under the faults of
    ``world.env``: a rotor with effectiveness e makes e times its thrust and torque (its speed
    scaled by sqrt(e)), a stuck rotor keeps its speed, a dead one makes nothing."""
    env = world.env
    for i in range(4):
        c = E_FAULT + 4 * i
        kind = env[c]
        if kind == F_NONE or t < env[c + 3]:
            out[i] = w[i]
        elif kind == F_LOSS:
            out[i] = w[i] * np.sqrt(env[c + 1])
        elif kind == F_STUCK:
            out[i] = env[c + 2]
        else:
            out[i] = 0.0


@kernel
def world_measure(world, k, x, out):
    """What the sensors report at plant step k: the true state ``env[delay]`` steps ago (from
    ``world.buf``, which the loop fills) with Gaussian noise; the attitude turned by a small
    random rotation (angle vector of standard deviation sigma_att per axis)."""
    env, buf = world.env, world.buf
    xd = buf[(k + 1) % buf.shape[0]]  # the oldest row: k - delay
    sp, sv, sa, sw = env[E_SENS + 1], env[E_SENS + 2], env[E_SENS + 3], env[E_SENS + 4]
    for i in range(3):
        out[i] = xd[i] + sp * np.random.standard_normal()
        out[3 + i] = xd[3 + i] + sv * np.random.standard_normal()
        out[10 + i] = xd[10 + i] + sw * np.random.standard_normal()
    r1 = 0.5 * sa * np.random.standard_normal()
    r2 = 0.5 * sa * np.random.standard_normal()
    r3 = 0.5 * sa * np.random.standard_normal()
    q0, q1, q2, q3 = xd[6], xd[7], xd[8], xd[9]
    n0 = q0 - q1 * r1 - q2 * r2 - q3 * r3  # q (x) [1, r]
    n1 = q1 + q0 * r1 + q2 * r3 - q3 * r2
    n2 = q2 + q0 * r2 + q3 * r1 - q1 * r3
    n3 = q3 + q0 * r3 + q1 * r2 - q2 * r1
    nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
    out[6], out[7], out[8], out[9] = n0 / nn, n1 / nn, n2 / nn, n3 / nn
