"""``QuadmracTrack-v0``: one quadrotor tracking a scenario's trajectory (docs/gym.md).

The physics is the package's own: the RK4 plant, the world step (disturbances, uncertainty,
wind, faults, payload) at the scenario's dt, compiled (:mod:`quadmrac.gym.kernels`); the
action is held for one env step (default: the scenario's position period, 10 ms).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..sim.loop import DIVERGENCE_REASONS
from .fleet import OBS_HIGH, Fleet, check_noise

_OPTIONS = ("init_noise", "sensor_seed")


def reset_noise(options, default: float) -> float:
    """The reset's init_noise: ``options["init_noise"]`` or the env's; unknown keys refused."""
    if not options:
        return default
    for key in options:
        if key not in _OPTIONS and key != "reset_mask":
            raise ValueError(f"reset options: unknown key {key!r}; allowed: "
                             f"{', '.join(_OPTIONS)}")
    return check_noise(options["init_noise"]) if "init_noise" in options else default


def check_sensor_seed(seed):
    """``options["sensor_seed"]``: None, or an integer in [0, 2^64)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
            or not 0 <= int(seed) < 2 ** 64:
        raise ValueError(f"reset options: sensor_seed must be an integer in [0, 2^64) or "
                         f"None, got {seed!r}")
    return int(seed)


def truth_info(fleet: Fleet, i=slice(None)) -> dict:
    """With sensors (the observation is the estimate's): the true state and the observation
    of the truth (what the reward is computed from), for diagnostics."""
    return {"state": fleet.xs[i].copy(), "true_obs": fleet.tobs[i].copy()}


def spaces_of(fleet: Fleet) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one vehicle."""
    obs = spaces.Box(-OBS_HIGH, OBS_HIGH, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(fleet.n_a,), dtype=np.float32)
    return obs, act


class QuadmracTrackEnv(gym.Env):
    """Track ``scenario``'s trajectory with one quadrotor.

    Parameters
    ----------
    scenario : str, Path or Scenario
        A shipped name, a TOML path or a Scenario. Default ``"helical"``. With the sensors
        and estimator of issue 18 (``[sensors] preset`` or channel tables, ``[estimator]``)
        they fly as in ``simulate``: every plant step, and the inner laws and the rate loop
        get the estimate; the observation is then the estimate's (the latest, from the env
        step's last plant step) and the reward the truth's; ``info`` has the true ``state``
        and ``true_obs`` (the observation of the truth). Each episode's sensors are seeded by
        a draw of the reset's generator (``info["sensor_seed"]`` at reset), or by
        ``reset(options={"sensor_seed": n})`` (``simulate`` flies the scenario's ``seed``).
        The issue-12 ``[sensors]`` noise keys: only the inner laws see them; the observation
        is the true state's.
    profile : {"tuned", "paper"}
        The profile of the inner stack (``inner``).
    action : {"rates", "moments", "offset"} or None
        ``"rates"`` (default without ``inner``): normalised collective thrust and body rates,
        flown by the compiled P rate loop; ``"moments"``: thrust and body moments;
        ``"offset"`` (the default, and the only choice, with ``inner``): a position offset
        of the inner stack's reference.
    inner : str or None
        A quadmrac stack (``quadmrac controllers``) that flies the vehicle; the policy moves
        its reference position by up to ``OFFSET_M`` per axis.
    step_dt : float or None
        Seconds per env step, a whole multiple of the scenario's dt; default its position
        period.
    duration : float or None
        Episode length [s] (truncation); default the scenario's duration.
    init_noise : float
        Multiplies the reset's random initial offset bounds (0: the scenario's own initial
        state).
    weights : folder or dict, optional
        Networks for a neural inner stack (default: the shipped ones).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario="helical", profile: str = "tuned", action=None, inner=None,
                 step_dt=None, duration=None, init_noise: float = 1.0, weights=None,
                 render_mode=None):
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no rendering), got {render_mode!r}")
        self.fleet = Fleet(1, scenario, profile, action, inner, step_dt, duration,
                           init_noise, weights)
        self.observation_space, self.action_space = spaces_of(self.fleet)
        self.render_mode = None
        self._active = np.ones(1, dtype=np.bool_)
        self._idle = np.zeros(1, dtype=np.bool_)
        self._done = None  # None: never reset

    # ----- the Gymnasium API ------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        f = self.fleet
        noise = reset_noise(options, f.init_noise)
        f.reset_vehicle(0, self.np_random, noise,
                        check_sensor_seed((options or {}).get("sensor_seed")))
        f.run(self._idle)
        self._done = False
        info = {"t": 0.0}
        if f.sensing:
            info.update(truth_info(f, 0), sensor_seed=int(f.sensor_seeds[0]))
        return f.obs[0].copy(), info

    def step(self, action):
        if self._done is None:
            raise RuntimeError("QuadmracTrackEnv.step: call reset() first")
        if self._done:
            raise RuntimeError("QuadmracTrackEnv.step: the episode has ended (terminated or "
                               "truncated); call reset()")
        f = self.fleet
        f.set_actions(action, batch=False)
        f.run(self._active)
        status = int(f.status[0])
        terminated = status != 0
        truncated = not terminated and int(f.ks[0, 1]) >= f.n_act
        self._done = terminated or truncated
        info = {"t": float(f.ks[0, 0]) * f.dt}
        if terminated:
            info["diverged_reason"] = DIVERGENCE_REASONS[status]
        if f.sensing:
            info.update(truth_info(f, 0))
        return f.obs[0].copy(), float(f.rew[0]), terminated, truncated, info

    # ----- extras ----------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The plant state [p, v, q (scalar first), w] (a copy)."""
        return self.fleet.xs[0].copy()

    @property
    def time(self) -> float:
        """Seconds flown in this episode."""
        return float(self.fleet.ks[0, 0]) * self.fleet.dt

    def hover_action(self) -> np.ndarray:
        """The action that holds the vehicle at rest where it is (float64; see Fleet)."""
        return self.fleet.hover_action(0)
