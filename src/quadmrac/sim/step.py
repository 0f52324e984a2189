"""One cascade step, written once: the compiled pieces every runner of the laws is made of.

The flight loop (:mod:`quadmrac.sim.loop`), the Gymnasium kernel (:mod:`quadmrac.gym.kernels`)
and the RotorPy adapter (:mod:`quadmrac.interop.rotorpy`) call these compiled functions in this
order at plant step k (t = k dt), and share :func:`world_flags`, the constants and the
divergence reasons:

1. :func:`command`, one for every stack: the sensors' delay line takes the true state; the
   issue-18 sensors and estimator run if the runner gave a Sensing that is on (the laws see
   its estimate); if a law is due, :func:`measure` gives what the
   laws see (unless the estimate is it); the position law
   ticks if due, then the attitude law, and :func:`route` hands each output to the thrust and
   moments ``u`` or the rotor speeds ``w`` by the law's declared output kind (an unknown kind
   is the status :data:`UNKNOWN_OUTPUT`, which ends the flight with that reason);
2. :func:`actuate`: if a law ran, :func:`allocate` (eq. 18 or the prioritising allocation,
   nominal parameters; the achieved U back into the command vector); then the
   rotor faults (the speeds ``wr`` the plant sees) and the world step (true parameters,
   disturbance and wind force and torque over the step);
3. (the runner logs, if it keeps a log)
4. :func:`advance`: the RK4 plant step into ``xn`` and the divergence checks; the state moves
   on to ``xn`` only if the flight goes on.

Where the helpers of issue 18 plug in (here, for every runner):

- the state estimator (sensors + EKF, :func:`quadmrac.sensing.sense.sense`) is the call of
  the call table's ``CALL_SENSE`` row in the command (its arguments: the Sensing, k, the true
  state x and the estimate xm); the gym kernel passes its Sensing, the RotorPy adapter none;
- the prioritising allocation that hands the achieved U back to the laws
  (:func:`quadmrac.control.allocation.allocate_into`, issue 18 item 3) is the call in
  :func:`allocate`.

:func:`world_flags` tells which world steps a flight needs (static, faulty, sensing), for the
loop (compiled) and the gym (from Python) alike.

The laws' ticks and the estimator are called by address (:mod:`quadmrac.sim.calls`), through
the call table every runner makes with :func:`call_table` and passes to the command: each is
compiled once, on its own, and no runner holds its code (before, 2026-12-20, the command was
made per stack with the stack's ticks bound in, and each runner generated the laws' and the
EKF's code again: docs/design-changes.md, "One loop for every stack").

Speed: these are compiled without Numba's runtime (``_nrt=False``: :func:`measure`,
:func:`route`, :func:`allocate`, :func:`actuate`, :func:`advance`, :func:`command`, and what
they call: the world's and the allocation's steps, ``model.plant.kernel``),
and the command and :func:`actuate` are inlined into their caller by LLVM
(``forceinline=True``). Before (2026-12-20), the flight loop wrote this sequence out, because
calling the command and actuate (then compiled with the runtime) cost 1146-1173 ns of CPU
time per plant step against 375 for the written-out loop (3.1x; lqr, ``helical``). The cause,
measured in steps (the paper lqr ``helical`` flight, the compiled loop's time per plant step,
best of 7 per round, the old and the new loop alternated, load 3.5-5.8 on 2 cores):

1. Numba's reference counting at each call: a function compiled with the runtime increfs every
   array of its arguments on entry and decrefs it on exit (the World's 8 arrays, the two
   Laws', the Sensing's 9, x, xm, ref, the command vectors: about 30 arrays, 60 atomic
   counts per call, every plant step). Compiled runtime-free: 307-431 ns against 212-283 for
   the written-out loop (4 rounds);
2. the call itself: the NamedTuple arguments are passed as their flattened fields (about 250
   words per call), and LLVM did not inline the calls. With ``forceinline=True`` (LLVM's
   ``alwaysinline``): CPU time per flight 276-302 ns per step against 324-375 for the
   written-out loop (3 rounds): parity (the inlined form is no slower). The shipped form
   (CPU time of the whole ``simulate()`` call, median of 7 per
   round, 4 rounds, beside a test run: load 3.8-3.9): 390-443 ns against 381-505, round
   ratios 0.88-1.07.

A law's tick called by address is compiled with its own options (with the runtime: a law may
allocate), not with the command's, as a callee called by name would be (Numba inherits the
flag, ``CPUTargetOptions.finalize``). ``inline="always"``
(Numba's IR inlining into the loop, compiled with the runtime) was 40 % slower: it
reference-counts the inlined arguments.
"""

