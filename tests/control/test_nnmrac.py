"""FFNN-MRAC position law (control/nnmrac.py): inputs, outputs, the online rule."""

from __future__ import annotations

import numpy as np
import pytest

from quadmrac.control import mrac, nnmrac
from quadmrac.control.reference import POSITION_MODEL
from quadmrac.control.networks import forward
from quadmrac.learning.ffnn_params import init_ffnn
from quadmrac.model.params import QuadrotorParams
from quadmrac.control import levels

P = QuadrotorParams()


def _setup(seed=0):
    net = init_ffnn(nnmrac.N_IN, nnmrac.N_HIDDEN, nnmrac.N_OUT, (-1, 1), (-0.5, 0.5), seed)
    kp = levels.position_gain(P)
    cfg = np.stack([mrac.axis_config(kp[i, 2 * i:2 * i + 2], POSITION_MODEL,
                                     mrac.POSITION_GAINS, 0.01) for i in range(3)])
    st = np.stack([nnmrac.axis_initial_state((0.0, 0.0)) for _ in range(3)])
    return net, cfg, st


def _update(net, cfg, st, x, pd, vd, online, lr=0.5):
    arrays = [a for a in net.arrays()]
    uv, xin = np.zeros(3), np.zeros(12)
    yout, err = np.zeros(9), np.zeros(9)
    nnmrac.nn_position_update(online, cfg, st, *arrays, lr, x, pd, vd, uv, xin, yout, err)
    return uv, xin, yout, err


@pytest.mark.slow
def test_kernel_inputs_match_features_and_outputs_match_forward():
    net, cfg, st = _setup()
    st[:, 0] = [0.1, -0.2, 0.3]  # reference-model positions
    x = np.r_[0.5, 0.4, 2.0, 0.1, -0.3, 0.2, 1, 0, 0, 0, 0, 0, 0]
    pd, vd = np.array([1.0, 0.0, 2.5]), np.array([0.2, 0.1, 0.0])
    xm = st[:, 0].copy()
    uv, xin, yout, _ = _update(net, cfg, st, x, pd, vd, online=False)
    f = nnmrac.features(pd[None], vd[None], x[None, :3], x[None, 3:6], xm[None])[0]
    assert np.array_equal(xin, f)
    assert np.allclose(yout, forward(net, f[None])[0], atol=1e-12)
    # the law: u = (k1 + k_r)(r - s) - k2 s' + theta_sdot s' + theta_1, parameters clipped
    i = 0
    kr = np.clip(yout[0], *mrac.POSITION_GAINS.kr_bounds)
    tsd = np.clip(yout[1], -mrac.POSITION_GAINS.theta_bounds[0], mrac.POSITION_GAINS.theta_bounds[0])
    t1 = np.clip(yout[2], -mrac.POSITION_GAINS.theta_bounds[1], mrac.POSITION_GAINS.theta_bounds[1])
    k1, k2 = levels.position_gain(P)[0, :2]
    assert uv[i] == pytest.approx((k1 + kr) * (pd[0] - x[0]) - k2 * x[3] + tsd * x[3] + t1)


def test_online_rule_updates_only_above_threshold():
    net, cfg, st = _setup()
    before = [a.copy() for a in net.arrays()]
    # at rest on the reference model: the laws' step is zero -> nothing may change
    x = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1, 0, 0, 0, 0, 0, 0]
    _, _, _, err = _update(net, cfg, st, x, np.zeros(3), np.zeros(3), online=True)
    assert np.abs(err).max() <= nnmrac.ONLINE_THRESHOLD
    assert all(np.array_equal(a, b) for a, b in zip(before, net.arrays()))
    # far from the reference model and the command: the step exceeds 0.0005 -> weights move
    st[:, 0] = 0.0
    x = np.r_[2.0, -2.0, 1.0, 3.0, -3.0, 1.0, 1, 0, 0, 0, 0, 0, 0]
    _, xin, y0, err = _update(net, cfg, st, x, np.array([5.0, 5.0, 5.0]), np.zeros(3),
                              online=True)
    assert np.abs(err).max() > nnmrac.ONLINE_THRESHOLD
    assert not all(np.array_equal(a, b) for a, b in zip(before, net.arrays()))
    # and the output moved toward the target y0 + err (the laws' step), about half way
    # (normalised step, learning rate 0.5; the outputs share weights, hence the tolerance)
    y1 = forward(net, xin[None])[0]
    assert np.linalg.norm(y0 + err - y1) < 0.8 * np.linalg.norm(err)
    assert np.dot(y1 - y0, err) > 0


def test_offline_rule_never_changes_weights():
    net, cfg, st = _setup()
    before = [a.copy() for a in net.arrays()]
    x = np.r_[2.0, -2.0, 1.0, 3.0, -3.0, 1.0, 1, 0, 0, 0, 0, 0, 0]
    for _ in range(10):
        _update(net, cfg, st, x, np.array([5.0, 5.0, 5.0]), np.zeros(3), online=False)
    assert all(np.array_equal(a, b) for a, b in zip(before, net.arrays()))


def _tuned_at_rest(mode, teacher):
    """The tuned law (shipped tuned networks) one tick at rest at (0.5, 0, 1) under a path
    at rest there, its teacher's parameters set to ``teacher`` (3 x 3): the parameters in use."""
    from quadmrac.control.law import CMD_WIDTH, REF_P, REF_WIDTH
    from quadmrac.control.weights import load_weights
    from quadmrac.model.plant import hover_state

    nets = load_weights(profile="tuned")
    x = hover_state((0.5, 0.0, 1.0))
    law = nnmrac._build_tuned(P, 0.01, x, nets, mode)
    axes = law.state[:3 * nnmrac.N_STATE].reshape((3, nnmrac.N_STATE))
    axes[:, nnmrac.S_TEACHER:nnmrac.S_TEACHER + 3] = teacher
    ref = np.zeros(REF_WIDTH)
    ref[REF_P:REF_P + 3] = x[:3]
    nnmrac.position_tick_tuned(law, x, ref, np.zeros(CMD_WIDTH))
    return axes[:, mrac.S_KR:mrac.S_KR + 3].copy(), nets["position"]


@pytest.mark.parametrize("mode", [nnmrac.MODE_OFFLINE, nnmrac.MODE_ONLINE])
def test_tuned_residual_network_changes_nothing_at_rest(mode):
    """ZERO_AT_REST: at rest (no command, model-following or velocity error, the path still)
    the parameters in use are the teacher's exactly, whatever they are, although the
    network's own output there is a few mN of theta_1 off (what the step's settled window
    saw before: docs/bench.md, "The steps")."""
    from quadmrac.control.networks import forward

    assert nnmrac.ZERO_AT_REST
    teacher = np.array([[-1.9e-3, -7.8e-3, -1.8e-3], [2e-3, -1e-2, 5e-3], [0.0, 0.0, 1e-2]])
    used, net = _tuned_at_rest(mode, teacher)
    np.testing.assert_array_equal(used, teacher)
    # the network at the same inputs: its raw change is not 0 (theta_1 x over 1 mN)
    x_rest = np.r_[np.zeros(12), teacher.ravel()][None]
    raw = np.clip(forward(net, np.clip(x_rest, net.x_min, net.x_max))[0], net.y_min, net.y_max)
    assert abs(raw[2]) > 1e-3
