"""The compiled multi-rate closed loop.

One plant step of ``dt`` (RK4, :mod:`quadmrac.model.plant`) per iteration; the position-level
law runs every ``pos_every`` steps, the attitude-level law every ``att_every`` steps, and
their outputs are held in between (zero-order hold). The loop knows laws only as
:class:`~quadmrac.control.law.Law` values and calls their own compiled tick and log functions
by address, through the flight's call table (:func:`call_table`, :mod:`quadmrac.sim.calls`):
one loop, compiled once (:func:`kernels`), flies every stack, built-in or a user's, with or
without sensors; a first flight compiles only the laws it flies (and the estimator if it
has sensors), each on its own.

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
(its command, its actuate and advance), the one the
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
from ..control.law import CMD_QD, CMD_WIDTH, OUT_ATTITUDE, Law
from ..model.plant import N_STATE, controls_from_rotor_speeds, ground_effect_factor
from ..sensing.sense import measurement_into, reads_only_at_ticks, sense
from ..sensing.sensors import I_ON, Sensing
from ..world.world import World
from . import step
from .calls import call_if_any
from .step import (CALL_ATTITUDE_LOG, CALL_POSITION_LOG, CRASH_SPEED, DIVERGENCE_REASONS,
                   RUNAWAY_DISTANCE, _noop_log, _noop_tick, actuate, advance, command,
                   world_flags)

__all__ = ["CRASH_SPEED", "DIVERGENCE_REASONS", "LOGS", "RUNAWAY_DISTANCE", "call_table",
           "kernels"]

# the log arrays, in _fly's argument order
LOGS = ("log_x", "log_qd", "log_ucmd", "log_uapp", "log_w", "log_force", "log_torque",
        "log_pos", "log_att", "log_xhat", "log_meas")


def _fly_py(pos_law, att_law, has_att, p_nom, world, sens, x0, dt, n_steps, pos_every,
            att_every, log_every, ref, log_x, log_qd, log_ucmd, log_uapp, log_w, log_force,
            log_torque, log_pos, log_att, log_xhat, log_meas, calls):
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
                         k // pos_every, pcmd, acmd, u, w, sens, calls)
        actuate(pos_due or att_due, last, static, faulty, world, k * dt, x, p_nom, u, w, wr, p,
                force, torque, pcmd)
        if k % log_every == 0:
            # element loops, not row assignments: Numba compiles a row assignment's shape
            # error message (string formatting, 2.5-3.4 s per process) into every caller
            i = n_log
            for c in range(N_STATE):
                log_x[i, c] = x[c]
            call_if_any(calls, CALL_POSITION_LOG, (pos_law, log_pos[i]))
            if has_att:
                call_if_any(calls, CALL_ATTITUDE_LOG, (att_law, log_att[i]))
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
                  out, calls):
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
                         log_att[i], log_xhat[i], log_meas[i], calls)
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


_fly = None  # the loop _fly_batch_py flies, bound by kernels()


# ----- kernels named for the package's sources -------------------------------------------------
# The loop (and the gym's and RotorPy's kernels) are compiled under a name made by cache_name:
# Numba's disk cache names a function's cache files after its qualname, so the qualname carries
# a digest of any functions bound in (globals replaced by _rebind) and of every source file of
# the package (a kernel cached for other sources gets a new name, never the old code).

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


def kernels(position=None, attitude=None, sensing: bool = True):
    """(fly, fly_batch): the flight loop and the parallel batch loop, one pair for every stack
    and every world (the arguments are kept for callers written against the per-stack loops of
    before): a loop calls its laws and the estimator by address, through the flight's call
    table (:func:`call_table`, :mod:`quadmrac.sim.calls`), so it holds none of their code.
    Cached on disk under a name that carries the package's digest (:func:`cache_name`)."""
    if not _KERNELS:
        name, cacheable = cache_name("_fly", None, None, {})
        fly = njit(cache=cacheable)(_rebind(_fly_py, name))
        batch = njit(cache=cacheable, parallel=True)(
            _rebind(_fly_batch_py, "_fly_batch" + name[4:], _fly=fly))
        _KERNELS[None] = (fly, batch)
    return _KERNELS[None]