from __future__ import annotations

import numpy as np
from numba import typeof, types

from ..numba_cache import njit
from ..control.allocation import allocate_into
from ..control.law import (CMD_UACH, CMD_WIDTH, OUT_ATTITUDE, OUT_MOMENTS,
                           OUT_MOMENTS_PRIORITISED, OUT_ROTORS, REF_P)
from ..model.plant import N_STATE, kernel, rk4_step_into
from ..sensing.sense import sense
from ..sensing.sensors import I_ON
from .calls import call_at, table
from ..world.world import (E_FAULT, E_PAYLOAD, E_SENS, E_WIND, NONE, world_measure, world_rotors,
                           world_step)

CRASH_SPEED = 2.0  # m/s: touching the ground faster than this is a crash
RUNAWAY_DISTANCE = 100.0  # m from the desired position

# the status of a step: 0 goes on; the others end the flight with this reason
DIVERGENCE_REASONS = ("", "non-finite state", "attitude flip (body z below the horizon)",
                      "crash into the ground", "runaway (position error > 100 m)",
                      "unknown law output kind")
UNKNOWN_OUTPUT = 5


@njit(cache=True)
def world_flags(world):
    """(static, faulty, sensing) of a :class:`~quadmrac.world.world.World`: static, no schedule
    and no component (the plant reads the nominal parameters and zero force and torque, and no
    world step runs: a quarter of a step's cost); faulty, a rotor fault (the plant sees
    world_rotors' speeds, not the commanded); sensing, the laws see the sensors' measurement."""
    env = world.env
    static = world.sched[0] == 0.0 and env[E_WIND] == 0.0 and env[E_PAYLOAD] == 0.0
    for r in range(world.table.shape[0]):
        if world.table[r, 0] != NONE:
            static = False
    faulty = False
    for i in range(4):
        if env[E_FAULT + 4 * i] != 0.0:
            faulty = True
    return static, faulty, env[E_SENS] != 0.0


@kernel
def measure(world, sensing, k, x, xm):
    """What the laws see at step k into ``xm``: the sensors' delayed, noisy measurement, or the
    true state (the issue-12 sensors of the world). The issue-18 sensors and estimator
    (:func:`quadmrac.sensing.sense.sense`) run in the command, before this, when it is given
    a Sensing that is on (the gym; the RotorPy adapter takes no scenario: RotorPy is the
    world); then this is not called unless the world's sensors are on too."""
    if sensing:
        world_measure(world, k, x, xm)
    else:
        for c in range(N_STATE):
            xm[c] = x[c]


@kernel
def route(kind, position, cmd, u, w):
    """Hand a law's output ``cmd`` on by its kind: a position law's thrust (its desired attitude
    stays in cmd for the attitude law), thrust and moments, or rotor speeds; an attitude law's
    moments or rotor speeds. The status: 0, or UNKNOWN_OUTPUT for a kind not known here."""
    if kind == OUT_ROTORS:
        for c in range(4):
            w[c] = cmd[c]
    elif kind == OUT_MOMENTS or kind == OUT_MOMENTS_PRIORITISED:
        for c in range(0 if position else 1, 4):
            u[c] = cmd[c]
    elif kind == OUT_ATTITUDE and position:
        u[0] = cmd[0]
    else:
        return UNKNOWN_OUTPUT
    return 0


# the rows of a runner's call table (sim/calls.py): the functions the command and the flight
# loop call by address (a row of zeros: no log, or no estimator; a due tick's must be there)
CALL_POSITION_TICK, CALL_ATTITUDE_TICK, CALL_SENSE, CALL_POSITION_LOG, CALL_ATTITUDE_LOG = range(5)
N_CALLS = 5


