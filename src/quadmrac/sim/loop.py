"""The compiled multi-rate closed loop.

One plant step of ``dt`` (RK4, :mod:`quadmrac.model.plant`) per iteration; the position-level
law runs every ``pos_every`` steps, the attitude-level law every ``att_every`` steps, and
their outputs are held in between (zero-order hold). The loop knows laws only as
:class:`~quadmrac.control.law.Law` values and calls their own compiled tick and log functions:
:func:`kernels` compiles it for one stack's laws (every stack, built-in or a user's), cached on
disk per combination of functions, so a first flight compiles only the laws it flies.

Order within plant step k (t = k dt): sensors (issue 18, if the flight has them:
:func:`quadmrac.sensing.sense.sense` runs the IMU, position and heading sources and the
estimator every plant step, and the laws get its estimate x_hat; or the issue-12 sensors of the
world: the true state enters the delay line and at a law tick the laws get the delayed, noisy
measurement instead of x) ->
position law (if due) -> attitude law (if due) -> allocation (if a law ran: eq. 18, or the
prioritising allocation for a law that declares ``OUT_MOMENTS_PRIORITISED``; the achieved U
goes back to the laws in the command vector, ``CMD_UACH``) -> rotor faults
(the speeds the plant sees) -> world step (true parameters, disturbance and wind force and
torque at t and x) -> log (if due: the true state at t and the inputs applied over
[t, t + dt)) -> plant step -> divergence checks. The step is :mod:`quadmrac.sim.step`'s
(its command, bound per stack by :func:`kernels`, its actuate and advance), the one the
Gymnasium kernel and the RotorPy adapter call; the loop adds the log.

Divergence stops the flight and is a result: a non-finite state, an attitude flip (body z
pointing below the horizon), a crash (touching the ground faster than ``CRASH_SPEED``) or a
runaway (more than ``RUNAWAY_DISTANCE`` from the desired position); a law output the step
cannot route ends it too ("unknown law output kind").
"""

from __future__ import annotations

import hashlib
import inspect
import os
import re
import sys
import types
from pathlib import Path

import numpy as np

from .. import numba_cache
from ..numba_cache import njit, prange
from ..control.allocation import allocate_into
from ..control.law import CMD_QD, CMD_WIDTH, OUT_ATTITUDE, Law
from ..model.plant import N_STATE, controls_from_rotor_speeds, ground_effect_factor
from ..sensing.sense import measurement_into, reads_only_at_ticks, sense
from ..sensing.sensors import I_ON, Sensing
from ..world.world import World, world_measure, world_rotors, world_step
from . import step
from .step import (CRASH_SPEED, DIVERGENCE_REASONS, RUNAWAY_DISTANCE, _noop_sense, _noop_tick,
                   actuate, advance, world_flags)

__all__ = ["CRASH_SPEED", "DIVERGENCE_REASONS", "LOGS", "RUNAWAY_DISTANCE", "kernels"]

# the log arrays, in _fly's argument order
LOGS = ("log_x", "log_qd", "log_ucmd", "log_uapp", "log_w", "log_force", "log_torque",
        "log_pos", "log_att", "log_xhat", "log_meas")


