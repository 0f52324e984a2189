"""``QuadmracTrack-v0`` for many vehicles: a :class:`gymnasium.vector.VectorEnv` whose step is
one compiled, parallel call over the vehicles (:func:`quadmrac.gym.kernels.step_parallel`).

Autoreset is Gymnasium 1.x's default, ``AutoresetMode.NEXT_STEP``: a vehicle that terminates
or truncates at step t returns its last observation then; at step t + 1 it is reset (its
action ignored), returning its first observation, reward 0, terminated = truncated = False.
Vehicle i draws its resets from its own generator, seeded ``seed + i`` by
``reset(seed=seed)``, exactly as N :class:`~quadmrac.gym.env.QuadmracTrackEnv` seeded
``seed, seed + 1, ...`` would (and as Gymnasium's SyncVectorEnv seeds them).
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .env import check_sensor_seed, reset_noise, spaces_of, truth_info
from .fleet import Fleet, check_threads


class QuadmracTrackVectorEnv(VectorEnv):
    """``num_envs`` vehicles of :class:`~quadmrac.gym.env.QuadmracTrackEnv` (same options).

    With the sensors of issue 18, each vehicle has its own (seeded by a draw of its own
    generator at each reset, or ``options["sensor_seed"]``: an int, vehicle i seeded
    sensor_seed + i, or a list), so the vehicles equal N single envs with sensors too; the
    observation is the estimate's, ``info`` has ``state`` and ``true_obs`` (num_envs rows).

    ``threads``: how many Numba threads step the vehicles (the same numbers whatever the
    count). Default 1: every parallel step waits for all its threads to be scheduled, and
    on this shared machine two threads made a step ten times slower than one (docs/gym.md
    "Speed"); give more (None: all of NUMBA_NUM_THREADS) on idle cores."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 256, scenario="helical", profile: str = "tuned",
                 action=None, inner=None, step_dt=None, duration=None,
                 init_noise: float = 1.0, weights=None, render_mode=None, threads=1):
        self.threads = check_threads(threads)
        if render_mode is not None:
            raise ValueError(f"render_mode must be None (no rendering), got {render_mode!r}")
        self.fleet = Fleet(num_envs, scenario, profile, action, inner, step_dt, duration,
                           init_noise, weights)
        self.num_envs = self.fleet.n
        self.single_observation_space, self.single_action_space = spaces_of(self.fleet)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self._rngs = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._reset_done = False

    def _rng(self, i: int):
        if self._rngs[i] is None:
            self._rngs[i] = seeding.np_random()[0]
        return self._rngs[i]

    def reset(self, *, seed=None, options=None):
        """Reset every vehicle (or those of ``options["reset_mask"]``). ``seed``: None (each
        vehicle's generator goes on), an int (vehicle i seeded seed + i) or a list."""
        super().reset(seed=seed)
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed: a list must have num_envs = {n} items, got {len(seeds)}")
        mask = np.ones(n, dtype=np.bool_)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=np.bool_)
            if mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must have shape ({n},), got {mask.shape}")
        noise = reset_noise(options, self.fleet.init_noise)
        s_seed = (options or {}).get("sensor_seed")
        if s_seed is None or isinstance(s_seed, (int, np.integer)):
            s_seeds = [None if s_seed is None else check_sensor_seed(s_seed) + i
                       for i in range(n)]
        else:
            s_seeds = [check_sensor_seed(s) for s in s_seed]
            if len(s_seeds) != n:
                raise ValueError(f"reset options: sensor_seed: a list must have num_envs = {n} "
                                 f"items, got {len(s_seeds)}")
        f = self.fleet
        for i in np.flatnonzero(mask):
            if seeds[i] is not None:
                self._rngs[i] = seeding.np_random(seeds[i])[0]
            f.reset_vehicle(i, self._rng(i), noise, s_seeds[i])
        self._autoreset[mask] = False
        f.run(np.zeros(n, dtype=np.bool_), self.threads)
        self._reset_done = True
        info = {}
        if f.sensing:
            info = {**truth_info(f), "sensor_seed": f.sensor_seeds.copy()}
        return f.obs.copy(), info

    def step(self, actions):
        if not self._reset_done:
            raise RuntimeError("QuadmracTrackVectorEnv.step: call reset() first")
        f = self.fleet
        f.set_actions(actions, batch=True)
        again = self._autoreset
        for i in np.flatnonzero(again):
            f.reset_vehicle(i, self._rng(i), f.init_noise)
        f.run(~again, self.threads)
        terminated = f.status != 0
        truncated = ~terminated & (f.ks[:, 1] >= f.n_act) & ~again
        self._autoreset = terminated | truncated
        info = {"status": f.status.copy()}
        if f.sensing:
            info.update(truth_info(f))
        return f.obs.copy(), f.rew.copy(), terminated, truncated, info

    # ----- extras ----------------------------------------------------------------------
    @property
    def states(self) -> np.ndarray:
        """The plant states (num_envs, 13) (a copy)."""
        return self.fleet.xs.copy()

    def hover_actions(self) -> np.ndarray:
        """Each vehicle's hover action (num_envs, n_a), float64."""
        return np.stack([self.fleet.hover_action(i) for i in range(self.num_envs)])
