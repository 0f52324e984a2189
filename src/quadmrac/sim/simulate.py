"""The multi-rate closed loop and the FlightLog it records.

One plant step of ``dt`` (RK4, :mod:`quadmrac.model.plant`) per loop iteration; the position law
runs every ``pos_every`` steps, the attitude law every ``att_every`` steps, and their outputs
are held in between (zero-order hold). The rotor speeds are recomputed (allocation, eq. 18)
whenever a law has run. Everything the loop needs is computed beforehand as arrays: the
desired trajectory at the position ticks and at the log ticks, the disturbance force and
torque at each plant step, and the plant parameters at each step when an uncertainty schedule
changes them. The loop itself is one compiled function.

Order within plant step k (t = k dt): position law (if due) -> attitude law (if due) ->
allocation -> log (if due; the state at t and the inputs applied over [t, t + dt)) -> plant
step -> divergence checks.

Divergence stops the flight and is a result: a non-finite state, an attitude flip (body z
pointing below the horizon), a crash (touching the ground faster than ``CRASH_SPEED``) or a
runaway (more than ``RUNAWAY_DISTANCE`` from the desired position).
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit, prange

from ..control import stacks
from .flightlog import FlightLog
from ..model.params import QuadrotorParams
from ..model.plant import N_STATE, _rk4_step_work, controls_from_rotor_speeds, ground_effect_factor
from ..model.plant import rotor_speeds_from_controls

NA = stacks.mrac.N_ADAPTIVE  # adaptive parameters per axis
CRASH_SPEED = 2.0  # m/s: touching the ground faster than this is a crash
RUNAWAY_DISTANCE = 100.0  # m from the desired position

DIVERGENCE_REASONS = ("", "non-finite state", "attitude flip (body z below the horizon)",
                      "crash into the ground", "runaway (position error > 100 m)")


@njit(cache=True)
def _fly(pos_law, att_law, online, p_nom, pos_cfg, pos_st, att_cfg, att_st,
         pW1, pb1, pW2, pb2, pxmin, pxmax, pymin, pymax, lr,
         aW1, ab1, aW2, ab2, axmin, axmax, aymin, aymax, att_mem, u_lim,
         x0, dt, n_steps, pos_every, att_every, log_every,
         ref_pd, ref_vd, ref_yaw, log_pd,
         p_sched, force, torque,
         log_x, log_posref, log_qd, log_qref, log_ucmd, log_uapp, log_w, log_adapt):
    x = x0.copy()
    xn = np.empty(N_STATE)
    work = np.empty((5, N_STATE))
    uv = np.zeros(3)
    q_d = np.zeros(4)
    q_d[0] = 1.0
    v = np.zeros(3)
    u = np.zeros(4)
    w = np.zeros(4)
    uapp = np.empty(4)
    n_sched = p_sched.shape[0]
    xin = np.zeros(pW1.shape[1])
    yout = np.zeros(pW2.shape[0])
    err = np.zeros(pW2.shape[0])
    n_log = 0
    status = 0
    k_end = n_steps
    xm_now = np.empty(3)
    qm_now = np.empty(3)
    for k in range(n_steps + 1):  # the last pass only logs the final state
        due = False
        if k % log_every == 0:  # reference-model outputs at t, before the laws advance them
            for a in range(3):
                xm_now[a] = pos_st[a, 0]
                qm_now[a] = att_st[a, 0]
        if k % pos_every == 0:
            j = k // pos_every
            u[0] = stacks.position_tick(pos_law, online, p_nom, pos_cfg, pos_st, pW1, pb1, pW2,
                                        pb2, pxmin, pxmax, pymin, pymax, lr, x, ref_pd[j],
                                        ref_vd[j], ref_yaw[j], uv, q_d, xin, yout, err)
            due = True
        if k % att_every == 0:
            stacks.attitude_tick(att_law, p_nom, att_cfg, att_st, att_mem, aW1, ab1, aW2, ab2,
                                 axmin, axmax, aymin, aymax, u_lim, x, q_d, v, u)
            due = True
        p = p_sched[min(k, n_sched - 1)]
        if due:
            rotor_speeds_from_controls(u, p_nom, w)
        if k % log_every == 0:
            i = n_log
            log_x[i] = x
            for a in range(3):
                log_posref[i, a] = xm_now[a]
                log_qref[i, a] = qm_now[a]
                for c in range(NA):
                    log_adapt[i, NA * a + c] = pos_st[a, 2 + c]
                    log_adapt[i, 3 * NA + NA * a + c] = att_st[a, 2 + c]
            log_qd[i] = q_d
            log_ucmd[i] = u
            controls_from_rotor_speeds(w, p, uapp)
            f = ground_effect_factor(x[2], p)
            for c in range(4):
                log_uapp[i, c] = f * uapp[c]
            log_w[i] = w
            n_log += 1
        if k == n_steps:
            break
        vz_before = x[5]
        _rk4_step_work(x, w, p, dt, force[k], torque[k], xn, work)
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
            jl = (k + 1) // log_every if (k + 1) // log_every < log_pd.shape[0] else log_pd.shape[0] - 1
            ex = xn[0] - log_pd[jl, 0]
            ey = xn[1] - log_pd[jl, 1]
            ez = xn[2] - log_pd[jl, 2]
            if ex * ex + ey * ey + ez * ez > RUNAWAY_DISTANCE ** 2:
                status = 4
        if status != 0:
            k_end = k + 1
            break
        x[:] = xn
    return n_log, status, k_end


def _ticks(period: float, dt: float, what: str) -> int:
    n = round(period / dt)
    if n < 1 or abs(n * dt - period) > 1e-9 * max(1.0, period):
        raise ValueError(f"{what} period {period!r} s must be a whole multiple of dt = {dt!r} s")
    return n


# the per-flight arrays of _fly, in its argument order (after the three law flags)
_ARRAYS = ("p_nom", "pos_cfg", "pos_st", "att_cfg", "att_st",
           "pW1", "pb1", "pW2", "pb2", "pxmin", "pxmax", "pymin", "pymax",
           "aW1", "ab1", "aW2", "ab2", "axmin", "axmax", "aymin", "aymax", "att_mem", "x0",
           "ref_pd", "ref_vd", "ref_yaw", "log_pd", "p_sched", "force", "torque",
           "log_x", "log_posref", "log_qd", "log_qref", "log_ucmd", "log_uapp", "log_w",
           "log_adapt")
_LOGS = ("log_x", "log_posref", "log_qd", "log_qref", "log_ucmd", "log_uapp", "log_w",
         "log_adapt")


def _prepare(scenario, controller: str, duration, weights) -> dict:
    """Everything one flight needs, as arrays and integers (nothing is flown here)."""
    info = stacks.stack_info(controller)
    duration = float(scenario.duration if duration is None else duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0, got {duration!r}")
    dt = float(scenario.dt)
    params: QuadrotorParams = scenario.params
    pos_every = _ticks(1.0 / scenario.position_rate_hz, dt, "position-law")
    att_period = 1.0 / scenario.attitude_rate_hz
    nets = None
    if info.neural:
        from ..learning.loader import load_weights

        nets = weights if isinstance(weights, dict) else load_weights(weights)
        if info.attitude_law == stacks.LAW_RNNSTR:
            att_period = nets["attitude_sample_time"]  # the networks' own sample time
    att_every = _ticks(att_period, dt, "attitude-law")
    log_every = _ticks(1.0 / scenario.log_rate_hz, dt, "log")
    if log_every % pos_every:
        raise ValueError("the log period must be a whole multiple of the position-law period")
    n_steps = int(round(duration / dt))
    t_steps = np.arange(n_steps) * dt

    t_pos = np.arange(n_steps // pos_every + 1) * pos_every * dt
    ref = scenario.trajectory.sample(t_pos)
    t_log = np.arange(n_steps // log_every + 1) * log_every * dt
    ref_log = scenario.trajectory.sample(t_log)

    p0 = params.to_array()
    if scenario.uncertainty is not None:
        p_sched = np.ascontiguousarray(scenario.uncertainty.params_at(p0, t_steps))
    else:
        p_sched = p0[None, :].copy()
    dist = scenario.disturbance
    if dist is not None:
        force = np.ascontiguousarray(dist.force(t_steps), dtype=float)
        torque = np.ascontiguousarray(dist.torque(t_steps), dtype=float)
    else:
        force = np.zeros((n_steps, 3))
        torque = np.zeros((n_steps, 3))

    x0 = np.asarray(scenario.initial_state, dtype=float).copy()
    arrays = stacks.build(controller, params, pos_every * dt, att_every * dt, x0, nets)
    n_log = t_log.size
    a = {"p_nom": arrays["p_nom"], "pos_cfg": arrays["pos_cfg"], "pos_st": arrays["pos_st"],
         "att_cfg": arrays["att_cfg"], "att_st": arrays["att_st"], "att_mem": arrays["att_mem"],
         "x0": x0, "ref_pd": np.ascontiguousarray(ref.pos), "ref_vd": np.ascontiguousarray(ref.vel),
         "ref_yaw": np.ascontiguousarray(ref.yaw), "log_pd": np.ascontiguousarray(ref_log.pos),
         "p_sched": p_sched, "force": force, "torque": torque,
         "log_x": np.zeros((n_log, N_STATE)), "log_posref": np.zeros((n_log, 3)),
         "log_qd": np.zeros((n_log, 4)), "log_qref": np.zeros((n_log, 3)),
         "log_ucmd": np.zeros((n_log, 4)), "log_uapp": np.zeros((n_log, 4)),
         "log_w": np.zeros((n_log, 4)), "log_adapt": np.zeros((n_log, 6 * NA))}
    for name, arr in zip(("pW1", "pb1", "pW2", "pb2", "pxmin", "pxmax", "pymin", "pymax"),
                         arrays["pos_net"]):
        a[name] = arr
    for name, arr in zip(("aW1", "ab1", "aW2", "ab2", "axmin", "axmax", "aymin", "aymax"),
                         arrays["att_nets"]):
        a[name] = arr
    return {"info": info, "arrays": a, "lr": arrays["lr"], "u_lim": arrays["u_lim"], "dt": dt,
            "n_steps": n_steps, "pos_every": pos_every, "att_every": att_every,
            "log_every": log_every, "t_log": t_log, "ref_log": ref_log, "dist": dist,
            "duration": duration, "params": params, "scenario": scenario.name,
            "controller": controller}


def _call(prep: dict, a: dict):
    """_fly on one prepared flight (``a``: its arrays, or one slice of a batch's)."""
    info = prep["info"]
    args = [a[n] for n in _ARRAYS]
    head, nets_p, nets_a, rest = args[:5], args[5:13], args[13:22], args[22:]
    return _fly(info.position_law, info.attitude_law, info.online, *head, *nets_p, prep["lr"],
                *nets_a, prep["u_lim"], rest[0], prep["dt"], prep["n_steps"], prep["pos_every"],
                prep["att_every"], prep["log_every"], *rest[1:])


def _finish(prep: dict, a: dict, n_filled: int, status: int, k_end: int, wall: float) -> FlightLog:
    info, dt, dist = prep["info"], prep["dt"], prep["dist"]
    t_log, ref_log = prep["t_log"], prep["ref_log"]
    sl = slice(0, n_filled)
    cols = []
    if info.position_law in (stacks.LAW_MRAC, stacks.LAW_NN):
        cols += list(range(3 * NA))
    if info.attitude_law == stacks.LAW_MRAC:
        cols += list(range(3 * NA, 6 * NA))
    return FlightLog(
        t=t_log[sl], state=a["log_x"][sl], pos_des=ref_log.pos[sl], vel_des=ref_log.vel[sl],
        yaw_des=ref_log.yaw[sl], pos_ref=a["log_posref"][sl], q_des=a["log_qd"][sl],
        q_ref=a["log_qref"][sl], u_cmd=a["log_ucmd"][sl], u_applied=a["log_uapp"][sl],
        rotor_speeds=a["log_w"][sl],
        force_dist=dist.force(t_log[sl]) if dist is not None else np.zeros((n_filled, 3)),
        torque_dist=dist.torque(t_log[sl]) if dist is not None else np.zeros((n_filled, 3)),
        adaptive=a["log_adapt"][sl][:, cols], adaptive_names=stacks.adaptive_names(prep["controller"]),
        scenario=prep["scenario"], controller=prep["controller"], duration_s=prep["duration"],
        max_control=prep["params"].max_control, diverged=status != 0,
        diverged_time=(k_end * dt if status else None),
        diverged_reason=DIVERGENCE_REASONS[status], wall_s=wall,
    )


def simulate(scenario, controller: str, duration: float | None = None,
             weights=None) -> FlightLog:
    """Fly ``scenario`` with the controller stack named ``controller``; return its FlightLog.

    ``weights`` (neural stacks only): a folder of trained networks, or the dict that
    :func:`quadmrac.learning.loader.load_weights` returns; default: the networks shipped in the package.
    """
    prep = _prepare(scenario, controller, duration, weights)
    wall0 = time.perf_counter()
    n_filled, status, k_end = _call(prep, prep["arrays"])
    return _finish(prep, prep["arrays"], n_filled, status, k_end, time.perf_counter() - wall0)


@njit(cache=True, parallel=True)
def _fly_batch(pos_law, att_law, online, lr, u_lim, dt, n_steps, pos_every, att_every,
               log_every, p_nom, pos_cfg, pos_st, att_cfg, att_st, pW1, pb1, pW2, pb2, pxmin, pxmax, pymin, pymax, aW1, ab1, aW2, ab2, axmin, axmax, aymin, aymax, att_mem, x0, ref_pd, ref_vd, ref_yaw, log_pd, p_sched, force, torque, log_x, log_posref, log_qd, log_qref, log_ucmd, log_uapp, log_w, log_adapt,
               out):
    """_fly for each flight of a batch (leading axis), spread over the cores."""
    for i in prange(x0.shape[0]):
        n, st, ke = _fly(pos_law, att_law, online, p_nom[i], pos_cfg[i], pos_st[i], att_cfg[i], att_st[i],
                         pW1[i], pb1[i], pW2[i], pb2[i], pxmin[i], pxmax[i], pymin[i], pymax[i], lr,
                         aW1[i], ab1[i], aW2[i], ab2[i], axmin[i], axmax[i], aymin[i], aymax[i], att_mem[i], u_lim, x0[i], dt, n_steps, pos_every,
                         att_every, log_every, ref_pd[i], ref_vd[i], ref_yaw[i], log_pd[i], p_sched[i], force[i], torque[i], log_x[i], log_posref[i], log_qd[i], log_qref[i], log_ucmd[i], log_uapp[i], log_w[i], log_adapt[i])
        out[i, 0] = n
        out[i, 1] = st
        out[i, 2] = ke
    return out


def simulate_batch(scenarios, controller: str, duration: float | None = None,
                   weights=None) -> list[FlightLog]:
    """Fly many vehicles in one call: one scenario each (different parameters, disturbances,
    uncertainty, initial states, trajectories), all with the same controller, time step,
    rates and duration. The flights run in parallel threads; each gives exactly the FlightLog
    that :func:`simulate` gives for it alone.
    """
    from ..learning.loader import load_weights

    if not scenarios:
        raise ValueError("simulate_batch needs at least one scenario")
    info = stacks.stack_info(controller)
    if info.neural and not isinstance(weights, dict):
        weights = load_weights(weights)
    preps = [_prepare(sc, controller, duration, weights) for sc in scenarios]
    keys = ("dt", "n_steps", "pos_every", "att_every", "log_every", "lr", "u_lim")
    first = preps[0]
    for k, pr in enumerate(preps[1:], 1):
        for key in keys:
            if pr[key] != first[key]:
                raise ValueError(f"simulate_batch: scenario {k} ({pr['scenario']}) has another "
                                 f"{key} ({pr[key]!r}) than scenario 0 ({first[key]!r})")
    n_sched = max(pr["arrays"]["p_sched"].shape[0] for pr in preps)
    stacked = {}
    for name in _ARRAYS:
        parts = [pr["arrays"][name] for pr in preps]
        if name == "p_sched":
            parts = [np.broadcast_to(a, (n_sched, a.shape[1])) for a in parts]
        stacked[name] = np.ascontiguousarray(np.stack(parts))
    out = np.zeros((len(preps), 3), dtype=np.int64)
    wall0 = time.perf_counter()
    _fly_batch(info.position_law, info.attitude_law, info.online, first["lr"], first["u_lim"],
               first["dt"], first["n_steps"], first["pos_every"], first["att_every"],
               first["log_every"], *[stacked[n] for n in _ARRAYS], out)
    wall = (time.perf_counter() - wall0) / len(preps)
    return [_finish(pr, {n: stacked[n][i] for n in _LOGS}, int(out[i, 0]), int(out[i, 1]),
                    int(out[i, 2]), wall) for i, pr in enumerate(preps)]
