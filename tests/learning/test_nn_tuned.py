"""The tuned NN stacks (issue 10, items 1 and 3): networks trained for the tuned loop, shipped
in weights/tuned, flown by default by the tuned stacks; docs/neural-tuned.md."""

from __future__ import annotations

import numpy as np
import pytest

from quadmrac.analysis.metrics import flight_metrics
from quadmrac.control import tuned
from quadmrac.control.stacks import get_stack
from quadmrac.control import weights as W
from quadmrac.learning import rnnstr_data as D
from quadmrac.learning import rnnstr_training as TR
from quadmrac.learning import training as T
from quadmrac.learning.training_configs import TUNED, attitude_config
from quadmrac.model.params import QuadrotorParams
from quadmrac.sim.simulate import simulate
from quadmrac.world.scenario import load_scenario

P = QuadrotorParams()
FAST = dict(plant_epochs=30, init_epochs=30, max_nfev=3)

# settled position RMSE [m] measured with the shipped tuned weights (docs/neural-tuned.md)
# with the tuned profile's robust default (e-modification, docs/robust.md); unmodified they
# were 0.00273, 0.00287, 0.00286, 0.00302, 0.00289, 0.00300
# Re-measured with issue 18's saturation handling (2026-12-19; docs/paper-map.md, "A known
# limit"): helical mrac 0.00263 -> 0.00269, nnmrac-offline 0.00272 -> 0.00277, nnmrac-online
# 0.00279 -> 0.00286; main unchanged
# Retrained tuned attitude networks (references of both signs) behind the prioritising
# allocation with u(k-1) as made (2026-12-20; docs/neural-tuned.md, "Wind and saturation"):
# helical nnmrac-offline 0.00277 -> 0.00219, nnmrac-online 0.00286 -> 0.00263; main
# nnmrac-offline 0.00287 -> 0.00289, nnmrac-online 0.00299 -> 0.00300
MEASURED = {
    # since the prefilter's start at the vehicle and the attitude-lag lead (issue 18,
    # tuned.PREFILTER_FROM_VEHICLE, tuned.ATTITUDE_LAG_S), and its entry at 0.3 of the
    # vehicle's acceleration with no lead on z (tuned.prefilter_entry, tuned.lead)
    ("helical", "mrac"): 0.00233, ("helical", "nnmrac-offline"): 0.00230,
    # attitude networks online (issue 10 item 6); their learnt change leaks back at rest and
    # the position network's change is zero at rest, its online step along the change's
    # gradient (rnnstr.REST_LEAK, nnmrac.ZERO_AT_REST)
    ("helical", "nnmrac-online"): 0.00229,
    ("main", "mrac"): 0.00274, ("main", "nnmrac-offline"): 0.00266,
    ("main", "nnmrac-online"): 0.00267,
}


@pytest.fixture(scope="module")
def nets():
    return W.load_weights(profile="tuned")


def test_tuned_weights_load_and_match_the_tuned_loop(nets):
    assert nets["attitude_sample_time"] == pytest.approx(1.0 / load_scenario("main").attitude_rate_hz)
    assert nets["attitude_sample_time"] == TUNED.h
    assert nets["attitude_u_limit"] == TUNED.u_lim
    assert nets["position"].n_in == T.TUNED_POSITION_INPUTS
    assert nets["position_meta"]["profile"] == "tuned"
    assert all(m["profile"] == "tuned" for m in nets["attitude_meta"])
    assert W.shipped_dir("tuned") == W.shipped_dir() / "tuned"
    # the paper's folder is still the paper's
    assert W.load_weights()["attitude_sample_time"] == 0.05


def test_tuned_config():
    assert attitude_config("paper") is D.PAPER and attitude_config("tuned") is TUNED
    assert TUNED.model == tuned.ATTITUDE_MODEL and TUNED.h == 0.005
    with pytest.raises(ValueError):
        attitude_config("nope")


def test_multiscale_reference_amplitudes():
    r = D.training_reference(TUNED.n_ctrl, 3, TUNED)
    steps = np.abs(np.diff(r))
    steps = steps[steps > 0]
    assert np.max(np.abs(r)) <= TUNED.ref_range + 1e-12
    assert steps.min() >= TUNED.ref_small * (1 - 1e-9)
    assert steps.max() <= TUNED.ref_step * (1 + 1e-9) + 1e-12
    assert np.median(steps) < 0.03  # many small steps
    assert np.array_equal(r, D.training_reference(TUNED.n_ctrl, 3, TUNED))


