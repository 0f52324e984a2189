"""The arrays behind the Gymnasium environments: N vehicles of one scenario, their settings,
their reset (in Python) and their step (one compiled call, :mod:`quadmrac.gym.kernels`).

:class:`~quadmrac.gym.env.QuadmracTrackEnv` is a fleet of one, flown by the serial kernel;
:class:`~quadmrac.gym.vector.QuadmracTrackVectorEnv` a fleet of N, flown by the parallel one.
Both reset a vehicle with the same code and the same draws, so that a vector env equals N
single envs seeded alike. The constants below are the documented scaling, bounds and weights
(docs/gym.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np

from .. import budget
from .. import ticks as timing
from ..control import tuned
from ..control.law import CMD_QD, OUT_ATTITUDE, Law, make_law
from ..control.stacks import PROFILES, UnknownControllerError, get_stack
from ..model.plant import N_STATE, ground_effect_factor
from ..model.quaternion import from_euler, product
from ..sim import loop
from ..sim import calls
from ..sim.step import call_table, world_flags
from ..sim.prepare import networks as _networks
from ..sim.prepare import period as _period
from ..sim.prepare import robust_law as _robust
from ..sim.prepare import sensing as _sensing
from ..sim.prepare import sensing_bytes as _sensing_bytes
from ..sim.prepare import world as _world
from ..sensing.sense import build as _build_sensing
from ..sensing.sensors import Sensing
from ..world.scenario import Scenario, load_scenario
from . import kernels as K

ACTIONS = ("rates", "moments", "offset")

# actions, at |a_i| = 1
RATE_MAX = (2.0 * math.pi, 2.0 * math.pi, math.pi)  # body-rate command [rad/s]
RATE_GAIN = 2.0 * tuned.ATTITUDE_MODEL.zeta * tuned.ATTITUDE_MODEL.wn  # 72 1/s: k_w
OFFSET_M = 0.5  # inner stack: the reference position moves by up to 0.5 m per axis
# observation: divided by these, then clipped to +-OBS_CLIP (rotation matrix and yaw error:
# in [-1, 1] already)
POS_SCALE_M, VEL_SCALE_M_S, RATE_SCALE_RAD_S = 1.0, 1.0, 2.0 * math.pi
ACC_SCALE_M_S2 = 9.81
OBS_CLIP = 5.0
# reward = -(W_POS |e_p| + W_VEL |e_v| + W_EFFORT |a - a_hover|^2), on the scaled, clipped
# observation's errors
W_POS, W_VEL, W_EFFORT = 1.0, 0.1, 0.01
# reset: the scenario's initial state, moved by uniform draws within these bounds (x init_noise)
INIT_POS_M, INIT_VEL_M_S, INIT_ANGLE_RAD = 0.25, 0.25, 0.1

OBS_NAMES = (("e_x", "e_y", "e_z", "e_vx", "e_vy", "e_vz")
             + tuple(f"R{r}{c}" for c in range(1, 4) for r in range(1, 4))
             + ("w_x", "w_y", "w_z", "ad_x", "ad_y", "ad_z", "e_yaw"))
OBS_HIGH = np.array([OBS_CLIP] * 6 + [1.0] * 9 + [OBS_CLIP] * 6 + [1.0], dtype=np.float32)


class GymConfigError(ValueError):
    """A bad environment option: one line naming the option and what is allowed."""


def _fail(what: str, reason: str):
    raise GymConfigError(f"QuadmracTrackEnv: {what} {reason}")


def _scenario(scenario, duration) -> Scenario:
    if isinstance(scenario, (str, Path)):
        sc = load_scenario(scenario)
    elif isinstance(scenario, Scenario):
        sc = scenario
    else:
        _fail("scenario", f"must be a shipped name, a .toml path or a Scenario, got {scenario!r}")
    if duration is not None:
        if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
            _fail("duration", f"must be a finite number > 0 [s] or None, got {duration!r}")
        sc = sc.with_(duration=float(duration))
    return sc


class Fleet:
    """N vehicles flying one scenario with one action mode (options: see the env classes)."""

    def __init__(self, n: int, scenario="helical", profile: str = "tuned", action=None,
                 inner=None, step_dt=None, duration=None, init_noise: float = 1.0,
                 weights=None):
        if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
            _fail("num_envs", f"must be an integer >= 1, got {n!r}")
        if profile not in PROFILES:
            _fail("profile", f"must be one of {', '.join(PROFILES)}, got {profile!r}")
        if action is None:
            action = "offset" if inner is not None else "rates"
        if action not in ACTIONS:
            _fail("action", f"must be one of {', '.join(ACTIONS)}, got {action!r}")
        if (action == "offset") != (inner is not None):
            _fail("action", f"'offset' goes with inner=<stack> and only with it; got "
                  f"action={action!r}, inner={inner!r}")
        self.init_noise = check_noise(init_noise)
        sc = _scenario(scenario, duration)
        self.scenario, self.n, self.action, self.profile = sc, int(n), action, profile
        dt = sc.dt
        pos_every, att_every = sc.position_steps, sc.attitude_steps
        every = pos_every
        if step_dt is not None:
            try:
                every = timing.ticks(float(step_dt), dt, "step_dt")
            except (TypeError, ValueError, OverflowError):
                _fail("step_dt", f"must be a whole multiple of the scenario's dt = {dt:g} s, "
                      f"got {step_dt!r}")
        self.stack = self.nets = None
        if inner is not None:
            try:
                self.stack = get_stack(inner, profile)
            except (UnknownControllerError, TypeError) as e:
                _fail("inner", str(e))
            self.nets = _networks(self.stack, weights)
            pos_every = timing.ticks(_period(self.stack.position, sc.position_rate_hz,
                                             self.nets), dt, "position-law")
            if self.stack.attitude is not None:
                att_every = timing.ticks(_period(self.stack.attitude, sc.attitude_rate_hz,
                                                 self.nets), dt, "attitude-law")
        self.dt, self.every = dt, every
        self.pos_every, self.att_every = pos_every, att_every
        n_steps = timing.n_steps(sc.duration, dt)
        self.n_act = -(-n_steps // every)
        self.step_dt = every * dt
        traj = sc.trajectory
        n_sim = n_steps // pos_every + 1  # simulate's reference rows (and wind altitude)
        n_pos = max(n_sim, (self.n_act * every - 1) // pos_every + 1)
        # the size budget, before anything sized by duration, step_dt or num_envs is made
        self.sensing = sc.sensing is not None  # issue 18: sensors and estimator per vehicle
        per_vehicle = 8 * (7 * N_STATE + K.N_MEM + 2 * sc.params.to_array().shape[0] + 16
                           + 2 * K.N_OBS) + _sensing_bytes(sc, dt)
        budget.check(f"QuadmracTrackEnv: duration {sc.duration:g} s, step_dt {every * dt:g} "
                     f"s, num_envs {self.n}", 8 * 15 * (n_pos + self.n_act + 1)
                     + self.n * per_vehicle, hint="reference tables and vehicle arrays")
        self.ref_pos = np.ascontiguousarray(traj.sample(np.arange(n_pos) * pos_every * dt).table())
        self.ref_env = np.ascontiguousarray(
            traj.sample(np.arange(self.n_act + 1) * every * dt).table())
        params = sc.params
        self.p_nom = params.to_array()
        wo = _world(sc, self.p_nom, sc.duration, self.ref_pos[:n_sim])
        self.world = wo
        static, faulty, sensing = world_flags(wo)
        self.x0 = sc.x0
        u1max = float(params.max_control[0])
        self.n_a = 3 if action == "offset" else 4
        hover = np.zeros(4)
        if action != "offset":
            hover[0] = 2.0 * params.m * params.g / u1max - 1.0
        eff_max = sum(max((1 - h) ** 2, (1 + h) ** 2) for h in hover[:self.n_a])
        c = np.zeros(K.N_CFG)
        c[K.C_DT], c[K.C_U1MAX], c[K.C_KW] = dt, u1max, RATE_GAIN
        c[K.C_RMAX:K.C_RMAX + 3] = RATE_MAX
        c[K.C_MMAX:K.C_MMAX + 3] = params.max_control[1:4]
        c[K.C_OFFSET] = OFFSET_M
        c[K.C_SP:K.C_CLIP + 1] = (POS_SCALE_M, VEL_SCALE_M_S, RATE_SCALE_RAD_S, ACC_SCALE_M_S2,
                                  OBS_CLIP)
        c[K.C_WP], c[K.C_WV], c[K.C_WE] = W_POS, W_VEL, W_EFFORT
        c[K.C_COST_MAX] = (W_POS + W_VEL) * OBS_CLIP * math.sqrt(3.0) + W_EFFORT * eff_max
        c[K.C_HOVER:K.C_HOVER + 4] = hover
        self.cfg, self.u1max = c, u1max
        ic = np.zeros(K.N_ICFG, dtype=np.int64)
        ic[K.I_MODE] = ACTIONS.index(action)
        ic[K.I_EVERY], ic[K.I_POS_EVERY], ic[K.I_ATT_EVERY] = every, pos_every, att_every
        ic[K.I_N_ACT], ic[K.I_N_A] = self.n_act, self.n_a
        ic[K.I_STATIC], ic[K.I_FAULTY] = static, faulty
        ic[K.I_SENSING] = sensing and self.stack is not None  # only inner laws see sensors
        ic[K.I_SEED] = wo.seed[0]
        ic[K.I_POS_ID] = ic[K.I_ATT_ID] = -1
        if self.stack is not None:
            pl, al = self._laws(self.x0)
            ic[K.I_POS_ID], ic[K.I_POS_OUT] = pl.id, pl.output
            ic[K.I_ATT_ID], ic[K.I_ATT_OUT] = al.id, al.output
            ic[K.I_HAS_ATT] = self.stack.attitude is not None
            ic[K.I_LAST] = al.output if self.stack.attitude is not None else pl.output
            budget.check(f"QuadmracTrackEnv: num_envs {self.n} x the inner laws' arrays",
                         self.n * sum(getattr(law, f).nbytes for law in (pl, al)
                                      for f in ("cfg", "icfg", "state", "work")))
            self.laws = {f"{lv}_{f}": np.zeros((self.n,) + getattr(law, f).shape,
                                                getattr(law, f).dtype)
                         for lv, law in (("pos", pl), ("att", al))
                         for f in ("cfg", "icfg", "state", "work")}
        else:
            one = make_law(-1, OUT_ATTITUDE, (), ())
            self.laws = {f"{lv}_{f}": np.zeros((self.n, 1), getattr(one, f).dtype)
                         for lv in ("pos", "att") for f in ("cfg", "icfg", "state", "work")}
        self.icfg = ic
        self.xs = np.zeros((self.n, N_STATE))
        self.mem = np.zeros((self.n, K.N_MEM))
        self.work = np.zeros((self.n, 5, N_STATE))
        self.ks = np.zeros((self.n, 3), dtype=np.int64)  # k, env steps, status
        self.now = np.zeros((self.n, wo.now.shape[0]))
        self.buf = np.zeros((self.n,) + wo.buf.shape)  # the sensors' delay lines
        self.actions = np.zeros((self.n, 4))
        # with sensors: obs is the estimate's, tobs the truth's (the reward's; info)
        self.obs2 = np.zeros((2 if self.sensing else 1, self.n, K.N_OBS), dtype=np.float32)
        self.obs, self.tobs = self.obs2[0], self.obs2[-1]
        # each vehicle's Sensing (stacked), rebuilt at every reset; without sensors a
        # placeholder (kernels: the kernel without sensors does not read it)
        self.sens = (Sensing(*(np.repeat(f[None], self.n, axis=0)
                               for f in _sensing(sc, dt, sc.seed)))
                     if self.sensing else np.zeros((self.n, 1), dtype=np.int64))
        self.sensor_seeds = np.zeros(self.n, dtype=np.uint64)
        self.rew = np.zeros(self.n)
        self.status = self.ks[:, 2]  # a view: the kernel writes it
        self._calls = None  # the kernels' call table (_call_table), and the process it is for
        self._calls_token = None

    # ----- reset, in Python ---------------------------------------------------------------
    def _laws(self, x0):
        sc, st, h = self.scenario, self.stack, self.dt
        pl = _robust(st.position, st.position.build(sc.params, self.pos_every * h, x0,
                                                    self.nets), sc, st, "position")
        if st.attitude is None:
            return pl, make_law(-1, pl.output, (), ())
        al = _robust(st.attitude, st.attitude.build(sc.params, self.att_every * h, x0,
                                                    self.nets), sc, st, "attitude")
        return pl, al

    def initial_state(self, rng: np.random.Generator, noise: float) -> np.ndarray:
        """The scenario's initial state moved by 9 uniform draws in [-1, 1] (always drawn):
        position +-INIT_POS_M, velocity +-INIT_VEL_M_S, roll / pitch / yaw +-INIT_ANGLE_RAD
        (body frame), each x noise; z kept >= 0 (the ground)."""
        d = rng.uniform(-1.0, 1.0, size=9)
        x0 = self.x0.copy()
        if noise > 0.0:
            x0[0:3] += noise * INIT_POS_M * d[0:3]
            x0[2] = max(x0[2], 0.0)
            x0[3:6] += noise * INIT_VEL_M_S * d[3:6]
            a = noise * INIT_ANGLE_RAD * d[6:9]
            q = product(x0[6:10], from_euler(a[0], a[1], a[2]))
            x0[6:10] = q / np.linalg.norm(q)
        return x0

    def reset_vehicle(self, i: int, rng: np.random.Generator, noise: float,
                      sensor_seed=None) -> None:
        """Vehicle i back to t = 0 at a drawn initial state (the inner laws rebuilt for it).
        With sensors, their state and estimator start over at that state, seeded by a draw
        of ``rng`` (after the initial state's), or by ``sensor_seed`` if given (the draw is
        made all the same)."""
        x0 = self.initial_state(rng, noise)
        self.xs[i] = x0
        self.ks[i] = 0
        self.mem[i] = 0.0
        self.mem[i, K.M_PCMD + CMD_QD] = 1.0
        if self.sensing:
            seed = int(rng.integers(0, 2 ** 63))
            if sensor_seed is not None:
                seed = int(sensor_seed)
            sc = self.scenario
            one = _build_sensing(sc.sensing, self.dt, seed, x0, float(sc.params.g))
            for stacked, f in zip(self.sens, one):
                stacked[i] = f
            self.sensor_seeds[i] = seed
            self.mem[i, K.M_XM:K.M_XM + N_STATE] = x0  # the estimator's initial state
        n_p = self.p_nom.shape[0]
        self.now[i, :n_p] = self.world.p0
        self.now[i, n_p:] = 0.0
        if self.stack is not None:
            for lv, law in zip(("pos", "att"), self._laws(x0)):
                for f in ("cfg", "icfg", "state", "work"):
                    self.laws[f"{lv}_{f}"][i] = getattr(law, f)

    # ----- step, compiled -----------------------------------------------------------------
    def _call_table(self) -> np.ndarray:
        """The kernels' call table (sim.step.call_table): the inner stack's ticks and the
        estimator for the types the kernel passes (vehicle 0's rows; made once, into
        ``icfg``)."""
        if self._calls is None or self._calls_token != calls.TOKEN:  # (this process' addresses)
            st, lw, ic = self.stack, self.laws, self.icfg
            sens = Sensing(*(f[0] for f in self.sens)) if self.sensing else None
            loop.announce_parts(st, self.sensing)
            if st is None:
                self._calls = call_table(None, None, None, None, None, sens)
            else:
                laws = [Law(int(ic[K.I_POS_ID + 2 * j]), int(ic[K.I_POS_OUT + 2 * j]),
                            *(lw[f"{lv}_{f}"][0] for f in ("cfg", "icfg", "state", "work")))
                        for j, lv in enumerate(("pos", "att"))]
                self._calls = call_table(st.position, st.attitude, *laws,
                                         np.zeros((1, 15)), sens)
            self.icfg[K.I_CALLS:K.N_ICFG] = self._calls.ravel()
            self._calls_token = calls.TOKEN
        return self._calls

    def run(self, active: np.ndarray, threads: int = 0) -> None:
        """One env step of the active vehicles with ``self.actions``; every vehicle's
        observation into ``self.obs``, reward into ``self.rew``, status into ``self.status``.
        ``threads`` 0: the serial kernel; n >= 1: the parallel kernel on n Numba threads."""
        wo, lw = self.world, self.laws
        self._call_table()
        args = (self.icfg, self.cfg, self.p_nom, self.ref_pos, self.ref_env, wo.p0, wo.sched,
                wo.table, self.now, wo.wind, wo.env, self.buf, lw["pos_cfg"],
                lw["pos_icfg"], lw["pos_state"], lw["pos_work"], lw["att_cfg"], lw["att_icfg"],
                lw["att_state"], lw["att_work"], self.xs, self.mem, self.work, self.ks,
                self.actions, active, self.sens, self.obs2, self.rew)
        serial, parallel = K.kernels(sensing=self.sensing)
        what = "the Gymnasium step (every stack's" + (", with sensors)" if self.sensing else ")")
        if threads == 0:
            loop.announce(serial, what)
            serial(*args)
            return
        loop.announce(parallel, "the parallel " + what[4:])
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            parallel(*args)
        finally:
            numba.set_num_threads(before)

    def set_actions(self, actions, batch: bool) -> None:
        """Actions as float64, clipped to [-1, 1]; refused if of the wrong shape or not finite."""
        a = np.asarray(actions, dtype=np.float64)
        shape = (self.n, self.n_a) if batch else (self.n_a,)
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape} (action '{self.action}'), got "
                             f"{a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("action must be finite, got a NaN or inf")
        self.actions[:, :self.n_a] = np.clip(a, -1.0, 1.0).reshape(self.n, self.n_a)

    def hover_action(self, i: int = 0) -> np.ndarray:
        """The action that holds vehicle i at rest where it is, level (float64: exact): thrust
        m g / f_GE(z) with the scenario's parameters, no rates or moments; zero offset with an
        inner stack."""
        a = np.zeros(self.n_a)
        if self.action != "offset":
            p = self.scenario.params
            f = ground_effect_factor(float(self.xs[i, 2]), self.p_nom)
            a[0] = 2.0 * p.m * p.g / (f * self.u1max) - 1.0
        return a


def check_threads(threads) -> int:
    """The vector env's Numba threads: an integer in [1, NUMBA_NUM_THREADS], or None (all)."""
    top = numba.config.NUMBA_NUM_THREADS
    if threads is None:
        return top
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) \
            or not 1 <= threads <= top:
        _fail("threads", f"must be an integer in [1, {top}] (NUMBA_NUM_THREADS) or None, "
              f"got {threads!r}")
    return int(threads)


def check_noise(noise) -> float:
    if isinstance(noise, bool) or not isinstance(noise, (int, float, np.integer, np.floating)) \
            or not math.isfinite(noise) or noise < 0:
        _fail("init_noise", f"must be a finite number >= 0, got {noise!r}")
    return float(noise)
