"""Flights: prepare the arrays of a scenario and a controller stack (:mod:`quadmrac.sim.prepare`),
run the compiled loop (:mod:`quadmrac.sim.loop`), return a :class:`~quadmrac.sim.flightlog.FlightLog`.

Before the flight, only the desired trajectory is sampled (at the position-law ticks, as the
rows the laws read: p, v, a, jerk, yaw, yaw rate, yaw acceleration); everything that acts on
the vehicle is evaluated inside the loop by the world step. A flight's memory is therefore
the reference table and the log, both proportional to its duration; a flight whose arrays
would exceed the size budget (:mod:`quadmrac.budget`: 2 GiB, or the environment variable
``QUADMRAC_MAX_FLIGHT_BYTES``) is refused before anything is allocated.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ..control.law import Law, LawSpec
from ..control.stacks import get_stack
from ..sensing.sensors import I_ON, Sensing
from . import loop
from . import prepare as P
from .flightlog import FlightLog
from .step import N_CALLS

# the preparation is public in sim.prepare; these names stay for code written against them
_networks, _period, _robust, _world, _prepare = (P.networks, P.period, P.robust_law, P.world,
                                                 P.prepare)
_check_size, _flight_bytes, _duration = P._check_size, P._flight_bytes, P._duration
FlightTooLargeError, scenario_arg = P.FlightTooLargeError, P.scenario_arg


def _senses(prep: dict) -> bool:
    """Whether the flight has the sensors and estimator of sensing/ (else its loop is compiled
    without them)."""
    return prep["sensing"].icfg[I_ON] != 0


def _calls(prep: dict):
    a = prep["arrays"]
    return loop.call_table(prep["stack"], prep["pos_law"], prep["att_law"], prep["sensing"],
                           a["ref"], a["log_pos"], a["log_att"])


def _fly_args(prep: dict, calls) -> tuple:
    """The flight loop's arguments for a prepared flight and its call table."""
    a = prep["arrays"]
    return (prep["pos_law"], prep["att_law"], prep["stack"].attitude is not None, a["p_nom"],
            prep["world"], prep["sensing"], a["x0"], prep["dt"], prep["n_steps"],
            prep["pos_every"], prep["att_every"], prep["log_every"], a["ref"],
            *[a[n] for n in loop.LOGS], calls)


def _fly_one(prep: dict):
    fly = loop.kernels()[0]
    loop.announce_parts(prep["stack"], _senses(prep), fly)
    calls = _calls(prep)
    return fly(*_fly_args(prep, calls))


def _split_log(law: LawSpec | None, values: np.ndarray, refs: tuple):
    """(reference-model outputs (n, 3) or NaN, other columns, their names) of one law's log."""
    n = values.shape[0]
    ref = np.full((n, 3), np.nan)
    if law is None:
        return ref, np.zeros((n, 0)), []
    names = list(law.log_names)
    if all(r in names for r in refs):
        ref = values[:, [names.index(r) for r in refs]]
    keep = [i for i, nm in enumerate(names) if nm not in refs]
    return ref, values[:, keep], [names[i] for i in keep]


