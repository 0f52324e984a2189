"""Online learning of the RNN-STR controller networks (section III-E; issue 10, item 6).

`nnmrac-online` flies `rnnstr.attitude_tick_online` (law id 13) in both profiles. One tick of it
makes, per axis, one normalised back-propagation step on the input that produced u(k-1) when
the model-following error e = y_m(k) - y(k) exceeds 0.0005, so that u(k-1) moves by lr k1 e to
first order (k1: the profile's attitude gain); nothing below the threshold, nothing when
u(k-1) was clipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadmrac.control import mrac, rnnstr as R
from quadmrac.control.stacks import STACKS_BY_PROFILE, get_stack
from quadmrac.control.weights import load_weights
from quadmrac.control.networks import flat_ranges, flat_weights
from quadmrac.model.params import QuadrotorParams
from quadmrac.model.plant import hover_state
from quadmrac.sim.simulate import simulate
from quadmrac.world.scenario import load_scenario

P = QuadrotorParams()
PROFILES = ("paper", "tuned")


@pytest.fixture(scope="module", params=PROFILES)
def case(request):
    prof = request.param
    return prof, load_weights(profile=prof)


def _law(prof, nets):
    x0 = np.asarray(hover_state((0.0, 0.0, 5.0)), dtype=float)
    law = R.build_online(P, nets["attitude_sample_time"], x0, nets, tuned_profile=prof == "tuned")
    cmd = np.zeros(8)
    cmd[0], cmd[1] = P.m * P.g, 1.0  # q_d = q = identity: the reference model stays at 0
    return law, x0, cmd


def _layout(law):
    n_in, n_h, n_out = (int(v) for v in law.icfg)
    n_rng = 2 * n_in + 2 * n_out
    n_w = n_h * n_in + n_h + n_out * n_h + n_out
    return n_in, n_h, n_out, n_rng, n_w, R._C_NETS + 3 * n_rng, R._S_NETS + 3 * n_w


def _weights(law, axis):
    n_w = _layout(law)[4]
    s = R._S_NETS + axis * n_w
    return law.state[s:s + n_w].copy()


def _raw_output(law, axis, xin):
    """The network's unclipped output at the input xin."""
    n_in, n_h, n_out, n_rng, n_w, _, _ = _layout(law)
    rng = flat_ranges(law.cfg, R._C_NETS + axis * n_rng, n_in, n_out)
    W = flat_weights(law.state, R._S_NETS + axis * n_w, n_in, n_h, n_out)
    return R.rnnstr_step(*W, *rng, *xin, 1e9)


def _set_error(law, x0, axis, e):
    """Put the axis' reference model e above the measured q_i (the model leads the vehicle)."""
    q = np.empty(4)
    mrac.measured_quaternion(x0, q)
    law.state[mrac.N_STATE * axis + mrac.S_XM] = q[1 + axis] + e


def test_gain_and_threshold_are_the_profiles(case):
    prof, nets = case
    law, _, _ = _law(prof, nets)
    c_on = _layout(law)[5]
    assert law.cfg[c_on] == R.ONLINE_LEARNING_RATE and law.cfg[c_on + 1] == 0.0005
    J = (P.Jxx, P.Jyy, P.Jzz)
    # paper: eq. 69's LQR gain (Q = I, R = 1 on a double integrator: k1 = sqrt(q/r) = 1);
    # tuned: the matched gain 2 J wn^2 of the 40 rad/s attitude model
    want = [1.0] * 3 if prof == "paper" else [2.0 * j * 40.0 ** 2 for j in J]
    np.testing.assert_allclose(law.cfg[c_on + 2:c_on + 5], want, rtol=1e-9)


def test_below_threshold_leaves_the_weights_bit_identical(case):
    prof, nets = case
    law, x0, cmd = _law(prof, nets)
    out = np.zeros(4)
    w0 = [_weights(law, a) for a in range(3)]
    for _ in range(3):  # e = 0
        R.attitude_tick_online(law, x0, cmd, out)
    for a in range(3):
        _set_error(law, x0, a, 0.9 * R.ONLINE_THRESHOLD * (-1) ** a)
    R.attitude_tick_online(law, x0, cmd, out)
    for a in range(3):
        assert np.array_equal(_weights(law, a), w0[a])
    row = np.zeros(len(R.ONLINE_LOG_NAMES))
    R.log_online(law, row)
    assert np.all(row[3:6] == 0.0) and row[6] == 0.0