@njit(cache=True, _nrt=False, forceinline=True)
def command(world, sensing, k, x, xm, pos_law, att_law, pos_due, att_due, ref, j, pcmd, acmd, u,
            w, sens, calls):
    """The command of plant step k, for every stack: the delay line, the sensors and estimator,
    what the laws see, the laws due and routing (the module docstring's step 1). Its
    arguments: the world, sensing, k, the true state x, the measurement xm (written), the
    two laws, whether each is due, the reference rows ``ref`` (2-d) and the row ``j`` the
    position law gets, the command vectors pcmd and acmd, u and w, the flight's
    :class:`~quadmrac.sensing.sensors.Sensing` ``sens`` (or None) and the call table
    ``calls`` (:func:`call_table`: the laws' ticks and the estimator, called by address,
    :mod:`quadmrac.sim.calls`). When ``sens`` is on (``icfg[I_ON]``), the estimator runs at
    every call (every plant step) and the laws get its estimate xm (the issue-12 sensors of
    the world, if also on, override it at a law tick, as in the flight loop). Its status: 0
    or UNKNOWN_OUTPUT."""
    if sensing:  # (an element loop: an array assignment would need the runtime)
        row = world.buf[k % world.buf.shape[0]]
        for c in range(N_STATE):
            row[c] = x[c]
    estimating = False
    if sens is not None:  # issue 18: sensors and estimator every plant step
        estimating = sens.icfg[I_ON] != 0
        if estimating:
            call_at(calls, CALL_SENSE, (sens, k, x, xm))
    status = 0
    if (pos_due or att_due) and (sensing or not estimating):
        measure(world, sensing, k, x, xm)
    if pos_due:
        call_at(calls, CALL_POSITION_TICK, (pos_law, xm, ref[j], pcmd))
        status = route(pos_law.output, True, pcmd, u, w)
    if att_due:
        call_at(calls, CALL_ATTITUDE_TICK, (att_law, xm, pcmd, acmd))
        st = route(att_law.output, False, acmd, u, w)
        if st != 0:
            status = st
    return status


@njit(cache=True)
def _noop_tick(law, x, ref, out):
    pass


@njit(cache=True)
def _noop_log(law, row):
    pass


def call_table(position, attitude, pos_law, att_law, ref, sens=None, log_pos=None,
               log_att=None) -> np.ndarray:
    """The call table (N_CALLS, 2) of a runner of two LawSpecs (attitude None: none) and their
    Law values: each law's tick compiled (or loaded from the disk cache) for the types the
    command passes (the laws see a C-contiguous state vector, the position law a row of
    ``ref``, the command vectors are C-contiguous), the estimator
    (:func:`quadmrac.sensing.sense.sense`) if ``sens`` is a Sensing (not None), and the laws'
    logs for rows of ``log_pos`` and ``log_att`` (the flight loop's) if given. Made once per
    combination of functions and argument kinds (dtype, shape, layout, flags of every array:
    what their Numba types depend on), then reused (not to be written into) while each of its
    functions still has the same code for those types (a recompiled function: a new table)."""
    fns = tuple(None if s is None else (s.tick, s.log_into) for s in (position, attitude))
    key = (fns, _kinds(pos_law), _kinds(att_law), _kinds(ref), _kinds(sens), _kinds(log_pos),
           _kinds(log_att))
    hit = _TABLES.get(key)
    if hit is None or any(fn.overloads.get(sig) is not cres for fn, sig, cres in hit[1]):
        rows = _rows(position, attitude, pos_law, att_law, ref, sens, log_pos, log_att)
        out = table(rows)  # (compiles what is not compiled)
        hit = _TABLES[key] = (out, [(fn, tuple(sig), fn.overloads[tuple(sig)])
                                    for fn, sig in filter(None, rows)])
    return hit[0]


_TABLES: dict = {}


