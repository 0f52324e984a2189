"""The compiled step of the Gymnasium environments: one env step of many vehicles in one call.

:func:`step_serial` (one vehicle, :class:`~quadmrac.gym.env.QuadmracTrackEnv`) and
:func:`step_parallel` (threads over vehicles, :class:`~quadmrac.gym.vector.QuadmracTrackVectorEnv`)
are the same function compiled twice. For each active vehicle they hold the action for
``every`` plant steps and run, per plant step k (the order of :mod:`quadmrac.sim.loop`):

    sensors and estimator (issue 18, if the scenario has them: :func:`quadmrac.sensing.sense.sense`
    every plant step, inside the shared command) ->
    command (rates: the P rate loop at the attitude ticks; moments: at the env step's start;
    offset: the inner stack's position and attitude laws at their ticks, on the reference
    moved by the action, seeing the issue-18 estimate, or the issue-12 sensors' measurement
    if the scenario has those; the rate loop sees the issue-18 estimate too) ->
    allocation (eq. 18, nominal parameters) -> rotor faults -> world step (true parameters,
    disturbance and wind at t = k dt) -> RK4 plant step -> the loop's divergence checks.

The inner stack's command, the actuation and the plant step are the cascade step of
:mod:`quadmrac.sim.step`, the flight loop's own (so a vehicle flies exactly as ``simulate``).

Then, for every vehicle (active or just reset), the observation and the step cost: with the
issue-18 sensors the observation is the estimate's (the latest: from the env step's last plant
step; at a reset, the estimator's initial state) and the cost the true state's (its
observation into ``obs[1]``). A vehicle
whose step diverged keeps the last state that passed the checks (as the flight loop's log
ends there), so its observation stays finite.

Layouts (one row per vehicle): ``xs`` (N, 13) plant states; ``mem`` (N, N_MEM) command memory
(see the M_* offsets); ``work`` (N, 5, 13) RK4 scratch; ``ks`` (N, 3) [plant step k, env steps
taken, the last step's status]; ``now`` (N, n_p + 6) the world's parameters, force and torque over the current plant
step; ``buf`` (N, delay + 1, 13) the sensors' delay lines. ``cfg`` / ``icfg`` (the C_* / I_*
indices) and the world's other arrays are shared. ``sens``: a
:class:`~quadmrac.sensing.sensors.Sensing` whose arrays are stacked (N, ...), each vehicle's
own (rebuilt and seeded at its reset, in Python); without issue-18 sensors, a placeholder
array (the kernel compiled without sensors never reads it). ``obs`` (1, N, 22) float32, the observations; with issue-18 sensors
(2, N, 22): the estimate's, then the truth's. ``rew`` (N,) the rewards. (Not a tuple of these:
in a parallel loop, an item written into an array taken from a tuple argument is lost, Numba
0.68; writes through a view of it are kept, as the Sensing's are.) With the issue-12 [sensors], the noise of every vehicle
comes from Numba's random stream of the thread that steps it, seeded at each vehicle's reset
(k = 0) with the scenario's seed: one env flies exactly as ``simulate``, but the vehicles of a
vector env share a stream per thread (their noise is not that of N single envs).
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit, prange
from ..control.law import CMD_WIDTH, OUT_MOMENTS, REF_A, REF_P, REF_V, REF_YAW, Law
from ..model.params import P_CAP, P_DRAG, P_JXX, P_JYY, P_JZZ, P_MODEL
from ..model.plant import N_STATE
from ..sim import loop
from ..sensing.sensors import I_ON, Sensing
from ..sim.step import N_CALLS, actuate, advance, command
from ..world.world import World

MODE_RATES, MODE_MOMENTS, MODE_OFFSET = 0, 1, 2

# icfg: integers
I_MODE, I_EVERY, I_POS_EVERY, I_ATT_EVERY, I_N_ACT, I_HAS_ATT = range(6)
I_POS_ID, I_POS_OUT, I_ATT_ID, I_ATT_OUT, I_LAST, I_STATIC, I_FAULTY, I_N_A = range(6, 14)
I_SENSING, I_SEED = 14, 15  # the sensors' seed (World.seed) rides here: 30 arguments at most
# (a call with more is *args in Python 3.11, which Numba cannot inline); so does the inner
# stack's call table (sim.step.call_table, flat: address and digest of each row)
I_CALLS = 16
N_ICFG = I_CALLS + 2 * N_CALLS

# cfg: floats
C_DT, C_U1MAX, C_KW = 0, 1, 2
C_RMAX = 3  # (3) body-rate command at |a| = 1 [rad/s]
C_MMAX = 6  # (3) body moments at |a| = 1 [N m]
C_OFFSET = 9  # reference offset at |a| = 1 [m] (inner stack)
C_SP, C_SV, C_SW, C_SA, C_CLIP = 10, 11, 12, 13, 14  # observation scales and clip
C_WP, C_WV, C_WE, C_COST_MAX = 15, 16, 17, 18  # reward weights, largest step cost
C_HOVER = 19  # (4) the effort's zero: the hover action out of ground effect
N_CFG = 23

# mem: per-vehicle command memory
M_U, M_W, M_WR, M_PCMD = 0, 4, 8, 12
M_ACMD = M_PCMD + CMD_WIDTH  # 25: the command vector carries the achieved U (CMD_UACH)
M_REF, M_XN, M_XM = M_ACMD + 4, M_ACMD + 19, M_ACMD + 19 + N_STATE
N_MEM = M_XM + N_STATE  # 70

N_OBS = 22


@njit(cache=True)
def _rate_tick(c, p, x, a, u):
    """Body moments of the P rate loop: U = J k_w (w_c - w) + Ca w (+ w x J w for the rigid
    body), nominal parameters; its rate error decays at k_w [1/s] when the model holds."""
    kw = c[C_KW]
    for j in range(3):
        wc = a[1 + j] * c[C_RMAX + j]
        u[1 + j] = p[P_JXX + j] * kw * (wc - x[10 + j]) + p[P_DRAG] * p[P_CAP + j] * x[10 + j]
    if p[P_MODEL] == 1.0:
        wx, wy, wz = x[10], x[11], x[12]
        jx, jy, jz = p[P_JXX], p[P_JYY], p[P_JZZ]
        u[1] += wy * jz * wz - wz * jy * wy
        u[2] += wz * jx * wx - wx * jz * wz
        u[3] += wx * jy * wy - wy * jx * wx


def _advance_py(ic, c, p_nom, ref_pos, ref_env, wo, se, pl, al, x, m, work, kk, a):
    """One env step of one vehicle (``ic[I_EVERY]`` plant steps); the divergence status."""
    mode = ic[I_MODE]
    calls = ic[I_CALLS:N_ICFG]  # the inner stack's call table (sim.step.call_table), flat
    estimating = False  # issue-18 sensors: laws and rate loop see the estimate
    if se is not None:  # (None: a kernel without sensors; the branch is pruned)
        estimating = se.icfg[I_ON] != 0
    pos_every, att_every = ic[I_POS_EVERY], ic[I_ATT_EVERY]
    has_att = ic[I_HAS_ATT] != 0
    static, faulty, sensing = ic[I_STATIC] != 0, ic[I_FAULTY] != 0, ic[I_SENSING] != 0
    dt = c[C_DT]
    n_p = wo.p0.shape[0]
    p = wo.now[:n_p]
    force = wo.now[n_p:n_p + 3]
    torque = wo.now[n_p + 3:n_p + 6]
    u = m[M_U:M_U + 4]
    w = m[M_W:M_W + 4]
    wr = m[M_WR:M_WR + 4]
    pcmd = m[M_PCMD:M_PCMD + CMD_WIDTH]
    acmd = m[M_ACMD:M_ACMD + 4]
    row = m[M_REF:M_REF + 15]
    rows = row.reshape((1, 15))  # the command reads row 0 of a 2-d reference
    xn = m[M_XN:M_XN + N_STATE]
    xm = m[M_XM:M_XM + N_STATE]
    last = ic[I_LAST]
    if mode != MODE_OFFSET:
        u[0] = 0.5 * (a[0] + 1.0) * c[C_U1MAX]
        if mode == MODE_MOMENTS:
            for j in range(3):
                u[1 + j] = a[1 + j] * c[C_MMAX + j]
    n = kk[1]
    target = min(n + 1, ref_env.shape[0] - 1)
    k0 = kk[0]
    if sensing and k0 == 0:  # a new episode: the sensors' stream and delay line start over
        np.random.seed(wo.seed[0])
        for r in range(wo.buf.shape[0]):
            wo.buf[r] = x
    status = 0
    for s in range(ic[I_EVERY]):
        k = k0 + s
        due = s == 0 and mode != MODE_OFFSET
        if mode == MODE_OFFSET:
            pos_due = k % pos_every == 0
            att_due = has_att and k % att_every == 0
            if pos_due:
                src = ref_pos[k // pos_every]
                for j in range(15):
                    row[j] = src[j]
                for j in range(3):
                    row[REF_P + j] += a[j] * c[C_OFFSET]
            status = command(wo, sensing, k, x, xm, pl, al, pos_due, att_due, rows, 0, pcmd,
                             acmd, u, w, se, calls)
            due = pos_due or att_due
        else:
            if estimating:  # the sensors and estimator only (no law is due): the estimate xm
                command(wo, False, k, x, xm, pl, al, False, False, rows, 0, pcmd, acmd, u, w,
                        se, calls)
            if mode == MODE_RATES and k % att_every == 0:
                if estimating:
                    _rate_tick(c, p_nom, xm, a, u)
                else:
                    _rate_tick(c, p_nom, x, a, u)
                due = True
        # the inner stack's allocation (eq. 18 or the prioritising one, the achieved U into
        # pcmd); the agent's own thrust and moments (or rates): eq. 18
        actuate(due, last if mode == MODE_OFFSET else OUT_MOMENTS, static, faulty, wo, k * dt,
                x, p_nom, u, w, wr, p, force, torque, pcmd)
        if status == 0:
            status = advance(x, wr, p, dt, force, torque, xn, work, ref_env, target)
        if status != 0:
            kk[0] = k + 1
            break
    if status == 0:
        kk[0] = k0 + ic[I_EVERY]
    kk[1] = n + 1
    return status


@njit(cache=True)
def _clip(v, lim):
    return lim if v > lim else (-lim if v < -lim else v)


@njit(cache=True)
def observe(c, ref_env, x, n, a, n_a, o):
    """The observation of state ``x`` after ``n`` env steps into ``o`` (float32, N_OBS), and
    the step cost of ``x`` and action ``a`` (its first ``n_a`` values)."""
    r = ref_env[min(n, ref_env.shape[0] - 1)]
    lim = c[C_CLIP]
    ep = 0.0
    ev = 0.0
    for j in range(3):
        e = _clip((x[j] - r[REF_P + j]) / c[C_SP], lim)
        o[j] = e
        ep += e * e
        e = _clip((x[3 + j] - r[REF_V + j]) / c[C_SV], lim)
        o[3 + j] = e
        ev += e * e
        o[15 + j] = _clip(x[10 + j] / c[C_SW], lim)
        o[18 + j] = _clip(r[REF_A + j] / c[C_SA], lim)
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    # R(q) column by column: body x, y, z axes in the world frame
    o[6] = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    o[7] = 2.0 * (q1 * q2 + q0 * q3)
    o[8] = 2.0 * (q1 * q3 - q0 * q2)
    o[9] = 2.0 * (q1 * q2 - q0 * q3)
    o[10] = 1.0 - 2.0 * (q1 * q1 + q3 * q3)
    o[11] = 2.0 * (q2 * q3 + q0 * q1)
    o[12] = 2.0 * (q1 * q3 + q0 * q2)
    o[13] = 2.0 * (q2 * q3 - q0 * q1)
    o[14] = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    for j in range(6, 15):
        o[j] = _clip(o[j], 1.0)
    yaw = np.arctan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3))
    e = yaw - r[REF_YAW]
    e = e - 2.0 * np.pi * np.floor((e + np.pi) / (2.0 * np.pi))  # wrap to [-pi, pi)
    o[21] = e / np.pi
    eff = 0.0
    for j in range(n_a):
        d = a[j] - c[C_HOVER + j]
        eff += d * d
    return c[C_WP] * np.sqrt(ep) + c[C_WV] * np.sqrt(ev) + c[C_WE] * eff


def _vehicle_py(i, icfg, cfg, p_nom, ref_pos, ref_env, w_p0, w_sched, w_table, w_now, w_wind,
             w_env, w_buf, pos_cfg, pos_icfg, pos_state, pos_work, att_cfg, att_icfg,
             att_state, att_work, xs, mem, work, ks, actions, active, sens, obs, rew):
    """Vehicle i's env step (if active) and observation, reward and status."""
    n_act = icfg[I_N_ACT]
    n_a = icfg[I_N_A]
    a = actions[i]
    estimating = sensing_on(sens, i)
    xm = mem[i, M_XM:M_XM + N_STATE]
    if active[i]:
        se = vehicle_sensing(sens, i)
        wo = World(w_p0, w_sched, w_table, w_now[i], w_wind, w_env, w_buf[i],
                   icfg[I_SEED:I_SEED + 1])
        pl = Law(icfg[I_POS_ID], icfg[I_POS_OUT], pos_cfg[i], pos_icfg[i], pos_state[i],
                 pos_work[i])
        al = Law(icfg[I_ATT_ID], icfg[I_ATT_OUT], att_cfg[i], att_icfg[i], att_state[i],
                 att_work[i])
        st = _advance(icfg, cfg, p_nom, ref_pos, ref_env, wo, se, pl, al, xs[i], mem[i],
                      work[i], ks[i], a)
        ks[i, 2] = st
        if estimating:  # the reward from the truth, the observation from the estimate
            cost = observe(cfg, ref_env, xs[i], ks[i, 1], a, n_a, obs[1, i])
            observe(cfg, ref_env, xm, ks[i, 1], a, n_a, obs[0, i])
        else:
            cost = observe(cfg, ref_env, xs[i], ks[i, 1], a, n_a, obs[0, i])
        rew[i] = -cost
        if st != 0:  # ending early never pays: the largest cost for every step left
            rew[i] -= cfg[C_COST_MAX] * (n_act - ks[i, 1])
    else:
        ks[i, 2] = 0
        if estimating:
            observe(cfg, ref_env, xs[i], ks[i, 1], a, n_a, obs[1, i])
            observe(cfg, ref_env, xm, ks[i, 1], a, n_a, obs[0, i])
        else:
            observe(cfg, ref_env, xs[i], ks[i, 1], a, n_a, obs[0, i])
        rew[i] = 0.0