def flight_parts(stack, sensing: bool, kernel=None) -> list:
    """The compiled functions a flight of ``stack`` (None: no law) calls, besides what
    ``kernel`` (the loop, if given) holds: the kernel, each law's tick and log, and the
    estimator if ``sensing``."""
    fns = [] if kernel is None else [kernel]
    for spec in (() if stack is None else stack.laws):
        fns += [f for f in (spec.tick, spec.log_into) if hasattr(f, "overloads")]
    return fns + ([sense] if sensing else [])


def announce_parts(stack, sensing: bool, kernel=None,
                   kernel_name: str = "the flight loop (every stack's)") -> None:
    """One line to stderr before the compiles a flight will make (:func:`flight_parts` not yet
    compiled, nor announced, in this process or Numba's disk cache), naming the kernel, the
    laws (by their ticks) and the estimator."""
    todo = [f for f in flight_parts(stack, sensing, kernel)
            if id(f) not in _ANNOUNCED and not is_compiled(f)]
    if not todo:
        return
    _ANNOUNCED.update(id(f) for f in todo)
    laws = [s.name for s in (() if stack is None else stack.laws) if s.tick in todo]
    what = [kernel_name] if kernel in todo else []
    if laws:
        what.append(("the laws " if len(laws) > 1 else "the law ")
                    + ", ".join(f"'{n}'" for n in laws))
    if sense in todo:
        what.append("the state estimator (sensors and EKF)")
    if what:  # (not if only a log is left to compile: it is quick)
        seconds = COMPILE_TIME if kernel in todo else LAW_TIME + " each" if laws else SENSE_TIME
        _say(what[0] if len(what) == 1 else ", ".join(what[:-1]) + " and " + what[-1], seconds)


def call_table(stack, pos_law, att_law, sens, ref, log_pos, log_att) -> np.ndarray:
    """The call table of a flight of ``stack`` (:func:`quadmrac.sim.step.call_table`: its
    laws' ticks and logs compiled, or loaded, for the loop's types; the estimator if the
    flight's Sensing is on)."""
    return step.call_table(stack.position, stack.attitude, pos_law, att_law, ref,
                           sens if sens.icfg[I_ON] != 0 else None, log_pos, log_att)


# ----- the parts of a flight, compiled ahead of it -----------------------------------------------
# A campaign's workers compile these as tasks of their own (one worker the loop and the
# estimator, others a stack's laws, at once) before the flights, so that two workers never
# compile the same function at the same time. Each is compiled for the types the flight passes.

def compile_shared(args, sens, sensing: bool) -> None:
    """Compile (or load from Numba's disk cache) the flight loop for the types of its
    arguments ``args`` (those :func:`quadmrac.sim.simulate` flies it with) and, if
    ``sensing``, the estimator (:func:`quadmrac.sensing.sense.sense`) for ``sens``'s type."""
    from numba import typeof, types

    fly = kernels()[0]
    announce_parts(None, sensing, fly)
    if sensing:
        vec = types.float64[::1]
        sense.compile((typeof(sens), types.int64, vec, vec))
    fly.compile(tuple(typeof(a) for a in args))


def compile_laws(stack, pos_law, att_law, ref, log_pos, log_att) -> None:
    """Compile (or load) the tick and log functions of a stack's laws for the types the loop
    calls them with (:func:`quadmrac.sim.step.call_table`)."""
    announce_parts(stack, False)
    step.call_table(stack.position, stack.attitude, pos_law, att_law, ref, None, log_pos,
                    log_att)


# ----- one line before a long compile ----------------------------------------------------------
_ANNOUNCED: set = set()
# cold, on the 2-core machine of docs/benchmarks.md ("Compile time per stack"): a first flight
# of a stack (the loop and its laws), the loop, one law, the estimator
COMPILE_TIME, LOOP_TIME, LAW_TIME, SENSE_TIME = ("about 10-30 s", "about 10-15 s",
                                                 "about 1-20 s", "about 20 s")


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
    _say(what, seconds)


def _say(what: str, seconds: str) -> None:
    print(f"quadmrac: compiling {what}, first time only ({seconds})", file=sys.stderr,
          flush=True)