def _kinds(v):
    """What the Numba type of ``v`` (an array, a NamedTuple of arrays and ints, or None)
    depends on, hashable."""
    if isinstance(v, np.ndarray):
        f = v.flags
        return (v.dtype.str, v.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)
    if isinstance(v, tuple):
        return (type(v),) + tuple(_kinds(a) if isinstance(a, np.ndarray) else type(a)
                                  for a in v)
    return type(v)


def _rows(position, attitude, pos_law, att_law, ref, sens, log_pos, log_att) -> list:
    """The (function, argument types) of each row of the call table (None: nothing to call)."""
    vec = types.float64[::1]

    def row(a):
        return typeof(a).copy(ndim=a.ndim - 1)

    rows = [None] * N_CALLS
    if position is not None:  # (the position law gets a row of ref, the attitude law pcmd)
        rows[CALL_POSITION_TICK] = (position.tick, (typeof(pos_law), vec, row(ref), vec))
    if attitude is not None:
        rows[CALL_ATTITUDE_TICK] = (attitude.tick, (typeof(att_law), vec, vec, vec))
    for i, spec, law, log in ((CALL_POSITION_LOG, position, pos_law, log_pos),
                              (CALL_ATTITUDE_LOG, attitude, att_law, log_att)):
        if spec is not None and spec.log_into is not None and log is not None:
            rows[i] = (spec.log_into, (typeof(law), row(log)))
    if sens is not None:
        rows[CALL_SENSE] = (sense, (typeof(sens), types.int64, vec, vec))
    return rows


@kernel
def allocate(last, p_nom, u, w, pcmd):
    """The rotor speeds ``w`` of the thrust and moments ``u`` (nominal parameters): eq. 18, or
    the prioritising allocation for a law that declares OUT_MOMENTS_PRIORITISED; for a law that
    commands rotor speeds, the ``u`` those speeds make. The achieved U and the limited flag go
    back to the laws in the command vector ``pcmd`` (``CMD_UACH:CMD_WIDTH``: it must be
    CMD_WIDTH long; :func:`quadmrac.control.allocation.allocate_into`)."""
    allocate_into(last, u, w, p_nom, pcmd[CMD_UACH:CMD_WIDTH])


@njit(cache=True, _nrt=False, forceinline=True)
def actuate(due, last, static, faulty, world, t, x, p_nom, u, w, wr, p, force, torque, pcmd):
    """After the laws (``due``: one ran): allocation (the achieved U into ``pcmd``), then what
    acts over the plant step from t: the rotor speeds ``wr`` the plant sees (faults), the true
    parameters ``p``, force and torque (the world step)."""
    if due:
        allocate(last, p_nom, u, w, pcmd)
        if not faulty:
            for c in range(4):
                wr[c] = w[c]
    if faulty:
        world_rotors(world, t, w, wr)
    if not static:
        world_step(world, t, x, p, force, torque)


@kernel
def advance(x, wr, p, dt, force, torque, xn, work, ref, j):
    """The RK4 plant step from x into xn and the divergence checks against the desired
    position ``ref[j]``: a non-finite state, an attitude flip (body z below the horizon), a
    crash (touching the ground faster than CRASH_SPEED), a runaway (farther than
    RUNAWAY_DISTANCE). The status (DIVERGENCE_REASONS); x = xn when it is 0."""
    vz_before = x[5]
    rk4_step_into(x, wr, p, dt, force, torque, xn, work)
    status = 0
    finite = True
    for c in range(N_STATE):
        if not np.isfinite(xn[c]):
            finite = False
    if not finite:
        status = 1
    elif xn[6] ** 2 + xn[9] ** 2 - xn[7] ** 2 - xn[8] ** 2 < 0.0:
        status = 2
    elif xn[2] == 0.0 and vz_before < -CRASH_SPEED:
        status = 3
    else:
        ex = xn[0] - ref[j, REF_P]
        ey = xn[1] - ref[j, REF_P + 1]
        ez = xn[2] - ref[j, REF_P + 2]
        if ex * ex + ey * ey + ez * ez > RUNAWAY_DISTANCE ** 2:
            status = 4
    if status == 0:
        for c in range(N_STATE):
            x[c] = xn[c]
    return status