def _finish(prep: dict, a: dict, n_filled: int, status: int, k_end: int, wall: float) -> FlightLog:
    stack, dt = prep["stack"], prep["dt"]
    n = n_filled
    t_log = np.arange(n) * prep["log_every"] * dt
    # the reference rows at the log ticks (every log tick is a position tick)
    ref = prep["arrays"]["ref"][::prep["log_every"] // prep["pos_every"]][:n]
    pos_ref, pos_rest, pos_names = _split_log(stack.position, a["log_pos"][:n],
                                              ("ref_x", "ref_y", "ref_z"))
    q_ref, att_rest, att_names = _split_log(stack.attitude, a["log_att"][:n],
                                            ("ref_q1", "ref_q2", "ref_q3"))
    return FlightLog(
        t=t_log, state=a["log_x"][:n], pos_des=ref[:, 0:3], vel_des=ref[:, 3:6],
        yaw_des=ref[:, 12], pos_ref=pos_ref, q_des=a["log_qd"][:n], q_ref=q_ref,
        u_cmd=a["log_ucmd"][:n], u_applied=a["log_uapp"][:n], rotor_speeds=a["log_w"][:n],
        force_dist=a["log_force"][:n], torque_dist=a["log_torque"][:n],
        adaptive=np.hstack([pos_rest, att_rest]), adaptive_names=pos_names + att_names,
        scenario=prep["scenario"].name, controller=stack.name, duration_s=prep["duration"],
        max_control=prep["params"].max_control, w_max=prep["params"].w_max, diverged=status != 0,
        diverged_time=(k_end * dt if status else None),
        diverged_reason=loop.DIVERGENCE_REASONS[status], wall_s=wall,
        settle_s=prep["scenario"].settle_s, profile=stack.profile,
        **_sensing_columns(prep, a, n),
    )


def _sensing_columns(prep: dict, a: dict, n: int) -> dict:
    """FlightLog's estimate and measurement columns: the state the laws were given and the
    last delivered measurement (issue-18 sensors), None where the flight has no sensors."""
    sc = prep["scenario"]
    new = sc.sensing is not None
    legacy = sc.environment is not None and sc.environment.sensors is not None
    return {"state_est": a["log_xhat"][:n] if new or legacy else None,
            "measurement": a["log_meas"][:n] if new else None}


def simulate(scenario, controller, duration: float | None = None, weights=None,
             profile: str = "paper") -> FlightLog:
    """Fly one scenario with one controller stack.

    Parameters
    ----------
    scenario : Scenario, str or Path
        What to fly: vehicle, trajectory, disturbances, rates, duration. A shipped scenario
        name (``"helical"``) or a path to a TOML file is loaded with
        :func:`quadmrac.load_scenario`; any other type is a TypeError naming ``scenario``.
    controller : str or Stack
        A stack name of ``quadmrac controllers`` (``"lqr"``, ``"mrac"``, ...) or a
        :class:`~quadmrac.control.stacks.Stack` of laws, built-in or your own
        (``docs/laws.md``).
    duration : float, optional
        Seconds to fly instead of the scenario's duration.
    weights : str, Path or dict, optional
        Neural stacks only: a folder of trained networks or the dict of
        :func:`quadmrac.control.weights.load_weights`; default: the networks shipped in the
        package.
    profile : {"paper", "tuned"}
        Which design of the named stack: ``"paper"`` the paper's laws and numbers as printed
        (the reproduction record), ``"tuned"`` the same architecture designed to track
        (:mod:`quadmrac.control.tuned`). Ignored when ``controller`` is a Stack.

    Returns
    -------
    FlightLog
        The log at the scenario's log rate; a diverged flight is cut at its divergence and
        says when and why (``diverged_time``, ``diverged_reason``).
    """
    prep = _prepare(scenario_arg(scenario), controller, duration, weights, profile)
    wall0 = time.perf_counter()
    n_filled, status, k_end = _fly_one(prep)
    return _finish(prep, prep["arrays"], n_filled, status, k_end, time.perf_counter() - wall0)


def simulate_each(scenarios, controller, duration: float | None = None, weights=None,
                  profile: str = "paper", sensing_loop: bool = False) -> list[FlightLog]:
    """Fly many scenarios one after the other in this thread, through the single-flight loop
    of :func:`simulate` (what a campaign worker does: the workers are the parallelism, one
    process per core, and a cold run compiles the single-flight loop, not also the parallel
    one). Arguments and logs as for :func:`simulate_batch`, but any scenarios (each
    prepared, flown and logged in turn).

    ``sensing_loop``: kept for callers of the per-stack loops of before (one loop now flies
    every flight, with or without sensors: it changes nothing)."""
    from ..world.scenario import Scenario

    if isinstance(scenarios, (str, os.PathLike, Scenario)) or not hasattr(scenarios, "__len__"):
        raise TypeError(f"scenarios must be a sequence (list or tuple) of scenarios, got "
                        f"{type(scenarios).__name__}")
    stack = get_stack(controller, profile)
    weights = _networks(stack, weights)
    logs = []
    for k, sc in enumerate(scenarios):
        prep = _prepare(scenario_arg(sc, f"scenarios[{k}]"), stack, duration, weights)
        wall0 = time.perf_counter()
        n_filled, status, k_end = _fly_one(prep)
        logs.append(_finish(prep, prep["arrays"], n_filled, status, k_end,
                            time.perf_counter() - wall0))
    return logs


def compile_parts(scenario, controller, profile: str = "paper", laws: bool = True,
                  shared: bool = False, sensing_loop: bool = False) -> None:
    """Compile (or load from the disk cache) parts of the loop a flight of ``scenario`` with
    ``controller`` flies, without the loop: the stack's law functions (``laws``) and the
    functions every loop shares (``shared``: :func:`quadmrac.sim.loop.compile_shared`; with
    the sensors of sensing/ if the scenario has them or ``sensing_loop``). Nothing is flown.
    What a campaign's workers compile before the loops."""
    prep = _prepare(scenario_arg(scenario), controller, 0.05, None, profile)
    a = prep["arrays"]
    if laws:
        loop.compile_laws(prep["stack"], prep["pos_law"], prep["att_law"], a["ref"],
                          a["log_pos"], a["log_att"])
    if shared:
        loop.compile_shared(_fly_args(prep, np.zeros((N_CALLS, 2), dtype=np.int64)),
                            prep["sensing"], _senses(prep) or sensing_loop)


_SAME = ("dt", "n_steps", "pos_every", "att_every", "log_every")


def _stack_laws(laws) -> dict:
    """The fields of many Law values stacked along a leading axis (same widths required)."""
    first = laws[0]
    for k, law in enumerate(laws[1:], 1):
        for f in ("cfg", "icfg", "state", "work"):
            if getattr(law, f).shape != getattr(first, f).shape:
                raise ValueError(f"simulate_batch: vehicle {k}'s law arrays differ in size "
                                 f"from vehicle 0's ({f})")
    return {f: np.ascontiguousarray(np.stack([getattr(law, f) for law in laws]))
            for f in ("cfg", "icfg", "state", "work")}


def simulate_batch(scenarios, controller, duration: float | None = None,
                   weights=None, profile: str = "paper",
                   sensing_loop: bool = False) -> list[FlightLog]:
    """Fly many vehicles in one call, in parallel threads over the cores.

    Parameters
    ----------
    scenarios : sequence of Scenario (or shipped names / TOML paths, as for simulate)
        One per vehicle (different parameters, disturbances, uncertainty, initial states,
        trajectories), all with the same time step, rates and duration. Its length counts
        against the size budget (:mod:`quadmrac.budget`) before any vehicle is prepared.
    controller : str or Stack
        The same controller stack for every vehicle.
    duration, weights, profile
        As for :func:`simulate`.
    sensing_loop : bool
        Fly through the loop compiled with the sensors of sensing/ even vehicles without
        them (the same logs, bit for bit; as for :func:`simulate_each`).

    Returns
    -------
    list of FlightLog
        One per scenario, each exactly the log :func:`simulate` gives for it alone.
    """
    from ..world.scenario import Scenario

    if isinstance(scenarios, (str, os.PathLike, Scenario)) or not hasattr(scenarios, "__len__"):
        raise TypeError(f"scenarios must be a sequence (list or tuple) of scenarios, got "
                        f"{type(scenarios).__name__}")
    if len(scenarios) == 0:
        raise ValueError("simulate_batch needs at least one scenario")
    scenarios = list(scenarios)
    scenarios[0] = scenario_arg(scenarios[0], "scenarios[0]")
    stack = get_stack(controller, profile)
    weights = _networks(stack, weights)
    preps = [_prepare(scenarios[0], stack, duration, weights)]
    _check_size(preps[0]["arrays"]["ref"].shape[0], preps[0]["arrays"]["log_x"].shape[0], stack,
                preps[0]["duration"], len(scenarios))  # before the other vehicles allocate
    scenarios[1:] = [scenario_arg(sc, f"scenarios[{k}]") for k, sc in enumerate(scenarios[1:], 1)]
    preps += [_prepare(sc, stack, duration, weights) for sc in scenarios[1:]]
    first = preps[0]
    for k, pr in enumerate(preps[1:], 1):
        for key in _SAME:
            if pr[key] != first[key]:
                raise ValueError(f"simulate_batch: scenario {k} ({pr['scenario'].name}) has "
                                 f"another {key} ({pr[key]!r}) than scenario 0 ({first[key]!r})")
    n_rows = max(pr["world"].table.shape[0] for pr in preps)
    n_wind = max(pr["world"].wind.shape[0] for pr in preps)
    for k, pr in enumerate(preps[1:], 1):
        if pr["world"].buf.shape != first["world"].buf.shape:
            raise ValueError(f"simulate_batch: scenario {k} ({pr['scenario'].name}) has "
                             "another sensors.delay_s than scenario 0")
        if any(pr["arrays"][n].shape != first["arrays"][n].shape for n in loop.LOGS):
            raise ValueError(f"simulate_batch: scenario {k} ({pr['scenario'].name}) has "
                             "other sensors (sensors or none) than scenario 0")
        for f in Sensing._fields:
            if getattr(pr["sensing"], f).shape != getattr(first["sensing"], f).shape:
                raise ValueError(f"simulate_batch: scenario {k} ({pr['scenario'].name}) has "
                                 "other sensors (rates, delays, or none) than scenario 0")
    sens = [np.ascontiguousarray(np.stack([getattr(pr["sensing"], f) for pr in preps]))
            for f in Sensing._fields]
    worlds = [_world(sc, pr["world"].p0, pr["duration"], pr["arrays"]["ref"], n_rows, n_wind)
              for pr, sc in zip(preps, scenarios)]
    pos, att = _stack_laws([pr["pos_law"] for pr in preps]), _stack_laws([pr["att_law"] for pr in preps])
    arr = {name: np.ascontiguousarray(np.stack([pr["arrays"][name] for pr in preps]))
           for name in ("p_nom", "x0", "ref") + loop.LOGS}
    out = np.zeros((len(preps), 3), dtype=np.int64)
    pl, al = first["pos_law"], first["att_law"]
    batch = loop.kernels()[1]
    loop.announce_parts(stack, _senses(first), batch, "the parallel flight loop (every stack's)")
    # the call table for what the batch passes: vehicle 0's rows of the stacked copies (their
    # flags may differ from the first flight's own arrays: a read-only cfg is stacked writable)
    calls = loop.call_table(
        stack, Law(pl.id, pl.output, *(pos[f][0] for f in ("cfg", "icfg", "state", "work"))),
        Law(al.id, al.output, *(att[f][0] for f in ("cfg", "icfg", "state", "work"))),
        Sensing(*(a[0] for a in sens)), arr["ref"][0], arr["log_pos"][0], arr["log_att"][0])
    wall0 = time.perf_counter()
    batch(
        pl.id, pl.output, pos["cfg"], pos["icfg"], pos["state"], pos["work"],
        al.id, al.output, att["cfg"], att["icfg"], att["state"], att["work"],
        stack.attitude is not None, arr["p_nom"],
        np.stack([w.p0 for w in worlds]), np.stack([w.sched for w in worlds]),
        np.stack([w.table for w in worlds]), np.stack([w.now for w in worlds]),
        np.stack([w.wind for w in worlds]), np.stack([w.env for w in worlds]),
        np.stack([w.buf for w in worlds]), np.stack([w.seed for w in worlds]), *sens,
        arr["x0"],
        first["dt"], first["n_steps"],
        first["pos_every"], first["att_every"], first["log_every"], arr["ref"],
        *[arr[n] for n in loop.LOGS], out, calls)
    wall = (time.perf_counter() - wall0) / len(preps)
    return [_finish(pr, {n: arr[n][i] for n in loop.LOGS}, int(out[i, 0]), int(out[i, 1]),
                    int(out[i, 2]), wall) for i, pr in enumerate(preps)]