# Two functions, not one compiled twice: Numba's disk cache keys a function by its name and
# line, so a serial and a parallel compilation of one function would load each other's code.
# Both are compiled once for every inner stack (kernels(): one pair per sensing flag).
# The parallel one is also the faster per vehicle (about 3x, even on one thread): Numba marks
# a parallel loop's arrays noalias, so LLVM keeps the parameters in registers across RK4.
def _serial_py(icfg, cfg, p_nom, ref_pos, ref_env, w_p0, w_sched, w_table, w_now, w_wind,
                w_env, w_buf, pos_cfg, pos_icfg, pos_state, pos_work, att_cfg, att_icfg,
                att_state, att_work, xs, mem, work, ks, actions, active, sens, obs, rew):
    """One env step of every vehicle, in turn (the single env)."""
    for i in range(xs.shape[0]):
        _vehicle(i, icfg, cfg, p_nom, ref_pos, ref_env, w_p0, w_sched, w_table, w_now, w_wind,
                 w_env, w_buf, pos_cfg, pos_icfg, pos_state, pos_work, att_cfg, att_icfg,
                 att_state, att_work, xs, mem, work, ks, actions, active, sens, obs, rew)


def _parallel_py(icfg, cfg, p_nom, ref_pos, ref_env, w_p0, w_sched, w_table, w_now, w_wind,
                  w_env, w_buf, pos_cfg, pos_icfg, pos_state, pos_work, att_cfg, att_icfg,
                  att_state, att_work, xs, mem, work, ks, actions, active, sens, obs, rew):
    """One env step of every vehicle, in parallel threads (the vector env)."""
    for i in prange(xs.shape[0]):
        _vehicle(i, icfg, cfg, p_nom, ref_pos, ref_env, w_p0, w_sched, w_table, w_now, w_wind,
                 w_env, w_buf, pos_cfg, pos_icfg, pos_state, pos_work, att_cfg, att_icfg,
                 att_state, att_work, xs, mem, work, ks, actions, active, sens, obs, rew)