@pytest.mark.parametrize("e", [0.004, -0.0011])
def test_above_threshold_moves_u_prev_by_lr_times_k1_e(case, e):
    prof, nets = case
    law, x0, cmd = _law(prof, nets)
    out = np.zeros(4)
    n_in, _, _, _, _, c_on, s_on = _layout(law)
    for _ in range(2):
        R.attitude_tick_online(law, x0, cmd, out)
    xp = law.state[s_on:s_on + 4].copy()  # axis 0's input of the last tick, that made u(k-1)
    u_before = _raw_output(law, 0, xp)
    w_before = [_weights(law, a) for a in range(3)]
    _set_error(law, x0, 0, e)
    R.attitude_tick_online(law, x0, cmd, out)
    du = _raw_output(law, 0, xp) - u_before
    want = R.ONLINE_LEARNING_RATE * law.cfg[c_on + 2] * e  # lr e_u, e_u = k1 e
    assert du == pytest.approx(want, rel=1e-3)
    assert not np.array_equal(_weights(law, 0), w_before[0])
    for a in (1, 2):  # their errors stayed 0: the dead zone is per axis
        assert np.array_equal(_weights(law, a), w_before[a])
    row = np.zeros(len(R.ONLINE_LOG_NAMES))
    R.log_online(law, row)
    c_w0 = c_on + R._N_ON_CFG  # the offline weights of axis 0
    w0 = law.cfg[c_w0:c_w0 + w_before[0].size]
    assert row[3] == pytest.approx(np.linalg.norm(_weights(law, 0) - w0) / np.linalg.norm(w0),
                                   rel=1e-12)
    assert row[3] > 0 and row[4] == row[5] == 0.0 and row[6] == 1.0


def test_no_step_when_u_prev_was_clipped(case):
    prof, nets = case
    law, x0, cmd = _law(prof, nets)
    out = np.zeros(4)
    for _ in range(2):
        R.attitude_tick_online(law, x0, cmd, out)
    w_before = _weights(law, 0)
    u_lim = law.cfg[R._C_ULIM]
    law.state[R._S_MEM + 1] = -u_lim  # u(k-1) of axis 0 sat at the clip
    _set_error(law, x0, 0, 0.01)
    R.attitude_tick_online(law, x0, cmd, out)
    assert np.array_equal(_weights(law, 0), w_before)
    law.state[R._S_MEM + 1] = 0.999 * u_lim  # just inside: the step is taken
    _set_error(law, x0, 0, 0.01)
    R.attitude_tick_online(law, x0, cmd, out)
    assert not np.array_equal(_weights(law, 0), w_before)


def test_nnmrac_online_flies_the_online_attitude_law_in_both_profiles():
    for prof in PROFILES:
        on = get_stack("nnmrac-online", prof)
        frozen = get_stack("nnmrac-online+frozen-att", prof)
        assert on.attitude.id == 13 and on.attitude.tick is R.attitude_tick_online
        assert frozen.attitude.id == 12 and frozen.attitude.tick is R.attitude_tick
        assert on.position is frozen.position  # the comparison differs in the attitude only
        assert "nnmrac-online+online-att" not in STACKS_BY_PROFILE[prof]
    assert get_stack("nnmrac-online", "paper").attitude.build is R.build_online
    assert get_stack("nnmrac-online", "tuned").attitude.build is R.build_online_tuned


@pytest.mark.parametrize("prof", PROFILES)
def test_online_flight_moves_the_weights_and_lr_zero_is_the_frozen_flight(prof):
    nets = load_weights(profile=prof)
    sc = load_scenario("helical").with_(duration=8.0)
    before = [a.copy() for c in nets["attitude_controllers"] for a in c.arrays()]
    frozen = simulate(sc, "nnmrac-online+frozen-att", profile=prof, weights=nets)
    on = simulate(sc, "nnmrac-online", profile=prof, weights=nets)
    zero = simulate(sc, "nnmrac-online", profile=prof,
                    weights={**nets, "attitude_learning_rate": 0.0})
    # the flights work on copies: the loaded networks never change
    after = [a for c in nets["attitude_controllers"] for a in c.arrays()]
    assert all(np.array_equal(a, b) for a, b in zip(before, after))
    names = on.adaptive_names
    dw = on.adaptive[:, [names.index(f"dw_q{i}") for i in (1, 2, 3)]]
    steps = on.adaptive[:, names.index("online_steps")]
    assert steps[-1] > 0 and np.all(np.diff(steps) >= 0) and dw[-1].max() > 0
    assert not np.array_equal(on.state, frozen.state)
    # with a zero rate every step adds 0: the online law flies the frozen flight bit for bit
    assert np.array_equal(zero.state, frozen.state)
    assert np.all(zero.adaptive[:, names.index("dw_q1")] == 0.0)


