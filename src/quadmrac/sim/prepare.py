"""Flight preparation: everything one flight needs, as arrays and integers (nothing is flown).

Public for every runner of the laws: :mod:`quadmrac.sim.simulate` (flights and batches), the
Gymnasium fleet, the RotorPy adapter, the experiments and the campaigns:

- :func:`networks`: the trained networks a neural stack flies with;
- :func:`period`: a law's tick period;
- :func:`robust_law`: a law with the scenario's ``[robust]`` choice;
- :func:`world`: the flight's :class:`~quadmrac.world.world.World`;
- :func:`sensing`: the flight's :class:`~quadmrac.sensing.sensors.Sensing` (issue-18 sensors
  and estimator, or off), its buffers checked against the size budget;
- :func:`prepare`: all of one flight's arrays (reference table, laws, world, log), refused
  before anything is allocated if they would exceed the size budget (:mod:`quadmrac.budget`:
  2 GiB, or the environment variable ``QUADMRAC_MAX_FLIGHT_BYTES``).
"""

from __future__ import annotations

import os

import numpy as np

from .. import budget
from .. import ticks as timing
from ..control import robust
from ..control.law import LawSpec, make_law
from ..control.stacks import Stack, get_stack
from ..model.params import QuadrotorParams
from ..model.plant import N_STATE
from ..sensing import config as sensing_config
from ..sensing.ekf import N_X
from ..sensing.sense import make_sensing
from ..sensing.sensors import PEND_W, Sensing
from ..world.environment import wind_table
from ..world.world import env_array, make_world


# the size budget (quadmrac.budget, its limit read from the environment at each check);
# FlightTooLargeError is its error (a ValueError)
FlightTooLargeError = budget.BudgetError


def scenario_arg(scenario, name: str = "scenario"):
    """``scenario`` as a Scenario: a Scenario itself, or a shipped name or a .toml path
    (:func:`~quadmrac.world.scenario.load_scenario`); anything else a TypeError naming
    ``name``."""
    from ..world.scenario import Scenario, load_scenario

    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, os.PathLike)):
        return load_scenario(scenario)
    raise TypeError(f"{name} must be a Scenario, a shipped scenario name or a .toml path, "
                    f"got {type(scenario).__name__} {scenario!r:.60}")


