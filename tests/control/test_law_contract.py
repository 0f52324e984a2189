"""The law contract (issue 9): laws defined here, outside src/, fly through the public API.

Three test laws, written as a user would (docs/laws.md), with no edit under src/:
- ``PD_FF``: a PD position law with acceleration feedforward, outputting a thrust and a
  desired attitude (the conversion block and an attitude law follow);
- ``FAST_ATT``: a quaternion-error PD attitude law (20 rad/s), outputting body moments;
- ``HOVER_ROTORS``: a law that outputs rotor speeds directly (the hover speed of eq. 18),
  with no attitude law.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

import quadmrac
from quadmrac import LawSpec, Stack, flight_metrics, load_scenario, simulate, simulate_batch
from quadmrac.control import law as L
from quadmrac.control import lqr, mrac, stacks
from quadmrac.control.conversion import convert
from quadmrac.interop import rotorpy as rotorpy_adapter
from quadmrac.control.weights import load_weights
from quadmrac.model.plant import controls_from_rotor_speeds, hover_state
from quadmrac.sim.step import call_table
from quadmrac.world.trajectories import hover
from quadmrac.world.world import make_world

KP, KD = 4.0, 3.0  # [1/s^2], [1/s] per unit mass: poles of s^2 + 3 s + 4


@njit
def pd_tick(law, x, ref, out):
    m, kp, kd = law.cfg[0], law.cfg[1], law.cfg[2]
    uv = law.work
    for i in range(3):  # PD + feedforward of the acceleration and of the drag Cd v_d
        e, ed = ref[L.REF_P + i] - x[i], ref[L.REF_V + i] - x[3 + i]
        uv[i] = m * (kp * e + kd * ed + ref[L.REF_A + i]) + law.cfg[3 + i] * ref[L.REF_V + i]
        law.state[i] = e
    out[L.CMD_U1] = convert(uv, ref[L.REF_YAW], x[2], law.cfg[6:], out[L.CMD_QD:L.CMD_QD + 4])


@njit
def pd_log(law, row):
    for i in range(3):
        row[i] = law.state[i]


def pd_build(params, dt, x0, networks=None):
    cfg = np.r_[params.m, KP, KD, params.Cdx, params.Cdy, params.Cdz, params.to_array()]
    return L.make_law(101, L.OUT_ATTITUDE, cfg,
                      np.zeros(3), work_size=3)


PD_FF = LawSpec("pd-ff", 101, L.OUT_ATTITUDE, pd_build, pd_tick, ("e_x", "e_y", "e_z"),
                pd_log, "test: PD + acceleration feedforward")


@njit
def fast_att_tick(law, x, cmd, out):
    """M = J (kp 2 vec(q_e) - kd w), q_e = q^* (x) q_d (body frame), sign so that q_e0 >= 0."""
    q0, q1, q2, q3 = x[6], x[7], x[8], x[9]
    d0, d1, d2, d3 = cmd[L.CMD_QD], cmd[L.CMD_QD + 1], cmd[L.CMD_QD + 2], cmd[L.CMD_QD + 3]
    e0 = q0 * d0 + q1 * d1 + q2 * d2 + q3 * d3
    e = (q0 * d1 - q1 * d0 - q2 * d3 + q3 * d2, q0 * d2 + q1 * d3 - q2 * d0 - q3 * d1,
         q0 * d3 - q1 * d2 + q2 * d1 - q3 * d0)
    s = 1.0 if e0 >= 0.0 else -1.0
    kp, kd = law.cfg[0], law.cfg[1]
    out[0] = cmd[L.CMD_U1]
    for i in range(3):
        out[1 + i] = law.cfg[2 + i] * (kp * 2.0 * s * e[i] - kd * x[10 + i])


def fast_att_build(params, dt, x0, networks=None):
    return L.make_law(103, L.OUT_MOMENTS, [400.0, 32.0, params.Jxx, params.Jyy, params.Jzz], [])


FAST_ATT = LawSpec("fast-att", 103, L.OUT_MOMENTS, fast_att_build, fast_att_tick,
                   description="test: quaternion PD, 20 rad/s")


@njit
def hover_tick(law, x, ref, out):
    out[0:4] = law.cfg[0]


def hover_build(params, dt, x0, networks=None):
    w_hover = np.sqrt(params.m * params.g / (4.0 * params.b))
    return L.make_law(102, L.OUT_ROTORS, [w_hover], [])


HOVER_ROTORS = LawSpec("hover-rotors", 102, L.OUT_ROTORS, hover_build, hover_tick)


def test_test_laws_are_not_builtin():
    assert not Stack("t", PD_FF, mrac.ATTITUDE).builtin
    assert Stack("m", mrac.POSITION, mrac.ATTITUDE).builtin


def _settled_rmse(log, t0=10.0):
    s = log.t >= t0
    return float(np.sqrt(np.mean(np.sum((log.state[s, :3] - log.pos_des[s]) ** 2, axis=1))))


@pytest.mark.slow
def test_user_laws_fly_the_helix_at_centimetre_level():
    """Both levels user-defined: PD + feedforward over a 20 rad/s attitude loop tracks the
    helix to a few centimetres; over the paper's slow MRAC attitude loop (wn = 2 rad/s, a
    1.5 s drag pole) the same position law swings metres wide (issue 10's cause 2)."""
    sc = load_scenario("helical")
    log = simulate(sc, Stack("pd-ff+fast-att", PD_FF, FAST_ATT), duration=20.0)
    assert not log.diverged
    m = flight_metrics(log)
    assert _settled_rmse(log) < 0.08  # 5.3 cm measured (no jerk feedforward, 100 Hz)
    slow = simulate(sc, Stack("pd-ff+mrac-att", PD_FF, mrac.ATTITUDE), duration=20.0)
    assert _settled_rmse(slow) > 1.0
    assert m["rmse_position_m"] < _settled_rmse(slow)
    # its own log: the position error it saw at its last tick (100 Hz), logged at 50 Hz
    assert log.adaptive_names[:3] == ["e_x", "e_y", "e_z"]
    assert np.allclose(log.adaptive[1:, :3], log.pos_des[1:] - log.state[1:, :3], atol=0.05)
    # no reference model in this law: no model-following error
    assert np.all(np.isnan(log.pos_ref)) and np.isnan(m["rmse_model_following_m"])


@pytest.mark.slow
def test_user_rotor_speed_law_holds_hover_exactly():
    sc = load_scenario("helical").with_(trajectory=hover((0.0, 0.0, 5.0)),
                                        initial_state=tuple(hover_state((0.0, 0.0, 5.0))))
    log = simulate(sc, Stack("hover-rotors", HOVER_ROTORS), duration=5.0)
    assert not log.diverged
    assert np.max(np.abs(log.state[:, :3] - [0.0, 0.0, 5.0])) < 1e-9
    w_hover = np.sqrt(sc.params.m * sc.params.g / (4 * sc.params.b))
    assert np.allclose(log.rotor_speeds, w_hover) and np.allclose(log.u_applied[:, 0],
                                                                  sc.params.m * sc.params.g)


@pytest.mark.slow
def test_user_law_batch_equals_single_flights():
    sc = load_scenario("helical")
    stack = Stack("pd-ff+lqr-att", PD_FF, lqr.ATTITUDE)
    scs = [sc, sc.with_(params=sc.params.with_(m=0.55))]
    logs = simulate_batch(scs, stack, duration=3.0)
    for s, b in zip(scs, logs):
        one = simulate(s, stack, duration=3.0)
        assert np.array_equal(one.state, b.state) and np.array_equal(one.adaptive, b.adaptive)


@njit
def odd_tick(law, x, ref, out):
    out[0:4] = 1.0


ODD = LawSpec("odd", 301, 7, lambda params, dt, x0, networks=None: L.make_law(301, 7, [], []),
              odd_tick)


def test_unknown_output_kind_ends_the_flight_with_its_reason():
    log = simulate(load_scenario("helical"), Stack("odd", ODD), duration=1.0)
    assert log.diverged and log.diverged_reason == "unknown law output kind"
    assert log.diverged_time == 0.0 and log.t.shape == (1,)


def test_stack_refuses_a_tick_that_is_not_compiled():
    with pytest.raises(TypeError, match="law 'py': tick must be a compiled Numba function"):
        Stack("py", LawSpec("py", 302, L.OUT_ROTORS, hover_build, hover_tick.py_func))
    with pytest.raises(TypeError, match="law 'py': log_into must be a compiled Numba function"):
        Stack("py", LawSpec("py", 302, L.OUT_ROTORS, hover_build, hover_tick, ("a",),
                            pd_log.py_func))


def test_stack_checks_output_kinds():
    with pytest.raises(ValueError, match="needs an attitude law"):
        Stack("bad", PD_FF)
    with pytest.raises(ValueError, match="takes no attitude law"):
        Stack("bad", HOVER_ROTORS, mrac.ATTITUDE)
    with pytest.raises(ValueError, match="unknown controller 'nope': allowed are (.*, )?lqr, mrac"):
        simulate(load_scenario("helical"), "nope")


def _table_laws():
    """(id, spec) of every law of the stack table, both profiles, each tick once."""
    seen, out = set(), []
    for prof in stacks.PROFILES:
        for s in stacks.STACKS_BY_PROFILE[prof].values():
            for level, spec in zip(("position", "attitude"), s.laws):
                if (spec.tick, spec.build) not in seen:
                    seen.add((spec.tick, spec.build))
                    out.append(pytest.param(prof, level, spec, id=f"{prof}-{s.name}-{level}"))
    return out


def _inputs(level):
    x = hover_state((0.3, -0.2, 4.0), yaw=0.2)
    x[3:6] = (0.1, 0.2, -0.1)
    x[10:13] = (0.05, -0.02, 0.01)
    if level == "position":
        ref = np.zeros(L.REF_WIDTH)
        ref[L.REF_P:L.REF_P + 3] = (1.0, 0.5, 5.0)
        ref[L.REF_V:L.REF_V + 3] = (0.2, 0.1, 0.3)
        ref[L.REF_YAW] = -0.5
        return x, ref, np.zeros(L.CMD_WIDTH)
    cmd = np.zeros(L.CMD_WIDTH)
    cmd[0] = 4.6
    cmd[1:5] = (np.cos(0.1), 0.0, np.sin(0.1), 0.0)
    return x, cmd, np.zeros(4)


@pytest.fixture(scope="module")
def nets_by_profile():
    return {prof: load_weights(None, prof) for prof in stacks.PROFILES}


@pytest.mark.parametrize("prof, level, spec", _table_laws())
def test_every_table_law_keeps_the_contract(prof, level, spec, nets_by_profile):
    """Every law of the table, both profiles: a compiled tick (the runners call it by address,
    there is no dispatcher), a logged row of exactly len(log_names) values, and ticks that move the
    command (a law wired to nothing would leave it at 0)."""
    from numba.core.dispatcher import Dispatcher

    assert isinstance(spec.tick, Dispatcher) and isinstance(spec.log_into, Dispatcher)
    assert len(spec.log_names) > 0 and len(set(spec.log_names)) == len(spec.log_names)
    p = quadmrac.QuadrotorParams()
    x, ref, out = _inputs(level)
    law = spec.build(p, 0.01 if level == "position" else 0.005, x, nets_by_profile[prof])
    assert law.output == spec.output and law.id == spec.id
    for _ in range(3):
        spec.tick(law, x, ref, out)
    assert np.all(np.isfinite(out)) and np.any(out != 0.0)
    row = np.full(len(spec.log_names) + 2, np.nan)
    spec.log_into(law, row[:len(spec.log_names)])
    assert not np.isnan(row[:len(spec.log_names)]).any()  # every declared column written
    assert np.isnan(row[len(spec.log_names):]).all()  # and no more (Numba has no bounds check)
    # one tick through the cascade step's command (sim.step: tick, route, allocate) equals the
    # law's own tick, and its output reaches u or w by its kind
    routed = spec.build(p, 0.01 if level == "position" else 0.005, x, nets_by_profile[prof])
    fresh = spec.build(p, 0.01 if level == "position" else 0.005, x, nets_by_profile[prof])
    direct = np.zeros_like(out)
    spec.tick(fresh, x, ref, direct)
    pcmd, acmd, u, w = np.zeros(L.CMD_WIDTH), np.zeros(4), np.zeros(4), np.zeros(4)
    pcmd[L.CMD_QD] = 1.0
    world = make_world(p.to_array())
    xm = np.zeros(13)
    if level == "position":
        att = None if spec.output != L.OUT_ATTITUDE else lqr.ATTITUDE
        ctl = rotorpy_adapter.controller(spec, att)
        calls = call_table(spec, att, routed, routed, ref.reshape(1, -1))
        st = ctl(world, routed, routed, True, False, spec.output, x, xm, ref, pcmd, acmd, u, w,
                 p.to_array(), calls)
        got = pcmd
    else:
        ctl = rotorpy_adapter.controller(lqr.POSITION, spec)
        calls = call_table(lqr.POSITION, spec, routed, routed, ref.reshape(1, -1))
        pcmd[:] = ref
        st = ctl(world, routed, routed, False, True, spec.output, x, xm, ref, pcmd, acmd, u, w,
                 p.to_array(), calls)
        got = acmd
    # (the allocation then writes the achieved U and the limited flag into pcmd[CMD_UACH:])
    n = L.CMD_UACH if level == "position" else got.shape[0]
    assert st == 0 and np.array_equal(got[:n], direct[:n]) and np.array_equal(xm, x)
    uach = np.empty(4)
    controls_from_rotor_speeds(w, p.to_array(), uach)
    np.testing.assert_allclose(pcmd[L.CMD_UACH:L.CMD_UACH + 4], uach, rtol=1e-12, atol=1e-12)
    assert pcmd[L.CMD_LIMITED] in (0.0, 1.0)
    if spec.output == L.OUT_ROTORS:
        assert np.array_equal(w, direct[:4])
    elif L.gives_moments(spec.output):
        assert np.array_equal(u[1:], direct[1:4]) and (level == "attitude" or u[0] == direct[0])
    else:
        assert u[0] == direct[0]


def test_law_ids_are_unique_per_tick():
    seen = {}
    for prof in stacks.PROFILES:
        for s in stacks.STACKS_BY_PROFILE[prof].values():
            for spec in s.laws:
                assert seen.setdefault(spec.id, spec.tick) is spec.tick
                assert stacks.BUILTIN_LAWS[spec.id] is spec.tick


@njit
def rotor_att_tick(law, x, cmd, out):
    out[0:4] = law.cfg[0]


def rotor_att_build(params, dt, x0, networks=None):
    return L.make_law(104, L.OUT_ROTORS, [np.sqrt(params.m * params.g / (4.0 * params.b))], [])


ROTOR_ATT = LawSpec("rotor-att", 104, L.OUT_ROTORS, rotor_att_build, rotor_att_tick,
                    period=lambda networks: 0.02)  # 50 Hz, slower than the 100 Hz position law


@pytest.mark.slow
def test_rotor_speed_attitude_law_slower_than_the_position_law():
    """Position ticks between attitude ticks must not touch the rotor speeds (review: the
    thrust once overwrote rotor 1)."""
    sc = load_scenario("helical").with_(trajectory=hover((0.0, 0.0, 5.0)),
                                        initial_state=tuple(hover_state((0.0, 0.0, 5.0))),
                                        log_rate_hz=100.0)
    log = simulate(sc, Stack("pd+rotor-att", PD_FF, ROTOR_ATT), duration=1.0)
    w_hover = np.sqrt(sc.params.m * sc.params.g / (4 * sc.params.b))
    assert np.allclose(log.rotor_speeds, w_hover, rtol=0, atol=1e-9)
    assert np.allclose(log.u_cmd[:, 0], sc.params.m * sc.params.g)  # what those speeds make
    assert np.max(np.abs(log.state[:, :3] - [0, 0, 5])) < 1e-9


def test_moment_laws_log_no_desired_attitude():
    log = simulate(load_scenario("helical"), "se3", duration=2.0)
    assert np.all(np.isnan(log.q_des))
    assert np.isnan(flight_metrics(log)["rmse_attitude"])


def test_batch_memory_is_checked_for_the_whole_batch(monkeypatch):
    from quadmrac.sim import prepare as S

    sc = load_scenario("main").with_(duration=10.0)
    one = S.prepare(sc, "lqr", None, None)
    need = S._flight_bytes(one["arrays"]["ref"].shape[0], one["arrays"]["log_x"].shape[0],
                           one["stack"])
    monkeypatch.setenv("QUADMRAC_MAX_FLIGHT_BYTES", str(3 * need))
    simulate(sc, "lqr")  # one flight fits
    with pytest.raises(S.FlightTooLargeError, match="x 8 vehicles"):
        simulate_batch([sc] * 8, "lqr")
