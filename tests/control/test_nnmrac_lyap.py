"""nnmrac-lyap (issue 11 item 2): the neural adaptive element's laws against hand-derived
cases, the projection, P, hover learning of a matched force, every shipped scenario."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from quadmrac import simulate
from quadmrac.control import mrac, tuned
from quadmrac.control import nnmrac_lyap as NL
from quadmrac.control.stacks import Stack, get_stack
from quadmrac.model.params import QuadrotorParams
from quadmrac.model.plant import hover_state
from quadmrac.world.disturbances import Bias, Disturbance, Sine
from quadmrac.world.scenario import Scenario, load_scenario, scenario_names
from quadmrac.world.trajectories import hover

P = QuadrotorParams()


def _stack(**changes) -> Stack:
    g = dataclasses.replace(NL.GAINS, **changes)
    spec = dataclasses.replace(NL.POSITION_TUNED, build=functools.partial(NL.build, gains=g))
    return Stack("nnmrac-lyap", spec, mrac.ATTITUDE_TUNED, profile="tuned")


def _col(log, name):
    return log.adaptive[:, log.adaptive_names.index(name)]


def test_weight_rates_hand_derived():
    """n_in 2, one tanh neuron + bias, two outputs; every entry worked out by hand."""
    xbar = np.array([1.0, 0.5])
    V = np.array([[0.2], [0.4]])            # z = 0.2 + 0.5 * 0.4 = 0.4
    W = np.array([[0.1, -0.2], [0.3, 0.5]])  # rows: bias neuron, tanh neuron
    r = np.array([0.01, -0.02])              # |r| = sqrt(5e-4)
    kappa = 0.5
    z, sig, dsig, nu = np.zeros(1), np.zeros(2), np.zeros(1), np.zeros(2)
    NL.forward(W, V, xbar, z, sig, dsig, nu)
    t = math.tanh(0.4)                       # 0.379949
    d = 1.0 - t * t                          # 0.855639
    assert z[0] == pytest.approx(0.4) and sig[0] == 1.0 and sig[1] == pytest.approx(t)
    assert nu == pytest.approx([0.1 + 0.3 * t, -0.2 + 0.5 * t])
    Wdot, Vdot = np.zeros((2, 2)), np.zeros((2, 1))
    V0 = np.array([[0.1], [0.0]])            # e-modification's centre: V's start
    NL.weight_rates(W, V, V0, xbar, z, sig, dsig, r, kappa, Wdot, Vdot)
    rn = math.sqrt(5e-4)
    a1 = t - d * 0.4                         # sigma - sigma' V^T xbar, tanh neuron: 0.037694
    expect_w = [[1.0 * 0.01 - kappa * rn * 0.1, 1.0 * -0.02 - kappa * rn * -0.2],
                [a1 * 0.01 - kappa * rn * 0.3, a1 * -0.02 - kappa * rn * 0.5]]
    g = d * (0.01 * 0.3 - 0.02 * 0.5)        # r W^T sigma' = -0.007 d
    expect_v = [[1.0 * g - kappa * rn * (0.2 - 0.1)], [0.5 * g - kappa * rn * 0.4]]
    np.testing.assert_allclose(Wdot, expect_w, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Vdot, expect_v, rtol=1e-12, atol=1e-15)
    assert a1 == pytest.approx(0.037694, abs=1e-6) and g == pytest.approx(-0.0059895, abs=1e-7)


def test_adaptation_lowers_the_lyapunov_derivative():
    """The sign of the laws: with nu_ad = W^T sigma and the error driven by f - nu_ad, one
    Euler step of W along its law (no e-mod) moves nu_ad toward f when e^T P b > 0 (the
    vehicle pushed ahead of its model by f > nu_ad), i.e. nu_ad grows."""
    xbar = np.array([1.0, 0.3])
    V = np.array([[0.1], [-0.2]])
    W = np.zeros((2, 1))
    z, sig, dsig, nu = np.zeros(1), np.zeros(2), np.zeros(1), np.zeros(1)
    Wdot, Vdot = np.zeros((2, 1)), np.zeros((2, 1))
    NL.forward(W, V, xbar, z, sig, dsig, nu)
    NL.weight_rates(W, V, V, xbar, z, sig, dsig, np.array([1e-3]), 0.0, Wdot, Vdot)
    W2 = W + 0.01 * Wdot
    nu2 = np.zeros(1)
    NL.forward(W2, V, xbar, z, sig, dsig, nu2)
    assert nu2[0] > nu[0]


def test_projection_identity_inside_and_tangent_on_the_bound():
    rng = np.random.default_rng(1)
    tmax, eps = 2.0, 0.1
    theta = rng.normal(size=12)
    theta *= 0.9 * tmax / math.sqrt(1 + eps) / np.linalg.norm(theta)  # inside: f < 0
    y = rng.normal(size=12)
    y0 = y.copy()
    NL.projection(theta, y, tmax, eps)
    np.testing.assert_array_equal(y, y0)
    theta *= tmax / np.linalg.norm(theta)   # on the bound: f = 1
    y = theta + rng.normal(size=12) * 0.1   # pointing outward
    NL.projection(theta, y, tmax, eps)
    assert abs(theta @ y) < 1e-12           # tangent: the norm stops growing
    y = -theta.copy()                       # inward: unchanged
    NL.projection(theta, y, tmax, eps)
    np.testing.assert_array_equal(y, -theta)
    # in the band f in (0, 1): the radial component is scaled by 1 - f
    theta *= math.sqrt((1 + 0.5 * eps) / (1 + eps))  # f = 0.5
    y = theta.copy()
    NL.projection(theta, y, tmax, eps)
    np.testing.assert_allclose(y, 0.5 * theta, rtol=1e-12)


def test_projected_steps_keep_the_norm_within_its_bound():
    """A persistent outward rate with a tangent part (what drifts an unmodified law) for
    10^4 Euler steps: the norm reaches the bound and never passes it."""
    rng = np.random.default_rng(2)
    theta = np.zeros(20)
    norms = []
    for _ in range(10_000):
        y = 5.0 + rng.normal(size=20)
        NL.projected_step(theta, y, 200.0, 0.01, 3.0, 0.1)
        norms.append(np.linalg.norm(theta))
    assert max(norms) <= 3.0 + 1e-12 and norms[-1] > 2.9


def test_P_solves_the_lyapunov_equation_and_is_in_the_cfg():
    A = tuned.POSITION_MODEL.A
    Pm = NL.lyapunov_P(tuned.POSITION_MODEL)
    np.testing.assert_allclose(A.T @ Pm + Pm @ A, -np.eye(2), atol=1e-12)
    assert np.allclose(Pm, Pm.T) and np.all(np.linalg.eigvalsh(Pm) > 0)
    law = NL.build(P, 0.01, hover_state((0, 0, 1)))
    np.testing.assert_allclose(law.cfg[NL.C_PB:NL.C_PB + 2], Pm[:, 1], rtol=1e-12)
    assert law.id == 6 and law.state.size == NL.sizes(NL.N_IN, NL.GAINS.n_hidden)["n_state"]


def test_bad_gains_name_the_field():
    with pytest.raises(ValueError, match="LyapGains.gamma_w must be a finite number > 0"):
        NL.LyapGains(gamma_w=-1.0)
    with pytest.raises(ValueError, match="LyapGains.kappa must be a finite number >= 0"):
        NL.LyapGains(kappa=float("nan"))
    with pytest.raises(ValueError, match="LyapGains.scales"):
        NL.LyapGains(scales=(1.0,))


def _hover(duration, dist):
    return Scenario(name="hover", trajectory=hover((0.0, 0.0, 2.0)), duration=duration,
                    initial_state=tuple(hover_state((0.0, 0.0, 2.0))), disturbance=dist)


def test_learns_a_constant_matched_force_at_hover():
    """0.8 N on x, -0.5 N on z. The baseline (adaptation off) is left F / k1 off
    (k1 = m wn^2 = 16.85 N/m: 4.75 cm and 2.97 cm); the network's bias neuron takes the
    force up (u_ad -> -F) and the error settles an order of magnitude below."""
    sc = _hover(30.0, Disturbance([Bias(0.8, "force", ("x",)), Bias(-0.5, "force", ("z",))]))
    k1 = tuned.position_gain(P, 0)[0]
    base = simulate(sc, _stack(gamma_w=1e-12, gamma_v=1e-12))
    e_base = base.state[-1, :3] - base.pos_des[-1]
    np.testing.assert_allclose(e_base, [0.8 / k1, 0.0, -0.5 / k1], rtol=2e-3, atol=1e-5)
    log = simulate(sc, "nnmrac-lyap", profile="tuned")
    assert not log.diverged
    late = log.t >= 25.0
    e = np.abs(log.state[late, :3] - log.pos_des[late]).max(axis=0)
    assert e[0] < 0.1 * 0.8 / k1 and e[2] < 0.1 * 0.5 / k1
    assert _col(log, "u_ad_x")[-1] == pytest.approx(-0.8, rel=0.1)
    assert _col(log, "u_ad_z")[-1] == pytest.approx(0.5, rel=0.1)


@pytest.mark.slow
def test_weights_stay_bounded_on_a_long_disturbed_hover():
    """10 min hover under sin(3t) N on each axis + 0.5 N on x, y (no persistent excitation
    of the network's features): the norms stay inside their bounds and the tracking does not
    degrade (last minute within 2x of the first)."""
    d = Disturbance([Sine(1.0, 3.0, 0.0, "force", ("x", "y", "z")), Bias(0.5, "force", ("x", "y"))])
    log = simulate(_hover(600.0, d), "nnmrac-lyap", profile="tuned")
    assert not log.diverged
    assert _col(log, "W_fro").max() <= NL.GAINS.w_max + 1e-9
    assert _col(log, "V_fro").max() <= NL.GAINS.v_max + 1e-9
    err = np.linalg.norm(log.state[:, :3] - log.pos_des, axis=1)

    def rms(a, b):
        s = (log.t >= a) & (log.t < b)
        return np.sqrt(np.mean(err[s] ** 2))

    assert rms(540, 600) < 2.0 * rms(5, 60)


@pytest.mark.parametrize("name", scenario_names())
def test_flies_every_shipped_scenario(name):
    """Tuned profile, full scenarios. Measured settled RMSE (2026-12-16): helical 0.34 cm,
    main 0.41, main-unmatched-fast 4.50, main-unmatched-slow 1.21, main-matched 12.7 cm (its
    landing asks for more than free fall, docs/paper-map.md)."""
    log = simulate(load_scenario(name), "nnmrac-lyap", profile="tuned")
    assert not log.diverged and log.profile == "tuned"
    s = log.t >= log.settle_s
    rmse = np.sqrt(np.mean(np.sum((log.state[s, :3] - log.pos_des[s]) ** 2, axis=1)))
    assert rmse < (0.25 if name == "main-matched" else 0.08)
    assert _col(log, "W_fro").max() <= NL.GAINS.w_max + 1e-9
    assert _col(log, "V_fro").max() <= NL.GAINS.v_max + 1e-9
    assert np.all(np.isfinite(log.adaptive))


def test_stack_is_registered_for_the_tuned_profile_only():
    st = get_stack("nnmrac-lyap", "tuned")
    assert st.position is NL.POSITION_TUNED and st.attitude is mrac.ATTITUDE_TUNED
    assert st.builtin and not st.neural
    with pytest.raises(ValueError, match="no 'paper' profile"):
        get_stack("nnmrac-lyap", "paper")


def test_zero_at_rest_laws_are_the_gradient_of_the_shifted_regressor():
    """ZERO_AT_REST: sigma = [1, tanh(V^T xbar) - tanh(V^T xbar0)] (xbar0 = [1, 0, ...]) is
    [1, 0, ...] at rest, so nu there is W's bias row; the laws are the unshifted ones with
    this regressor's derivative in V (finite differences): Vdot = d(r W^T sigma)/dV and W's
    Taylor term sigma - (d sigma / dV) . V."""
    rng = np.random.default_rng(3)
    n_in, n_h = 4, 3
    V = rng.normal(0.0, 0.5, (n_in, n_h))
    W = rng.normal(0.0, 0.5, (n_h + 1, 2))
    r = np.array([0.02, -0.01])
    z, sig, dsig, nu = np.zeros(n_h), np.zeros(n_h + 1), np.zeros(n_h), np.zeros(2)
    rest = np.r_[1.0, np.zeros(n_in - 1)]
    NL.forward(W, V, rest, z, sig, dsig, nu, True)
    np.testing.assert_allclose(sig, np.r_[1.0, np.zeros(n_h)], atol=1e-15)
    np.testing.assert_allclose(nu, W[0], rtol=1e-14)
    xbar = np.r_[1.0, rng.uniform(-1.0, 1.0, n_in - 1)]

    def shifted(Vm):
        return np.r_[1.0, np.tanh(Vm.T @ xbar) - np.tanh(Vm[0])]

    NL.forward(W, V, xbar, z, sig, dsig, nu, True)
    np.testing.assert_allclose(sig, shifted(V), rtol=1e-14)
    Wdot, Vdot = np.zeros_like(W), np.zeros_like(V)
    NL.weight_rates(W, V, V, xbar, z, sig, dsig, r, 0.0, Wdot, Vdot, True)
    d = 1e-6
    jac = np.zeros((n_h + 1, n_in, n_h))  # d sigma_j / d V[k, c]
    for k in range(n_in):
        for c in range(n_h):
            Vp, Vm = V.copy(), V.copy()
            Vp[k, c] += d
            Vm[k, c] -= d
            jac[:, k, c] = (shifted(Vp) - shifted(Vm)) / (2 * d)
    np.testing.assert_allclose(Vdot, np.einsum("jkc,ji,i->kc", jac, W, r), rtol=1e-6, atol=1e-12)
    taylor = sig - np.einsum("jkc,kc->j", jac, V)
    np.testing.assert_allclose(Wdot, np.outer(taylor, r), rtol=1e-6, atol=1e-12)
    # unshifted (rest=False) on the same input: the published laws, other rates
    W2, V2 = np.zeros_like(W), np.zeros_like(V)
    NL.forward(W, V, xbar, z, sig, dsig, nu)
    NL.weight_rates(W, V, V, xbar, z, sig, dsig, r, 0.0, W2, V2)
    assert np.abs(V2[0] - Vdot[0]).max() > 1e-4 and np.abs(V2[1:] - Vdot[1:]).max() < 1e-15