@njit(cache=True)
def _vehicle_sensing(sens, i):
    """Vehicle i's Sensing: views of row i of the stacked arrays (writes through them stay)."""
    return Sensing(sens.cfg[i], sens.icfg[i], sens.state[i], sens.rng[i], sens.pend[i],
                   sens.est[i], sens.ring_x[i], sens.ring_P[i], sens.ring_u[i])


@njit(cache=True)
def _sensing_on(sens, i):
    return sens.icfg[i, I_ON] != 0


@njit(cache=True)
def _no_sensing(sens, i):
    return None


@njit(cache=True)
def _sensing_off(sens, i):
    return False


# the names the functions above call, bound by kernels() (never flown as such)
_advance = _vehicle = None
vehicle_sensing, sensing_on = _no_sensing, _sensing_off

_KERNELS: dict = {}


def kernels(position=None, attitude=None, sensing: bool = False):
    """(step_serial, step_parallel), one pair for every inner stack (``position`` and
    ``attitude`` are kept for callers written against the per-stack kernels of before): the
    inner stack's laws and the estimator are called by address, through the call table the
    kernels are given (:func:`quadmrac.sim.step.call_table`), as in the flight loop.
    ``sensing``: whether the vehicles have the sensors and estimator of sensing/ (False:
    compiled without them, and must not be given a Sensing that is on)."""
    if sensing not in _KERNELS:
        name, cache = loop.cache_name("_gym_sensing" if sensing else "_gym", None, None, {})
        adv = njit(cache=cache)(loop._rebind(_advance_py, "_advance" + name))
        # a kernel without sensors takes a placeholder array for ``sens`` and gives _advance
        # and the command None: a NamedTuple argument costs about 2.5 us of Numba's typing per
        # call, a tenth of a single env's step
        on = (_vehicle_sensing, _sensing_on) if sensing else (_no_sensing, _sensing_off)
        veh = njit(cache=cache, inline="always")(loop._rebind(
            _vehicle_py, "_vehicle" + name, _advance=adv, vehicle_sensing=on[0],
            sensing_on=on[1]))
        serial = njit(cache=cache)(loop._rebind(_serial_py, "_serial" + name, _vehicle=veh))
        par = njit(cache=cache, parallel=True)(loop._rebind(_parallel_py, "_parallel" + name,
                                                            _vehicle=veh))
        _KERNELS[sensing] = (serial, par)
    return _KERNELS[sensing]
