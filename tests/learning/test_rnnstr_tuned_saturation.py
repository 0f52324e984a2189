"""The tuned RNN-STR attitude under saturation and wind (issue 18 item 4; docs/neural-tuned.md,
"Wind and saturation"): training references of both signs, the prioritising allocation with
u(k-1) = the moment the rotors made."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadmrac.control import rnnstr
from quadmrac.control import weights as W
from quadmrac.control.conversion import body_moments
from quadmrac.control.law import (CMD_LIMITED, CMD_UACH, CMD_WIDTH, OUT_MOMENTS,
                                  OUT_MOMENTS_PRIORITISED)
from quadmrac.learning import rnnstr_data as D
from quadmrac.learning.rnnstr_training import _S_CTRL_REF, _S_TEST_REF, _rng
from quadmrac.learning.training_configs import TUNED
from quadmrac.model.params import QuadrotorParams

P = QuadrotorParams()


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("stream", [_S_CTRL_REF, _S_TEST_REF])
def test_tuned_references_cover_both_signs(axis, stream):
    r = D.training_reference(TUNED.n_ctrl, _rng(0, axis, stream), TUNED)
    assert r.min() <= -0.3 and r.max() >= 0.3
    assert 0.2 <= np.mean(r > 0) <= 0.8
    steps = np.abs(np.diff(r))
    steps = steps[steps > 0]
    assert steps.max() <= TUNED.ref_step * (1 + 1e-9)  # still small steps only


def test_the_fair_coin_walk_was_one_sided():
    # the cause of the range of the networks shipped before 2026-12-20 (q1 in [-0.23, 0.016])
    old = dataclasses.replace(TUNED, ref_p_toward=0.0)
    r = D.training_reference(old.n_ctrl, _rng(0, 0, _S_CTRL_REF), old)
    assert r.min() == pytest.approx(-0.231, abs=1e-3) and r.max() < 0.02


def test_axis_moments_inverts_body_moments():
    g = np.random.default_rng(4)
    p = P.to_array()
    for _ in range(20):
        q = g.normal(size=4)
        q[0] = abs(q[0]) + 0.3
        q /= np.linalg.norm(q)
        v = g.uniform(-2, 2, 3)
        u = body_moments(q, v, p, np.empty(3))
        back = rnnstr.axis_moments(q, u, p, np.empty(3))
        np.testing.assert_allclose(back, v, rtol=0, atol=1e-12)
    # at the identity both are the identity
    np.testing.assert_allclose(rnnstr.axis_moments(np.array([1.0, 0, 0, 0]),
                                                   np.array([0.1, -0.2, 0.3]), p,
                                                   np.empty(3)), [0.1, -0.2, 0.3], atol=1e-16)


def _law(tuned_profile):
    nets = W.load_weights(profile="tuned" if tuned_profile else "paper")
    x0 = np.zeros(13)
    x0[6] = 1.0
    return rnnstr.build(P, 0.001, x0, nets, tuned_profile=tuned_profile)


def test_unwind_takes_the_made_moment_only_when_limited():
    law = _law(True)
    assert law.output == OUT_MOMENTS_PRIORITISED
    assert rnnstr.ATTITUDE_TUNED.output == rnnstr.ATTITUDE_ONLINE_TUNED.output == law.output
    assert rnnstr.ATTITUDE.output == rnnstr.ATTITUDE_ONLINE.output == OUT_MOMENTS
    q = np.array([0.97, 0.1, -0.05, -0.2])
    q /= np.linalg.norm(q)
    cmd = np.zeros(CMD_WIDTH)
    cmd[CMD_UACH:CMD_UACH + 4] = [9.0, 0.4, -0.3, 0.05]
    mem = law.state[rnnstr._S_MEM:rnnstr._S_MEM + 6]
    mem[1::2] = [1.5, -1.7, 2.0]
    rnnstr.unwind(law, q, cmd, np.empty(3))  # made what was asked: nothing changes
    np.testing.assert_array_equal(mem[1::2], [1.5, -1.7, 2.0])
    cmd[CMD_LIMITED] = 1.0
    rnnstr.unwind(law, q, cmd, np.empty(3))
    want = rnnstr.axis_moments(q, cmd[CMD_UACH + 1:CMD_UACH + 4],
                               law.cfg[rnnstr.mrac.N_AX_CFG:rnnstr._C_ULIM], np.empty(3))
    np.testing.assert_allclose(mem[1::2], want, rtol=0, atol=1e-15)
    assert mem[0::2].tolist() == [0.0, 0.0, 0.0]  # y(k-1) untouched


def test_paper_law_never_unwinds():
    law = _law(False)
    assert law.output == OUT_MOMENTS
    cmd = np.zeros(CMD_WIDTH)
    cmd[CMD_LIMITED] = 1.0
    cmd[CMD_UACH:CMD_UACH + 4] = [9.0, 0.4, -0.3, 0.05]
    mem = law.state[rnnstr._S_MEM:rnnstr._S_MEM + 6]
    mem[1::2] = [0.5, -0.7, 1.0]
    rnnstr.unwind(law, np.array([1.0, 0, 0, 0]), cmd, np.empty(3))
    np.testing.assert_array_equal(mem[1::2], [0.5, -0.7, 1.0])


def test_rate_coefficients_give_the_previous_output_of_eq27_exactly():
    h = TUNED.h
    coef = rnnstr.rate_coefficients(P, h)
    g = np.random.default_rng(7)
    for axis in range(3):
        ad, bd = D.plant_discrete(axis, P, h)
        xs = [np.array([0.1, -0.3])]
        us = g.uniform(-2, 2, 50)
        for u in us:
            xs.append(ad @ xs[-1] + bd * u)
        a, b, c = coef[axis]
        for k in range(1, 51):
            got = a * xs[k][0] + b * xs[k][1] + c * us[k - 1]
            assert got == pytest.approx(xs[k - 1][0], abs=1e-12)


def test_gyro_input_only_in_the_tuned_law():
    tuned_law, paper_law = _law(True), _law(False)
    assert tuned_law.cfg[rnnstr._C_RATE] == 1.0 and rnnstr.GYRO_RATE
    np.testing.assert_array_equal(paper_law.cfg[rnnstr._C_RATE:rnnstr._C_NETS], 0.0)
    np.testing.assert_allclose(tuned_law.cfg[rnnstr._C_RATE + 1:rnnstr._C_NETS],
                               rnnstr.rate_coefficients(P, TUNED.h).ravel(), rtol=0, atol=0)
    q = np.array([0.97, 0.1, -0.05, -0.2])
    qdot = np.array([0.3, -0.1, 0.2])
    for law in (tuned_law, paper_law):
        law.state[rnnstr._S_MEM:rnnstr._S_MEM + 6] = [0.09, 0.5, -0.04, -0.3, -0.21, 0.1]
    a, b, c = rnnstr.rate_coefficients(P, TUNED.h)[1]
    assert rnnstr.previous_output(tuned_law.cfg, tuned_law.state, q, qdot, 1) == pytest.approx(
        a * -0.05 + b * -0.1 + c * -0.3, rel=1e-14)
    assert rnnstr.previous_output(paper_law.cfg, paper_law.state, q, qdot, 1) == -0.04