def _fly_py(pos_law, att_law, has_att, p_nom, world, sens, x0, dt, n_steps, pos_every,
            att_every, log_every, ref, log_x, log_qd, log_ucmd, log_uapp, log_w, log_force,
            log_torque, log_pos, log_att, log_xhat, log_meas):
    x = x0.copy()
    xn = np.empty(N_STATE)
    work = np.empty((5, N_STATE))
    pcmd = np.zeros(CMD_WIDTH)
    pcmd[CMD_QD] = 1.0
    acmd = np.zeros(4)
    u = np.zeros(4)
    w = np.zeros(4)
    uapp = np.empty(4)
    # what acts over the step: views of the world's argument array `now` (see World)
    n_p = world.p0.shape[0]
    p = world.now[:n_p]
    force = world.now[n_p:n_p + 3]
    torque = world.now[n_p + 3:n_p + 6]
    for i in range(n_p):
        p[i] = world.p0[i]
    for a in range(3):
        force[a] = 0.0
        torque[a] = 0.0
    # static: no world step runs (a quarter of a step's cost); faulty: the plant sees
    # world_rotors' speeds; sensing: the laws see xm (delayed, noisy), the log and the checks x
    static, faulty, sensing = world_flags(world)
    wr = np.zeros(4)  # the rotor speeds the plant sees (= w without faults)
    xm = x.copy()
    estimating = sens.icfg[I_ON] != 0  # issue 18: the laws see the estimate (sensing/)
    if estimating:  # read only at the laws' and the log's ticks: on filter ticks, if aligned
        reads_only_at_ticks(sens, pos_every, att_every if has_att else 0, log_every)
    # the estimate and measurement logs have rows only for a flight with sensors (prepare)
    keep_est = log_xhat.shape[0] > 0
    keep_meas = estimating and log_meas.shape[0] > 0
    if sensing:
        np.random.seed(world.seed[0])
        for r in range(world.buf.shape[0]):
            for c in range(N_STATE):
                world.buf[r, c] = x[c]
    n_ref = ref.shape[0]
    n_log = 0
    status = 0
    k_end = n_steps
    last = att_law.output if has_att else pos_law.output  # what reaches the rotors
    gives_qd = pos_law.output == OUT_ATTITUDE
    pos_per_log = log_every // pos_every
    for k in range(n_steps + 1):  # the last pass only logs the final state
        # sensors, the laws due and routing (sim/step.py's command), then allocation, rotor
        # faults and the world step (its actuate)
        pos_due = k % pos_every == 0
        att_due = has_att and k % att_every == 0
        status = command(world, sensing, k, x, xm, pos_law, att_law, pos_due, att_due, ref,
                         k // pos_every, pcmd, acmd, u, w, sens)
        actuate(pos_due or att_due, last, static, faulty, world, k * dt, x, p_nom, u, w, wr, p,
                force, torque, pcmd)
        if k % log_every == 0:
            # element loops, not row assignments: Numba compiles a row assignment's shape
            # error message (string formatting, 2.5-3.4 s per process) into every caller
            i = n_log
            for c in range(N_STATE):
                log_x[i, c] = x[c]
            position_log(pos_law, log_pos[i])
            if has_att:
                attitude_log(att_law, log_att[i])
            for c in range(4):  # NaN for a law with no desired attitude (moments, rotors)
                log_qd[i, c] = pcmd[CMD_QD + c] if gives_qd else np.nan
            controls_from_rotor_speeds(wr, p, uapp)
            f = ground_effect_factor(x[2], p)
            for c in range(4):
                log_ucmd[i, c] = u[c]
                log_uapp[i, c] = f * uapp[c]
                log_w[i, c] = wr[c]
            for c in range(3):
                log_force[i, c] = force[c]
                log_torque[i, c] = torque[c]
            if keep_est:  # what the laws were given at this tick
                for c in range(N_STATE):
                    log_xhat[i, c] = xm[c]
            if keep_meas:
                measurement_into(sens, log_meas[i])
            n_log += 1
        if status != 0:  # a law's output the step cannot route
            k_end = k
            break
        if k == n_steps:
            break
        # the plant step and the divergence checks against the desired position at the last
        # log tick (x moves on to xn if the flight goes on)
        status = advance(x, wr, p, dt, force, torque, xn, work, ref,
                         min(((k + 1) // log_every) * pos_per_log, n_ref - 1))
        if status != 0:
            k_end = k + 1
            break
    return n_log, status, k_end


def _fly_batch_py(pos_id, pos_out, pos_cfg, pos_icfg, pos_state, pos_work,
                  att_id, att_out, att_cfg, att_icfg, att_state, att_work, has_att,
                  p_nom, w_p0, w_sched, w_table, w_now, w_wind, w_env, w_buf, w_seed, s_cfg,
                  s_icfg, s_state, s_rng, s_pend, s_est, s_ring_x, s_ring_p, s_ring_u, x0, dt,
                  n_steps, pos_every, att_every, log_every, ref, log_x, log_qd, log_ucmd,
                  log_uapp, log_w, log_force, log_torque, log_pos, log_att, log_xhat, log_meas,
                  out):
    for i in prange(x0.shape[0]):
        pl = Law(pos_id, pos_out, pos_cfg[i], pos_icfg[i], pos_state[i], pos_work[i])
        al = Law(att_id, att_out, att_cfg[i], att_icfg[i], att_state[i], att_work[i])
        wo = World(w_p0[i], w_sched[i], w_table[i], w_now[i], w_wind[i], w_env[i],
                   w_buf[i], w_seed[i])
        se = Sensing(s_cfg[i], s_icfg[i], s_state[i], s_rng[i], s_pend[i], s_est[i],
                     s_ring_x[i], s_ring_p[i], s_ring_u[i])
        n, st, ke = _fly(pl, al, has_att, p_nom[i], wo, se, x0[i], dt, n_steps, pos_every,
                         att_every, log_every, ref[i], log_x[i], log_qd[i], log_ucmd[i],
                         log_uapp[i], log_w[i], log_force[i], log_torque[i], log_pos[i],
                         log_att[i], log_xhat[i], log_meas[i])
        out[i, 0] = n
        out[i, 1] = st
        out[i, 2] = ke


def _rebind(fn, name: str, **globals_):
    """``fn`` as a new Python function named ``name`` whose globals ``globals_`` replace its
    module's (the function Numba compiles, and whose qualname keys its disk cache)."""
    g = dict(fn.__globals__)
    g.update(globals_)
    f = types.FunctionType(fn.__code__, g, name, fn.__defaults__, fn.__closure__)
    f.__qualname__ = name
    return f


@njit(cache=True)
def _noop_log(law, row):
    pass


@njit(cache=True)
def _noop_reads(s, every_a, every_b, every_c):  # a flight without the sensors of sensing/
    return False


# the names _fly_py and _fly_batch_py call, bound per stack by kernels() (these are never flown)
position_tick = attitude_tick = _noop_tick
position_log = attitude_log = _noop_log
command = _fly = None


# ----- per-stack specialisation ----------------------------------------------------------------
# Each stack flies a loop compiled for its own laws only: _fly_py with the laws' tick and log
# functions bound in place of the names position_tick, ... (the stack table has no dispatcher).
# Numba's disk cache names a function's cache files after its qualname and checks only the
# stamp of the file that defines it (this one), so the qualname carries a digest of the
# functions bound in and of every source file the loop depends on (the package's modules and
# the laws' own files): a law edited since the loop was cached gets a new name, never the old
# code.

_PACKAGE = Path(__file__).resolve().parents[1]


def _file_stamp(path) -> str:
    st = os.stat(path)
    return f"{path}:{st.st_size}:{st.st_mtime_ns}"


# the package's stamp, taken when the package is imported (the code this process flies)
_STAMP = ";".join(_file_stamp(f) for f in sorted(_PACKAGE.rglob("*.py")))


def _package_stamp() -> str:
    return _STAMP


def _source_file(fn):
    """The file defining a compiled function, or None (typed at a prompt: nothing to stamp)."""
    try:
        path = Path(inspect.getfile(getattr(fn, "py_func", fn))).resolve()
    except (TypeError, OSError):
        return None
    return path if path.is_file() else None


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")[:40] or "law"


def law_functions(position, attitude) -> dict:
    """The compiled functions a loop for two LawSpecs (attitude None: none; both None: no law,
    for the gym's own actions) binds in."""
    if position is None:
        return {"position_tick": _noop_tick, "position_log": _noop_log,
                "attitude_tick": _noop_tick, "attitude_log": _noop_log}
    return {"position_tick": position.tick, "position_log": position.log_into or _noop_log,
            "attitude_tick": _noop_tick if attitude is None else attitude.tick,
            "attitude_log": (_noop_log if attitude is None or attitude.log_into is None
                             else attitude.log_into)}


def sensing_functions(sensing: bool) -> dict:
    """The sensors and estimator of sensing/ (``sense``, ``measurement_into``,
    ``reads_only_at_ticks``) for a loop whose flights have them, else no-ops: a flight without
    them never compiles the EKF (issue 19: compile what is flown)."""
    if sensing:
        return {"sense": sense, "measurement_into": measurement_into,
                "reads_only_at_ticks": reads_only_at_ticks}
    return {"sense": _noop_sense, "measurement_into": _noop_log,
            "reads_only_at_ticks": _noop_reads}


def cache_name(prefix: str, position, attitude, functions: dict):
    """(qualname, cacheable) of a specialised kernel: the laws' names (readable), a digest of
    the bound functions (module and qualname of each, and the stamps of their source files when
    outside the package) and a digest of the package's source stamps (path, size, mtime). Not
    cacheable when a function has no source file. The first call of a process deletes the disk
    cache files of kernels named for other versions of the package's sources
    (:func:`prune_stale`)."""
    h = hashlib.sha1()
    cacheable = True
    for key in sorted(functions):
        fn = functions[key]
        py = getattr(fn, "py_func", fn)
        h.update(f"|{key}={py.__module__}.{py.__qualname__}".encode())
        path = _source_file(fn)
        if path is None:
            cacheable = False
        elif _PACKAGE not in path.parents:
            h.update(_file_stamp(path).encode())
    names = ("none" if position is None else position.name) + (
        "" if attitude is None else "_" + attitude.name)
    if cacheable and not _PRUNED:
        _PRUNED.append(prune_stale())
    return f"{prefix}_{_slug(names)}_{h.hexdigest()[:12]}_{_package_digest()}", cacheable


def _package_digest() -> str:
    return hashlib.sha1(_package_stamp().encode()).hexdigest()[:8]


# the files whose functions are compiled under cache_name's names (their cache folders)
_SPECIALISED = ("sim/loop.py", "sim/step.py", "gym/kernels.py", "interop/rotorpy.py")
# (a name without the package digest is of the naming before it: stale too)
_KERNEL_FILE = re.compile(r"^[^.]+\..*_[0-9a-f]{12}(?:_([0-9a-f]{8}))?-\d+\.py\d+.*\.nb[ic]$")
_PRUNED: list = []


def prune_stale(folders=None) -> int:
    """Delete, from the disk cache folders of the files that compile specialised kernels (or
    from ``folders``), the files of kernels named for another package digest than this
    process's: every edit of the package names its kernels anew, and the old ones would pile
    up. Returns how many files were deleted."""
    if folders is None:
        folders = {numba_cache.cache_folder(_PACKAGE / f) for f in _SPECIALISED}
    current, n = _package_digest(), 0
    for folder in folders:
        if folder is None:
            continue
        try:
            entries = list(os.scandir(folder))
        except OSError:  # not there (yet, or deleted meanwhile by another process) or unreadable
            continue
        for entry in entries:
            m = _KERNEL_FILE.match(entry.name)
            if m and m.group(1) != current:
                try:
                    os.unlink(entry.path)
                    n += 1
                except OSError:  # another process deleted it, or a read-only cache
                    pass
    return n


_KERNELS: dict = {}


def kernels(position, attitude, sensing: bool = True):
    """(fly, fly_batch): the loop and the parallel batch loop compiled for two
    :class:`~quadmrac.control.law.LawSpec` (attitude None when the position law outputs
    moments or rotor speeds), cached on disk per combination of tick and log functions.
    ``sensing``: whether the flights have the sensors of sensing/ (False: the loop is compiled
    without them, and must not be given a Sensing that is on)."""
    fns = {**law_functions(position, attitude), **sensing_functions(sensing)}
    key = tuple(fns[k] for k in sorted(fns))
    if key not in _KERNELS:
        name, cacheable = cache_name("_fly", position, attitude, fns)
        cmd = step.bind(_rebind, name, fns["position_tick"], fns["attitude_tick"], cacheable,
                        fns["sense"])
        fly = njit(cache=cacheable)(_rebind(_fly_py, name, command=cmd, **fns))
        batch = njit(cache=cacheable, parallel=True)(
            _rebind(_fly_batch_py, "_fly_batch" + name[4:], _fly=fly))
        _KERNELS[key] = (fly, batch)
    return _KERNELS[key]


# ----- the parts of a loop, compiled ahead of it --------------------------------------------------
# A loop's compile compiles (or loads) first every function it calls: the laws' and those that
# every loop shares (plant, world, allocation, sensing). A campaign's workers compile these
# parts as tasks of their own (one worker the shared ones, another a stack's laws, at once)
# before the loops, so that two workers never compile the same function at the same time.
# Each is compiled for the types the loop calls it with (its own arguments' types, and those
# of the views it makes: a row or a slice of a C-contiguous array is C-contiguous), not run.

def _row(a):
    """The Numba type of a row of the C-contiguous array ``a`` (which may have no rows)."""
    from numba import typeof

    return typeof(a).copy(ndim=a.ndim - 1)


def compile_shared(p_nom, world, sens, x0, ref, log_meas, sensing: bool) -> None:
    """Compile (or load from Numba's disk cache) the functions the loop calls besides the
    laws' (the sensors and estimator of sensing/ only if ``sensing``), for the types of a
    flight's arrays."""
    from numba import typeof, types

    f64, i64, vec, b1 = types.float64, types.int64, typeof(x0), types.boolean
    w = typeof(world)
    calls = [(world_flags, (w,)), (world_measure, (w, i64, vec, vec)),
             (world_rotors, (w, f64, vec, vec)), (world_step, (w, f64, vec, vec, vec, vec)),
             (allocate_into, (i64, vec, vec, typeof(p_nom), vec)),
             (controls_from_rotor_speeds, (vec, vec, vec)), (ground_effect_factor, (f64, vec)),
             (advance, (vec, vec, vec, f64, vec, vec, vec, typeof(np.empty((5, N_STATE))),
                        typeof(ref), i64)),
             # sim/step.py's actuation (each worker compiled it with its first loop: 1 s),
             # after its callees (they are compiled first, in their own context)
             (step.actuate, (b1, i64, b1, b1, w, f64, vec, typeof(p_nom), vec, vec, vec, vec,
                             vec, vec, vec))]
    if sensing:
        calls += [(sense, (typeof(sens), i64, vec, vec)),
                  (measurement_into, (typeof(sens), _row(log_meas))),
                  (reads_only_at_ticks, (typeof(sens), i64, i64, i64))]
    for fn, sig in calls:
        fn.compile(sig)


def compile_laws(position, attitude, pos_law, att_law, x0, ref, log_pos, log_att) -> None:
    """Compile (or load) the tick and log functions of two LawSpecs (attitude None: none) for
    the types of a flight's Law values and arrays."""
    from numba import typeof

    vec = typeof(x0)
    for spec, law, row, log in ((position, pos_law, _row(ref), log_pos),
                                (attitude, att_law, vec, log_att)):
        if spec is None:
            continue
        if hasattr(spec.tick, "compile"):
            spec.tick.compile((typeof(law), vec, row, vec))
        if spec.log_into is not None and hasattr(spec.log_into, "compile"):
            spec.log_into.compile((typeof(law), _row(log)))


# ----- one line before a long compile ----------------------------------------------------------
_ANNOUNCED: set = set()
COMPILE_TIME = "about 10-30 s"  # cold, per stack: benchmarks/compile_time.py, docs/benchmarks.md


def is_compiled(dispatcher) -> bool:
    """Whether calling ``dispatcher`` will not compile: it has code in this process, or its
    disk cache has an entry (for this loop's sources: the name says which)."""
    if dispatcher.overloads:
        return True
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # no disk cache (cache=False) or Numba's internals moved: assume a miss
        return False


def announce(dispatcher, what: str, seconds: str = COMPILE_TIME) -> None:
    """Print one line to stderr before ``dispatcher``'s first, compiling call (a cache miss)."""
    if id(dispatcher) in _ANNOUNCED or is_compiled(dispatcher):
        return
    _ANNOUNCED.add(id(dispatcher))
    print(f"quadmrac: compiling {what}, first time only ({seconds})", file=sys.stderr,
          flush=True)