def _duration(scenario, duration) -> float:
    if duration is not None and (isinstance(duration, bool) or not isinstance(
            duration, (int, float, np.integer, np.floating))):
        raise TypeError(f"duration must be a number of seconds or None, got "
                        f"{type(duration).__name__} {duration!r:.60}")
    duration = float(scenario.duration if duration is None else duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0, got {duration!r}")
    return duration


def networks(stack: Stack, weights):
    """The networks a neural stack flies with: ``weights`` (a dict of load_weights, or a
    folder), or by default the shipped networks of the stack's profile (tuned stacks: the
    networks trained for the tuned loop, weights/tuned).

    Networks trained for the other profile are refused in one line, except the other
    profile's shipped default (what a caller loads when it was given no folder): the stack's
    own shipped networks are used instead."""
    if not stack.neural:
        return None
    from pathlib import Path

    if not (weights is None or isinstance(weights, (dict, str, os.PathLike))):
        raise TypeError(f"weights must be a folder, a dict of load_weights or None, got "
                        f"{type(weights).__name__} {weights!r:.60}")
    if isinstance(weights, dict) and not {"position", "attitude_controllers", "profile",
                                          "attitude_sample_time"} <= set(weights):
        raise ValueError("weights: a dict must be what load_weights returns (keys position, "
                         "attitude_controllers, attitude_sample_time, profile, ...)")
    if isinstance(weights, (str, os.PathLike)) and not os.fspath(weights):
        raise ValueError("weights must be a folder path, got ''")

    from ..control.networks import WeightsError
    from ..control.weights import load_weights, shipped_dir

    profile = stack.profile if stack.profile in ("paper", "tuned") else "paper"
    try:
        nets = weights if isinstance(weights, dict) else load_weights(weights, profile)
    except WeightsError as e:
        raise WeightsError(f"weights {e}") from None
    have = nets.get("profile", "paper")
    if have != profile:
        folder = nets.get("folder")
        if folder is not None and Path(folder) == shipped_dir(have):
            return load_weights(None, profile)
        raise WeightsError(f"{folder}: networks trained for the '{have}' profile; the "
                           f"'{profile}' stack '{stack.name}' needs '{profile}' networks "
                           f"(quadmrac train --profile {profile})")
    return nets


def period(law: LawSpec, rate_hz: float, nets) -> float:
    """A law's tick period [s]: its own (``LawSpec.period``) or 1 / the level's rate."""
    return law.period(nets) if law.period is not None else 1.0 / rate_hz


def _log_width(law: LawSpec | None) -> int:
    return max(len(law.log_names), 1) if law is not None else 1


def _flight_bytes(n_pos: int, n_log: int, stack: Stack) -> int:
    per_log = 8 * (2 * N_STATE + 7 + 4 + 4 + 4 + 4 + 3 + 3 + _log_width(stack.position)
                   + _log_width(stack.attitude))
    return 8 * 15 * n_pos + per_log * n_log


def _check_size(n_pos: int, n_log: int, stack: Stack, duration: float, vehicles: int = 1) -> None:
    """Refuse a flight (or a batch: its arrays are stacked, so about twice each flight's)
    whose arrays would exceed the size budget (:func:`quadmrac.budget.limit`)."""
    need = _flight_bytes(n_pos, n_log, stack) * (1 if vehicles == 1 else 2 * vehicles)
    what = f"duration {duration:g} s" + (f" x {vehicles} vehicles" if vehicles > 1 else "")
    budget.check(what, need, hint="reference samples and log; fly shorter or log at a "
                 "lower rate")


def world(scenario, p0, duration, ref, n_rows=None, n_wind=None):
    """The flight's :class:`~quadmrac.world.world.World`: schedule, disturbances and the
    realistic world of ``scenario.environment`` (Dryden at the path's mean altitude)."""
    env = scenario.environment
    wind = wind_table(env.wind if env else None, duration, float(np.mean(ref[:, 2])),
                      scenario.seed, n_wind)
    return make_world(p0, scenario.uncertainty, scenario.disturbance, n_rows, wind,
                      env_array(env, scenario.seed, scenario.dt), scenario.seed)


def sensing_bytes(scenario, dt: float | None = None) -> int:
    """Bytes of the Sensing arrays of a flight of ``scenario``: the queue of delayed
    measurements and the estimator's ring buffers grow with the sensors' delays (input)."""
    cfg = getattr(scenario, "sensing", None)
    if cfg is None:
        return 0
    _, n_est, n_pos, d_pos, n_hdg, d_hdg = sensing_config.timing(
        cfg, float(scenario.dt if dt is None else dt))
    n_pend = (d_pos // n_pos + 2 if n_pos else 0) + (d_hdg // n_hdg + 2 if n_hdg else 0)
    n_ring = max(d_pos, d_hdg) // n_est + 2
    return 8 * (max(n_pend, 1) * PEND_W + n_ring * (N_X + 15 * 15 + 6)) + 4096


def sensing(scenario, dt: float | None = None, seed: int | None = None) -> Sensing:
    """The flight's :class:`~quadmrac.sensing.sensors.Sensing` (``sense.off()`` without
    ``scenario.sensing``), refused before it is allocated if its buffers (from the sensors'
    delays) exceed the size budget."""
    budget.check("sensors (delays)", sensing_bytes(scenario, dt),
                 hint="give shorter sensors.position.delay_s / sensors.heading.delay_s")
    return make_sensing(scenario, dt, seed)


def prepare(scenario, controller, duration, weights, profile: str = "paper") -> dict:
    """Everything one flight needs, as arrays and integers (nothing is flown here)."""
    stack = get_stack(controller, profile)
    duration = _duration(scenario, duration)
    dt = float(scenario.dt)
    params: QuadrotorParams = scenario.params
    nets = networks(stack, weights)
    pos_every = timing.ticks(period(stack.position, scenario.position_rate_hz, nets), dt,
                             "position-law")
    att_every = (timing.ticks(period(stack.attitude, scenario.attitude_rate_hz, nets), dt,
                              "attitude-law") if stack.attitude is not None else 1)
    log_every = timing.ticks(1.0 / scenario.log_rate_hz, dt, "log")
    if log_every % pos_every:
        raise ValueError("the log period must be a whole multiple of the position-law period")
    n_steps = timing.n_steps(duration, dt)
    n_pos = n_steps // pos_every + 1
    n_log = n_steps // log_every + 1
    _check_size(n_pos, n_log, stack, duration)
    sens = sensing(scenario, dt, scenario.seed)

    ref = scenario.trajectory.sample(np.arange(n_pos) * pos_every * dt).table()
    x0 = np.asarray(scenario.initial_state, dtype=float).copy()
    pos_law = robust_law(stack.position, stack.position.build(params, pos_every * dt, x0, nets),
                      scenario, stack, "position")
    if stack.attitude is not None:
        att_law = robust_law(stack.attitude, stack.attitude.build(params, att_every * dt, x0, nets),
                          scenario, stack, "attitude")
    else:
        att_law = make_law(-1, pos_law.output, (), ())
    p0 = params.to_array()
    wo = world(scenario, p0, duration, ref)
    # the estimate and measurement logs only for a flight with sensors (else 0 rows: the loop
    # skips them, and a batch of 1000 does not allocate, stack and copy them)
    new = scenario.sensing is not None
    legacy = scenario.environment is not None and scenario.environment.sensors is not None
    n_est, n_meas = (n_log if new or legacy else 0), (n_log if new else 0)
    a = {"x0": x0, "ref": np.ascontiguousarray(ref), "p_nom": p0,
         "log_x": np.zeros((n_log, N_STATE)), "log_qd": np.zeros((n_log, 4)),
         "log_ucmd": np.zeros((n_log, 4)), "log_uapp": np.zeros((n_log, 4)),
         "log_w": np.zeros((n_log, 4)), "log_force": np.zeros((n_log, 3)),
         "log_torque": np.zeros((n_log, 3)),
         "log_pos": np.zeros((n_log, _log_width(stack.position))),
         "log_att": np.zeros((n_log, _log_width(stack.attitude))),
         "log_xhat": np.zeros((n_est, N_STATE)), "log_meas": np.full((n_meas, 7), np.nan)}
    return {"stack": stack, "arrays": a, "pos_law": pos_law, "att_law": att_law,
            "world": wo, "sensing": sens, "dt": dt, "n_steps": n_steps, "pos_every": pos_every,
            "att_every": att_every, "log_every": log_every, "duration": duration,
            "params": params, "scenario": scenario}


def robust_law(spec: LawSpec, law, scenario, stack: Stack, level: str):
    """The law with the scenario's [robust] choice for its level over the profile's default
    (build wrote that default); unchanged without a choice or for a law with no adaptive
    parameters (no ``spec.robust``)."""
    if not scenario.robust or spec.robust is None:
        return law
    return spec.robust(law, robust.resolve(scenario.robust, stack.profile)[level])