def _w0_norms(nets):
    return np.array([np.sqrt(sum(np.sum(a ** 2) for a in (c.W1, c.b1, c.W2, c.b2)))
                     for c in nets["attitude_controllers"]])


def test_robust_modifications_act_on_the_attitude_networks():
    """The [robust] attitude choice reaches the online networks (issue 11): a projection bound
    of 5e-5 keeps every axis' |w - w0| on it, where the unmodified rule moves further; a
    strong sigma-modification pulls the weights back towards w0 (the tuned rule's own leak
    inside the dead zone, REST_LEAK, off in the unmodified flight)."""
    sc = load_scenario("main-unmatched-fast")
    stack = get_stack("nnmrac-online", "tuned")
    nets = load_weights(profile="tuned")
    norms = _w0_norms(nets)
    free = simulate(sc.with_(robust={"attitude": "none"}), stack, duration=8.0,
                    weights={**nets, "attitude_rest_leak": 0.0})
    bound = 5e-5  # 1e-4 until the position network's change was zero at rest (d_free 2.9e-4)
    proj = simulate(sc.with_(robust={"attitude": "projection", "attitude_nn_bound": bound}),
                    stack, duration=8.0)
    leak = simulate(sc.with_(robust={"attitude": "sigma", "attitude_nn_sigma": 50.0}), stack,
                    duration=8.0)
    cols = [free.adaptive_names.index(f"dw_{a}") for a in ("q1", "q2", "q3")]
    d_free = free.adaptive[:, cols] * norms  # |w - w0| per axis
    d_proj = proj.adaptive[:, cols] * norms
    d_leak = leak.adaptive[:, cols] * norms
    assert d_free.max() > 3 * bound
    assert d_proj.max() <= bound * (1 + 1e-9)
    assert d_leak[-1].max() < 0.5 * d_free[-1].max()



def test_tuned_weights_leak_toward_the_offline_ones_inside_the_dead_zone():
    """REST_LEAK (tuned): a tick whose error is inside the dead zone relaxes w - w0 by
    1 / (1 + h REST_LEAK); an axis past it takes its step instead. Paper: no leak."""
    nets = load_weights(profile="tuned")
    law, x0, cmd = _law("tuned", nets)
    c_on, n_w = _layout(law)[5], _layout(law)[4]
    assert law.cfg[c_on + 5] == R.REST_LEAK > 0.0
    paper = _law("paper", load_weights(profile="paper"))[0]
    assert paper.cfg[_layout(paper)[5] + 5] == 0.0
    out = np.zeros(4)
    R.attitude_tick_online(law, x0, cmd, out)  # the first tick takes no step
    w0 = law.cfg[c_on + R._N_ON_CFG:c_on + R._N_ON_CFG + 3 * n_w].copy()
    rng = np.random.default_rng(4)
    law.state[R._S_NETS:R._S_NETS + 3 * n_w] = w0 + rng.normal(0.0, 1e-3, 3 * n_w)
    moved = law.state[R._S_NETS:R._S_NETS + 3 * n_w] - w0
    _set_error(law, x0, 0, 0.004)  # axis 0 past the threshold, 1 and 2 at 0
    R.attitude_tick_online(law, x0, cmd, out)
    h = law.cfg[mrac.N_CFG * 1 + mrac.C_H]
    assert h == pytest.approx(nets["attitude_sample_time"])
    now = law.state[R._S_NETS:R._S_NETS + 3 * n_w] - w0
    np.testing.assert_allclose(now[n_w:], moved[n_w:] / (1.0 + h * R.REST_LEAK), rtol=1e-9)
    d0 = now[:n_w] - moved[:n_w]  # axis 0: its step, not the leak
    assert np.abs(d0).max() > 0.0
    assert not np.allclose(now[:n_w], moved[:n_w] / (1.0 + h * R.REST_LEAK), rtol=1e-3)
