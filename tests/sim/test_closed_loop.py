"""Closed loop (issue 3): conversion vs plant, hover, reference model, the five scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from quadmrac.model import quaternion as Q
from quadmrac.control import mrac
from quadmrac.control.conversion import MAX_TILT_RAD, body_moments, conversion
from quadmrac.control.reference import POSITION_MODEL
from quadmrac.control.stacks import STACKS
from quadmrac.world.disturbances import Bias, Disturbance
from quadmrac.model.params import QuadrotorParams
from quadmrac.model.plant import Quadrotor, hover_state
from quadmrac.world.scenario import Scenario, load_scenario, scenario_names
from quadmrac.sim.simulate import simulate
from quadmrac.world.trajectories import hover, step

P = QuadrotorParams()


@pytest.mark.parametrize("uv,yaw,z", [((0.5, -0.3, 1.0), -0.5, 5.0), ((1.0, 0.8, -2.0), 1.2, 0.4),
                                      ((0.0, 0.0, 0.0), 0.0, 3.0), ((-0.7, 0.2, 3.0), 2.5, 1.0)])
def test_conversion_round_trip_through_plant_thrust(uv, yaw, z):
    """U1, q_d from the conversion block make exactly the commanded acceleration in the plant."""
    u1, q_d = conversion(uv, yaw, z, P)
    assert np.linalg.norm(q_d) == pytest.approx(1.0, abs=1e-14)
    plant = Quadrotor(drag=False)
    x = hover_state((0, 0, z))
    x[6:10] = q_d
    w = plant.allocate(np.array([u1, 0.0, 0.0, 0.0]))
    acc = plant.derivative(x, w)[3:6]
    assert np.allclose(acc * P.m, np.asarray(uv), atol=1e-9)
    # the heading about body z is the commanded yaw: q_d = q_tilt (x) q_yaw, q_tilt with no z part
    q_yaw = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    q_tilt = Q.product(q_d, Q.conjugate(q_yaw))
    assert abs(q_tilt[3]) < 1e-12


def test_conversion_wraps_heading():
    _, q_a = conversion((0.3, 0.1, 0.0), 4.0, 5.0, P)
    _, q_b = conversion((0.3, 0.1, 0.0), 4.0 - 2 * np.pi, 5.0, P)
    assert q_a[0] > 0 and np.allclose(q_a, q_b, atol=1e-12)


def test_conversion_limits_tilt_and_keeps_thrust_upward():
    u1, q_d = conversion((100.0, 0.0, 0.0), 0.0, 5.0, P)
    tilt = np.arccos(Q.rotation_matrix(q_d)[2, 2])
    assert tilt == pytest.approx(MAX_TILT_RAD, abs=1e-12)
    u1, q_d = conversion((0.0, 0.0, -100.0), 0.0, 5.0, P)  # asks for more than free fall
    assert np.allclose(q_d, [1, 0, 0, 0]) and u1 == pytest.approx(0.1 * P.m * P.g)


def test_body_moments_invert_quaternion_rate_map():
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = Q.normalize(np.r_[1.0, 0.4 * rng.standard_normal(3)])
        v = 0.05 * rng.standard_normal(3)  # small enough that no rotor limit is hit
        u = body_moments(q, v, P.to_array(), np.empty(3))
        g = q[0] * np.eye(3) + np.array([[0, -q[3], q[2]], [q[3], 0, -q[1]], [-q[2], q[1], 0]])
        j = np.diag([P.Jxx, P.Jyy, P.Jzz])
        assert np.allclose(g @ np.linalg.solve(j, u), np.linalg.solve(j, v), atol=1e-9)
        # at zero body rates the plant's q_vec'' is then exactly J^-1 V / 2 (eq. 27 per axis)
        plant = Quadrotor(drag=False)
        x = hover_state((0, 0, 5))
        x[6:10] = q
        w = plant.allocate(np.r_[P.m * P.g, u])
        w_dot = plant.derivative(x, w)[10:13]
        qdd = 0.5 * g @ w_dot
        assert np.allclose(qdd, 0.5 * v / np.diag(j), rtol=1e-6, atol=1e-9)


def _scenario(traj, x0, duration, **kw):
    return Scenario(name="test", trajectory=traj, duration=duration, initial_state=tuple(x0), **kw)


@pytest.mark.parametrize("controller", ["lqr", "mrac"])
@pytest.mark.parametrize("z", [1.0, 5.0])  # in and above the ground-effect region
def test_hover_holds_within_1mm_for_30s(controller, z):
    log = simulate(_scenario(hover((0.0, 0.0, z)), hover_state((0, 0, z)), 30.0), controller)
    assert not log.diverged
    err = np.abs(log.state[:, :3] - [0.0, 0.0, z]).max()
    assert err < 1e-3


def test_position_reference_model_step_in_flight():
    """x_m of a 1 m step in flight matches eq. 38: 5 % overshoot, 3 s settling (2 %)."""
    log = simulate(_scenario(step(1.0, "x", 1.0, (0, 0, 2)), hover_state((0, 0, 2)), 12.0), "mrac")
    t, xm = log.t, log.pos_ref[:, 0]
    after = t >= 1.0
    # the command steps at the first position tick at or after 1 s: compare with the analytic step
    expected = POSITION_MODEL.step_response(t[after] - 1.0)
    assert np.abs(xm[after] - expected).max() < 1e-9
    assert xm.max() - 1.0 == pytest.approx(0.050, abs=0.002)
    outside = np.nonzero(np.abs(xm - 1.0) > 0.02)[0]
    assert t[outside[-1]] - 1.0 == pytest.approx(3.0, abs=0.03)


@pytest.mark.parametrize("name", scenario_names())
@pytest.mark.parametrize("controller", ["lqr", "mrac"])
def test_all_scenarios_fly_to_the_end(name, controller):
    sc = load_scenario(name)
    log = simulate(sc, controller)
    assert not log.diverged, (log.diverged_time, log.diverged_reason)
    assert log.t[-1] == pytest.approx(sc.duration - sc.duration % (1 / sc.log_rate_hz), abs=0.03)
    assert np.all(np.isfinite(log.state))
    # the desired path is followed to within a few metres at every instant (measured <= 17 m
    # only where growing drag makes the 2 m/s lines unreachable in main-matched)
    err = np.linalg.norm(log.state[:, :3] - log.pos_des, axis=1)
    assert err.max() < (20.0 if name == "main-matched" else 6.0)


def test_mrac_parameters_stay_bounded_on_the_longest_scenario():
    longest = max(scenario_names(), key=lambda n: load_scenario(n).duration)
    log = simulate(load_scenario(longest), "mrac")
    a = log.adaptive
    assert a.shape[1] == 18 and np.all(np.isfinite(a))
    bounds = []
    for g in [mrac.POSITION_GAINS] * 3 + [mrac.ATTITUDE_GAINS] * 3:
        bounds += [max(abs(g.kr_bounds[0]), g.kr_bounds[1]), *g.theta_bounds]
    assert np.all(np.abs(a).max(axis=0) <= np.array(bounds) + 1e-12)
    # and they settle: the last 10 s move far less than the whole flight
    tail = log.t > log.t[-1] - 10
    assert np.ptp(a[tail], axis=0).max() < 0.5 * np.ptp(a, axis=0).max()


def test_divergence_is_a_logged_result():
    """A 2 N m roll torque flips the vehicle: the flight stops with time and reason."""
    dist = Disturbance([Bias(2.0, target="torque", axes=("x",))])
    sc = _scenario(hover((0, 0, 5)), hover_state((0, 0, 5)), 10.0, disturbance=dist)
    log = simulate(sc, "lqr")
    assert log.diverged and "attitude flip" in log.diverged_reason
    assert 0.0 < log.diverged_time < 2.0
    assert log.t[-1] <= log.diverged_time and np.all(np.isfinite(log.state))


def test_stacks_listed():
    assert {"lqr", "mrac"} <= set(STACKS)


@pytest.mark.parametrize("controller", ["lqr", "mrac"])
def test_batch_gives_the_single_flight_results(controller):
    from quadmrac.sim.simulate import simulate_batch

    base = load_scenario("main-unmatched-fast").with_(duration=6.0)
    heavy = base.with_(params=base.params.with_(m=0.55))
    matched = load_scenario("main-matched").with_(duration=6.0)
    scs = [base, heavy, matched]
    logs = simulate_batch(scs, controller)
    for sc, log in zip(scs, logs):
        single = simulate(sc, controller)
        assert np.array_equal(log.state, single.state)
        assert np.array_equal(log.u_applied, single.u_applied)
        assert log.diverged == single.diverged
    assert not np.array_equal(logs[0].state, logs[1].state)  # the heavier vehicle differs
    one = simulate_batch([base], controller)[0]
    assert np.array_equal(one.state, simulate(base, controller).state)


def test_batch_rejects_mixed_settings():
    from quadmrac.sim.simulate import simulate_batch

    a = load_scenario("helical").with_(duration=2.0)
    b = a.with_(duration=3.0)
    with pytest.raises(ValueError, match="n_steps"):
        simulate_batch([a, b], "lqr")


def test_flight_without_sensors_keeps_no_estimate_log_and_a_batch_refuses_mixed_sensors():
    from quadmrac.sensing.config import parse
    from quadmrac.sim import prepare
    from quadmrac.sim.simulate import simulate_batch

    plain = load_scenario("helical").with_(duration=0.5)
    a = prepare.prepare(plain, "lqr", None, None)["arrays"]
    assert a["log_xhat"].shape == (0, 13) and a["log_meas"].shape == (0, 7)
    assert simulate(plain, "lqr").state_est is None
    mocap = plain.with_(sensing=parse({"preset": "mocap"}, None))
    b = prepare.prepare(mocap, "lqr", None, None)["arrays"]
    assert b["log_xhat"].shape == b["log_x"].shape and b["log_meas"].shape[0] == b["log_x"].shape[0]
    with pytest.raises(ValueError, match="scenario 1 .* other sensors"):
        simulate_batch([plain, mocap], "lqr")