@pytest.mark.parametrize("name", ["helical", "main"])
def test_tuned_nn_stacks_fly_like_tuned_mrac(nets, name):
    sc = load_scenario(name)
    got = {}
    for ctrl in ("mrac", "nnmrac-offline", "nnmrac-online"):
        log = simulate(sc, ctrl, profile="tuned", weights=nets)
        assert not log.diverged
        got[ctrl] = flight_metrics(log)["rmse_position_settled_m"]
        assert got[ctrl] == pytest.approx(MEASURED[(name, ctrl)], rel=0.02, abs=2e-5)
        assert got[ctrl] <= 0.02
    for ctrl in ("nnmrac-offline", "nnmrac-online"):
        assert got[ctrl] <= 1.2 * got["mrac"]


def test_tuned_stacks_load_the_tuned_weights_by_default():
    sc = load_scenario("main").with_(duration=6.0)
    a = simulate(sc, "nnmrac-offline", profile="tuned")
    b = simulate(sc, "nnmrac-offline", profile="tuned", weights=W.shipped_dir("tuned"))
    assert np.array_equal(a.state, b.state)
    assert get_stack("nnmrac-offline", "tuned").attitude.period(W.load_weights(profile="tuned")) == 0.005


def test_ablation_zero_parameters_is_worse_than_the_network(nets):
    sc = load_scenario("main").with_(duration=30.0)
    rm = {c: flight_metrics(simulate(sc, c, profile="tuned", weights=nets))["rmse_position_settled_m"]
          for c in ("nnmrac-zero", "nnmrac-teacher", "nnmrac-offline")}
    assert rm["nnmrac-offline"] < rm["nnmrac-zero"]
    assert rm["nnmrac-offline"] <= 1.2 * rm["nnmrac-teacher"]


def test_online_tuned_changes_the_network_offline_does_not(nets):
    sc = load_scenario("main-unmatched-fast").with_(duration=10.0)
    before = [a.copy() for a in nets["position"].arrays()]
    off = simulate(sc, "nnmrac-offline", profile="tuned", weights=nets)
    on = simulate(sc, "nnmrac-online", profile="tuned", weights=nets)
    assert all(np.array_equal(a, b) for a, b in zip(before, nets["position"].arrays()))
    n = len(off.adaptive_names)  # the position law's columns (online adds the attitude's)
    assert on.adaptive_names[:n] == off.adaptive_names
    assert not np.allclose(off.adaptive, on.adaptive[:, :n])


@pytest.mark.slow
def test_tuned_attitude_training_is_deterministic_and_seed_dependent():
    p1, c1, r1 = TR.train_axis(1, P, 5, cfg=TUNED, **FAST)
    p2, c2, r2 = TR.train_axis(1, P, 5, cfg=TUNED, **FAST)
    for a, b in zip(p1.arrays() + c1.arrays(), p2.arrays() + c2.arrays()):
        assert np.array_equal(a, b)
    assert r1["h"] == 0.005 and r1["profile"] == "tuned" and r1["u_lim"] == TUNED.u_lim
    p3, c3, _ = TR.train_axis(1, P, 6, cfg=TUNED, **FAST)
    assert not np.array_equal(c1.W1, c3.W1)


def test_tuned_position_data_is_deterministic():
    X1, Y1, spec = T.generate_position_data_tuned(P, 3, n_samples=500, n_flights=1)
    X2, Y2, _ = T.generate_position_data_tuned(P, 3, n_samples=500, n_flights=1)
    assert X1.shape == (500, 21) and Y1.shape == (500, 9)
    assert np.array_equal(X1, X2) and np.array_equal(Y1, Y2)
    assert spec["lead_s"] == T.TUNED_LEAD_S


def test_shipped_tuned_attitude_networks_follow_the_tuned_model(nets):
    for axis, meta in enumerate(nets["attitude_meta"]):
        assert meta["h"] == 0.005
        assert meta["test_rmse_true"] < 0.01 * meta["test_rmse_zero"] * 10


def test_online_attitude_learning_changes_weights_only_past_the_threshold(nets):
    from quadmrac.control import rnnstr
    from quadmrac.model.plant import hover_state

    x0 = np.asarray(hover_state((0.0, 0.0, 5.0)), dtype=float)
    law = rnnstr.build_online_tuned(P, 0.005, x0, nets)
    n_w = law.state.size - rnnstr._S_NETS - rnnstr._N_ON_STATE
    weights = lambda: law.state[rnnstr._S_NETS:rnnstr._S_NETS + n_w].copy()  # noqa: E731
    cmd = np.zeros(8)
    cmd[0], cmd[1] = P.m * P.g, 1.0
    out = np.zeros(4)
    w0 = weights()
    for _ in range(5):  # q_d = q: the model-following error stays 0, below the dead zone
        rnnstr.attitude_tick_online(law, x0, cmd, out)
    assert np.array_equal(weights(), w0)
    cmd[1], cmd[2] = np.cos(0.05), np.sin(0.05)  # the model moves, the (frozen) vehicle not
    rnnstr.attitude_tick_online(law, x0, cmd, out)
    e = law.state[rnnstr.mrac.S_XM] - x0[7]
    assert abs(e) > rnnstr.ONLINE_THRESHOLD
    rnnstr.attitude_tick_online(law, x0, cmd, out)
    assert not np.array_equal(weights(), w0)


