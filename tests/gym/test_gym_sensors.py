"""quadmrac.gym with the sensors and estimator of issue 18 (sensing/): as simulate() flies them."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from quadmrac import load_scenario, simulate  # noqa: E402
from quadmrac.gym import QuadmracTrackEnv, QuadmracTrackVectorEnv  # noqa: E402
from quadmrac.gym import fleet as F  # noqa: E402
from quadmrac.sensing.sensors import I_ON  # noqa: E402


def _scenario(tmp_path, preset="mocap", extra="", trajectory='name = "helical"', seed=7,
              duration=2.0):
    p = tmp_path / f"{preset}.toml"
    p.write_text(f"duration = {duration}\nseed = {seed}\n[trajectory]\n{trajectory}\n"
                 f'[sensors]\npreset = "{preset}"\n{extra}')
    return load_scenario(p)


def _cost(obs, a, hover):
    """The step cost of docs/gym.md on an observation (float32) and action."""
    o = np.asarray(obs, float)
    eff = float(np.sum((np.asarray(a, float) - hover[:len(a)]) ** 2))
    return (F.W_POS * np.linalg.norm(o[:3]) + F.W_VEL * np.linalg.norm(o[3:6])
            + F.W_EFFORT * eff)


def test_inner_lqr_with_mocap_flies_as_simulate(tmp_path):
    """An inner tuned lqr with the mocap preset (EKF): the gym episode, its sensors seeded
    with the scenario's seed, is simulate()'s flight to 1e-12 at every log row (2 s). On an
    IMU without white noise: simulate() reads the estimate only at filter ticks and draws the
    IMU's white noise per filter period (docs/sensors.md, the period draws), the gym, whose
    observation is read between ticks, per sample (other draws of the same noise: with it,
    the two flights stay within 5 mm of each other)."""
    quiet = "[sensors.imu]\ngyro_noise_density = 0.0\naccel_noise_density = 0.0\n"
    noisy = _scenario(tmp_path)
    env = QuadmracTrackEnv(noisy, inner="lqr", profile="tuned", init_noise=0.0)
    env.reset(seed=0, options={"sensor_seed": noisy.seed})
    states = [env.state] + [env.step(np.zeros(3))[4]["state"] for _ in range(200)][1::2]
    log = simulate(noisy, "lqr", profile="tuned")
    assert 0.0 < np.abs(np.array(states)[:, :3] - log.state[:, :3]).max() < 5e-3
    sc = _scenario(tmp_path, extra=quiet)
    assert sc.sensing is not None and sc.sensing.estimator == "ekf"
    env = QuadmracTrackEnv(sc, inner="lqr", profile="tuned", init_noise=0.0)
    assert env.fleet.sens.icfg[0, I_ON] == 1
    obs, info = env.reset(seed=0, options={"sensor_seed": sc.seed})
    assert info["sensor_seed"] == sc.seed
    # at the reset the estimate is the estimator's initial state, the true initial state
    assert np.array_equal(obs, info["true_obs"]) and np.array_equal(info["state"], sc.x0)
    log = simulate(sc, "lqr", profile="tuned")
    states, gaps = [env.state], []
    for i in range(200):
        obs, r, term, trunc, info = env.step(np.zeros(3))
        assert not term
        assert np.array_equal(info["state"], env.state)
        gaps.append(np.abs(obs[:3] - info["true_obs"][:3]).max())  # estimate - truth [m]
        # the reward is the truth's cost, not the estimate's
        assert -r == pytest.approx(_cost(info["true_obs"], np.zeros(3), np.zeros(4)),
                                   rel=1e-6, abs=1e-9)
        if i % 2 == 1:  # log at 50 Hz = every second env step
            states.append(env.state)
    assert trunc
    assert np.abs(np.array(states) - log.state).max() < 1e-12
    assert not log.diverged and np.abs(log.state[-1, :3] - log.pos_des[-1]).max() < 0.05
    # the agent sees the estimate: off the truth, by about the sensors' millimetre
    gaps = np.array(gaps)
    assert gaps.min() > 0.0 and 1e-5 < np.median(gaps) < 5e-3


def test_the_reset_seed_sets_the_noise(tmp_path):
    sc = _scenario(tmp_path)
    env = QuadmracTrackEnv(sc, inner="lqr", init_noise=0.0)

    def episode(seed, options=None):
        obs, info = env.reset(seed=seed, options=options)
        out = [obs] + [env.step(np.zeros(3))[0] for _ in range(40)]
        return np.array(out), info["sensor_seed"], env.state

    a, sa, xa = episode(3)
    b, sb, xb = episode(3)
    c, sc_, xc = episode(4)
    assert sa == sb != sc_
    assert np.array_equal(a, b) and np.array_equal(xa, xb)  # same seed: same noise
    assert not np.array_equal(a[1:], c[1:]) and not np.array_equal(xa, xc)  # another: another
    assert np.array_equal(a[0], c[0])  # init_noise 0: the same start, only the noise differs
    # sensor_seed fixes the noise whatever the reset seed
    d, sd, xd = episode(3, {"sensor_seed": 123})
    e, se, xe = episode(4, {"sensor_seed": 123})
    assert sd == se == 123 and np.array_equal(d, e) and np.array_equal(xd, xe)
    assert not np.array_equal(d, a)
    with pytest.raises(ValueError, match="sensor_seed must be an integer"):
        env.reset(options={"sensor_seed": -1})
    with warnings.catch_warnings(record=True) as caught:  # Gymnasium's checker: no complaint
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    assert [str(w.message) for w in caught if "gymnasium" in str(w.filename)] == []


def test_ideal_sensors_fly_the_truth_and_observe_the_last_plant_step(tmp_path):
    """The ideal preset (estimator truth): the vehicle flies exactly as without sensors; the
    observation is the estimate of the env step's last plant step (here one env step = one
    plant step: the previous step's state), the truth's in info."""
    traj = 'name = "hover"\nposition = [0.0, 0.0, 2.0]'
    sc = _scenario(tmp_path, "ideal", trajectory=traj, duration=0.2)
    assert sc.sensing.estimator == "truth"
    plain = QuadmracTrackEnv(sc.with_(sensing=None), action="moments", step_dt=sc.dt)
    ideal = QuadmracTrackEnv(sc, action="moments", step_dt=sc.dt)
    o_p, _ = plain.reset(seed=2)
    o_i, info = ideal.reset(seed=2)
    assert np.array_equal(o_p, o_i) and np.array_equal(o_p, info["true_obs"])
    prev = o_p
    rng = np.random.default_rng(0)
    h = plain.hover_action()
    for _ in range(100):
        a = h + rng.uniform(-0.05, 0.05, 4)
        op, rp, *_ = plain.step(a)
        oi, ri, _, _, info = ideal.step(a)
        assert np.array_equal(plain.state, ideal.state) and rp == ri
        assert np.array_equal(info["true_obs"], op)
        assert np.array_equal(oi[6:18], prev[6:18])  # attitude and rates: the state's only
        prev = op
    assert np.abs(plain.state[10:13]).max() > 0.01  # it rotated: the lag is seen


@pytest.mark.slow
@pytest.mark.parametrize("kw", [{"inner": "lqr"}, {"action": "rates"}])
def test_vector_env_with_sensors_equals_single_envs(tmp_path, kw):
    """Each vehicle has its own sensors and estimator (seeded from its own generator): a
    vector env is N single envs, autoresets included (30-step episodes, 45 steps); with
    rates, the P rate loop flies on the estimate."""
    sc = _scenario(tmp_path, "rtk", duration=0.3)
    kw = {"scenario": sc, **kw}
    n = 3
    venv = QuadmracTrackVectorEnv(n, **kw)
    singles = [QuadmracTrackEnv(**kw) for _ in range(n)]
    ov, iv = venv.reset(seed=5)
    starts = [e.reset(seed=5 + i) for i, e in enumerate(singles)]
    assert np.array_equal(ov, np.stack([o for o, _ in starts]))
    assert list(iv["sensor_seed"]) == [i["sensor_seed"] for _, i in starts]
    assert len(set(iv["sensor_seed"])) == n
    rng = np.random.default_rng(3)
    n_a = venv.single_action_space.shape[0]
    done = [False] * n
    resets = differ = 0
    for _ in range(45):
        a = rng.uniform(-0.1, 0.1, (n, n_a))
        if n_a == 4:
            a[:, 0] += venv.hover_actions()[:, 0] + 0.02
        rv = venv.step(a)
        stepped = [not d for d in done]
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP autoreset: the vehicle is reset, its action ignored
                o, info = e.reset()
                r, term, trunc = 0.0, False, False
                resets += 1
            else:
                o, r, term, trunc, info = e.step(a[i])
            assert np.array_equal(rv[0][i], o) and rv[1][i] == r
            assert (rv[2][i], rv[3][i]) == (term, trunc)
            assert np.array_equal(rv[4]["true_obs"][i], info["true_obs"])
            assert np.array_equal(rv[4]["state"][i], e.state)
            done[i] = term or trunc
        # the estimate, not the truth (at a reset, the estimator starts at the true state)
        differ += sum(not np.array_equal(rv[0][i], rv[4]["true_obs"][i])
                      for i in range(n) if stepped[i])
    assert resets == n and differ == 44 * n