def test_frozen_attitude_stack_flies(nets):
    log = simulate(load_scenario("main").with_(duration=20.0), "nnmrac-online+frozen-att",
                   profile="tuned", weights=nets)
    assert not log.diverged
    assert flight_metrics(log)["rmse_position_settled_m"] < 0.01


@pytest.mark.slow
def test_tuned_training_reproduces_the_shipped_networks():
    from quadmrac.control.networks import load_ffnn

    # Bit for bit only on the BLAS kernel the networks were trained with: Levenberg-Marquardt's
    # hundreds of steps carry the kernel's rounding into the weights (measured on OpenBLAS's
    # Haswell kernel: 2.4e-6 relative with 1 thread, 5.6e-6 with 2, against the shipped
    # files). Retraining on one machine is bit-identical (the tests above); against the
    # shipped files the position network's tolerance is 1e-4 relative.
    tol = {"rtol": 1e-4, "atol": 1e-7}
    net, rec, meta, _ = T.train_position(P, 0, profile="tuned")
    shipped, smeta = load_ffnn(W.shipped_dir("tuned") / W.POSITION)
    for a, b in zip(net.arrays(), shipped.arrays()):
        np.testing.assert_allclose(a, b, **tol)
    assert smeta["data"]["lead_s"] == T.TUNED_LEAD_S and smeta["profile"] == "tuned"


@pytest.mark.slow
@pytest.mark.xfail(reason="not reproducible across BLAS kernels: retrained on OpenBLAS's "
                   "Haswell kernel (2026-12-19) the tuned q2 attitude networks land in another "
                   "minimum, test RMSE 2.5e-3 against the shipped 4.8e-4 (docs/neural-tuned.md); "
                   "the networks shipped since 2026-12-20 were trained on this machine (XPASS here)",
                   strict=False)
def test_tuned_attitude_training_reproduces_the_shipped_quality():
    from quadmrac.control.networks import load_ffnn

    # The weights do not survive another BLAS kernel (LM on the recurrent fit lands in
    # another minimum); the quality recorded in the shipped files should, and does not here.
    plant, ctrl, report = TR.train_axis(1, P, 0, cfg=TUNED)
    _, pmeta = load_ffnn(W.shipped_dir("tuned") / W.plant_name("q2"))
    _, cmeta = load_ffnn(W.shipped_dir("tuned") / W.ctrl_name("q2"))
    assert report["plant_test_mse"] == pytest.approx(pmeta["plant_test_mse"], rel=0.05)
    assert report["test_rmse_true"] == pytest.approx(cmeta["test_rmse_true"], rel=0.05)


def test_weights_of_the_other_profile(tmp_path):
    import shutil

    from quadmrac.control.networks import WeightsError

    # a folder records its profile: loading it without naming the profile is the same
    assert W.load_weights(W.shipped_dir("tuned"))["profile"] == "tuned"
    sc = load_scenario("main").with_(duration=2.0)
    # the paper's shipped default handed to a tuned stack (what `quadmrac fly` loads when
    # given no --weights) means the tuned stack's own shipped networks
    a = simulate(sc, "nnmrac-offline", profile="tuned", weights=W.load_weights())
    b = simulate(sc, "nnmrac-offline", profile="tuned")
    assert np.array_equal(a.state, b.state)
    # any other folder of the other profile is refused in one line
    shutil.copytree(W.shipped_dir("tuned"), tmp_path / "w")
    with pytest.raises(WeightsError, match="trained for the 'tuned' profile"):
        simulate(sc, "nnmrac-offline", profile="paper", weights=tmp_path / "w")


def test_undeclared_weights_folder_is_paper_networks(tmp_path):
    """A folder that records no profile (written before profiles existed) holds paper
    networks: a tuned stack refuses it in one line (review: it used to fly them silently)."""
    import shutil

    from quadmrac.control.networks import WeightsError

    folder = tmp_path / "w"
    shutil.copytree(W.shipped_dir(), folder)
    assert W.load_weights(folder, "tuned")["profile"] == "paper"
    with pytest.raises(WeightsError, match="trained for the 'paper' profile"):
        simulate(load_scenario("main").with_(duration=1.0), "nnmrac-offline", profile="tuned",
                 weights=folder)
