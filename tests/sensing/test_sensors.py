"""Sensors as they are (issue 18, item 1): noise densities, bias random walks, delays, seeds,
presets and their validation."""

import math

import numpy as np
import pytest
from numba import njit
from scipy import stats

from quadmrac.sensing import config as C
from quadmrac.sensing.sense import build, sense
from quadmrac.sensing.sensors import (
    C_ACC_SIG,
    C_GYR_SIG,
    S_BA,
    S_BG,
    S_IMU,
    S_MEAS,
    S_NEW,
    deliver_all,
    normal,
    normal2,
    sensors_step,
)
from quadmrac.world.scenario import ScenarioError, _parse

DT = 0.001


def _x0():
    x = np.zeros(13)
    x[2], x[6] = 1.0, 1.0
    return x


def _cfg(sensors, estimator=None):
    if estimator is None:
        estimator = {"kind": "truth"}
    return C.parse(sensors, estimator)


@njit
def _run_static(s, x, n, out_imu, out_bias):
    """n plant steps on a fixed true state; the IMU samples and true biases at IMU ticks."""
    m = 0
    for k in range(n):
        sensors_step(s, k, x)
        deliver_all(s, k)
        if s.state[S_NEW] != 0.0:
            for a in range(6):
                out_imu[m, a] = s.state[S_IMU + a]
                out_bias[m, a] = s.state[S_BG + a]
            m += 1
    return m


def _static(sensors, n, seed=1):
    s = build(_cfg(sensors), DT, seed, _x0())
    imu, bias = np.zeros((n, 6)), np.zeros((n, 6))
    m = _run_static(s, _x0(), n, imu, bias)
    return s, imu[:m], bias[:m]


@njit
def _normals(rng, out):
    for k in range(out.shape[0]):
        out[k, 0], out[k, 1] = normal2(rng, 0)


def test_polar_normals_are_standard_normal_pairs():
    """Marsaglia's polar method (sensors.normal2): 400,000 pairs of one stream against N(0, 1):
    the moments, a Kolmogorov-Smirnov test, the tails at 3 and 4 sigma, the two draws of a
    pair and successive pairs uncorrelated; the same stream state gives the same draws."""
    z = np.zeros((400_000, 2))
    _normals(np.array([12345], np.uint64), z)
    for col in (z[:, 0], z[:, 1], z.ravel()):
        n = col.size
        assert abs(col.mean()) < 4.0 / math.sqrt(n)
        assert abs(col.std() - 1.0) < 4.0 * math.sqrt(0.5 / n)
        assert abs(stats.kurtosis(col)) < 4.0 * math.sqrt(24.0 / n)
        assert stats.kstest(col, "norm").pvalue > 1e-3
    f = z.ravel()
    for c in (3.0, 4.0):
        p = 2 * stats.norm.sf(c)
        assert abs((np.abs(f) > c).mean() - p) < 5.0 * math.sqrt(p / f.size)
    assert abs(np.corrcoef(z[:, 0], z[:, 1])[0, 1]) < 4.0 / math.sqrt(z.shape[0])
    assert abs(np.corrcoef(f[:-1], f[1:])[0, 1]) < 4.0 / math.sqrt(f.size)
    z2 = np.zeros((1000, 2))
    _normals(np.array([12345], np.uint64), z2)
    assert np.array_equal(z2, z[:1000])
    r1, r2 = np.array([7], np.uint64), np.array([7], np.uint64)
    assert normal(r1, 0) == normal2(r2, 0)[0] and r1[0] == r2[0]


def test_noise_density_gives_the_per_sample_sigma_at_two_rates():
    gd, ad = 2.4e-4, 1.7e-3
    dens = {}
    for rate in (1000.0, 250.0):
        imu = {"rate_hz": rate, "gyro_noise_density": gd, "accel_noise_density": ad}
        s, samples, _ = _static({"imu": imu}, 80_000)
        assert s.cfg[C_GYR_SIG] == pytest.approx(gd * math.sqrt(rate), rel=1e-12)
        assert s.cfg[C_ACC_SIG] == pytest.approx(ad * math.sqrt(rate), rel=1e-12)
        white = samples - np.array([0, 0, 0, 0, 0, 9.81])  # truth at rest: w = 0, f = +g z
        dens[rate] = white.std(axis=0) / math.sqrt(rate)  # the density the samples show
    for rate, d in dens.items():
        np.testing.assert_allclose(d[:3], gd, rtol=0.1)
        np.testing.assert_allclose(d[3:], ad, rtol=0.1)
    # Allan-type: the same density seen at both rates, while the per-sample sigma halves
    np.testing.assert_allclose(dens[1000.0], dens[250.0], rtol=0.1)


@njit
def _bias_at(s, x, n, ks, out):
    j = 0
    for k in range(n):
        sensors_step(s, k, x)
        if j < ks.shape[0] and k == ks[j]:
            for a in range(6):
                out[j, a] = s.state[S_BG + a]
            j += 1


def test_bias_random_walk_grows_as_sqrt_t():
    bw, baw = 1e-3, 1e-2
    ks = np.array([500, 2000])  # t = 0.5 s and 2 s
    vals = []
    for seed in range(300):
        s = build(_cfg({"imu": {"gyro_bias_walk": bw, "accel_bias_walk": baw}}), DT, seed,
                  _x0())
        out = np.zeros((2, 6))
        _bias_at(s, _x0(), 2001, ks, out)
        vals.append(out)
    v = np.array(vals)  # (seeds, 2, 6)
    sd = v.std(axis=0)
    t = ks * DT
    for i, tt in enumerate(t):
        np.testing.assert_allclose(sd[i, :3], bw * math.sqrt(tt), rtol=0.15)
        np.testing.assert_allclose(sd[i, 3:], baw * math.sqrt(tt), rtol=0.15)
    np.testing.assert_allclose(sd[1] / sd[0], 2.0, rtol=0.15)  # sqrt(2 / 0.5)


def test_initial_bias_is_drawn_per_flight():
    b = np.array([build(_cfg({"imu": {"gyro_bias_initial": 0.01, "accel_bias_initial": 0.1}}),
                        DT, seed, _x0()).state[S_BG:S_BA + 3] for seed in range(400)])
    np.testing.assert_allclose(b.std(axis=0), [0.01] * 3 + [0.1] * 3, rtol=0.12)


@njit
def _track(s, n, log):
    x = np.zeros(13)
    x[6] = 1.0
    for k in range(n):
        x[0] = 1e-3 * k  # position = step index, so a delivered value names its time
        x[3] = 1.0
        x[2] = 2.0
        x[9] = 0.0
        sensors_step(s, k, x)
        deliver_all(s, k)
        for c in range(7):
            log[k, c] = s.state[S_MEAS + c]


def test_delays_are_exact_in_plant_steps():
    cfg = _cfg({"position": {"rate_hz": 100.0, "delay_s": 0.007, "velocity_sigma_m_s": 1e-9},
                "heading": {"rate_hz": 50.0, "delay_s": 0.003}})
    s = build(cfg, DT, 0, _x0())
    log = np.zeros((200, 7))
    _track(s, 200, log)
    assert np.isnan(log[:7, 0]).all()  # nothing before the first delivery
    for k in range(7, 200):
        newest = ((k - 7) // 10) * 10  # the last sample delivered by step k
        assert log[k, 0] == pytest.approx(1e-3 * newest, abs=1e-15)
    assert np.isnan(log[:3, 6]).all() and (log[3:, 6] == 0.0).all()
    np.testing.assert_allclose(log[7:, 3], 1.0, atol=1e-6)


def test_seeded_reproducibility_and_64_bit_seeds():
    sens = C.parse({"preset": "rtk"}, None)
    x0 = _x0()

    def flight(seed):
        s = build(sens, DT, seed, x0)
        imu, bias = np.zeros((500, 6)), np.zeros((500, 6))
        _run_static(s, x0, 500, imu, bias)
        return imu

    a, b = flight(2**62 + 1), flight(2**62 + 1)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, flight(2**62 + 2))
    assert not np.array_equal(a, flight(1))  # the high bits count
    flight(2**64 - 1)  # the largest seed is accepted
    with pytest.raises(C.SensingError, match="seed"):
        build(sens, DT, -1, x0)


def test_presets_and_default_estimator():
    assert C.parse({"preset": "ideal"}, None).estimator == "truth"
    for p in ("mocap", "rtk", "vio"):
        c = C.parse({"preset": p}, None)
        assert c.estimator == "ekf" and not c.ideal
    c = C.parse({"preset": "mocap", "position": {"sigma_m": [0.001, 0.002, 0.003]}},
                {"kind": "complementary"})
    assert c.position.sigma_m == (0.001, 0.002, 0.003) and c.position.rate_hz == 100.0
    assert c.estimator == "complementary"
    assert C.parse({"preset": "rtk"}, {"kind": "truth"}).estimator == "truth"


@pytest.mark.parametrize("sensors, estimator, field", [
    ({"preset": "lab"}, None, "sensors.preset"),
    ({"preset": "mocap", "position_sigma_m": 0.01}, None, "sensors.position_sigma_m"),
    ({"imu": {"gyro_noise_density": -1.0}}, None, "sensors.imu.gyro_noise_density"),
    ({"imu": {"gyro_noise": 1.0}}, None, "sensors.imu.gyro_noise"),
    ({"position": {"sigma_m": [1, 2]}}, None, "sensors.position.sigma_m"),
    ({"preset": "mocap"}, {"kind": "ukf"}, "estimator.kind"),
    ({"preset": "mocap"}, {"gain": 1}, "estimator.gain"),
    ({"preset": "mocap", "position": {"rate_hz": 0}}, None, "sensors.position.rate_hz"),
])
def test_bad_settings_name_their_field(sensors, estimator, field):
    with pytest.raises(C.SensingError) as e:
        C.parse(sensors, estimator)
    assert e.value.field == field and "\n" not in str(e.value)


def _scenario(extra):
    return _parse("t.toml", 'duration = 1.0\n[trajectory]\nname = "hover"\n'
                  'position = [0.0, 0.0, 2.0]\n' + extra, "t", "t.toml")


def test_scenario_tables():
    sc = _scenario('[sensors]\npreset = "rtk"\n[sensors.position]\ndelay_s = 0.1\n')
    assert sc.sensing.estimator == "ekf" and sc.sensing.position.delay_s == 0.1
    assert sc.environment is None
    legacy = _scenario("[sensors]\nposition_sigma_m = 0.01\n")
    assert legacy.sensing is None and legacy.environment.sensors.position_sigma_m == 0.01
    for text, field in [
        ('[sensors]\npreset = "mocap"\n[sensors.position]\ndelay_s = 0.0005\n',
         "sensors.position.delay_s"),
        ('[sensors]\npreset = "mocap"\n[sensors.imu]\nrate_hz = 300.0\n', "sensors.imu.rate_hz"),
        (('[sensors]\npreset = "vio"\n[sensors.imu]\nrate_hz = 500.0\n[sensors.heading]\n'
         'delay_s = 0.003\n'), "sensors.heading.delay_s"),
        ('[sensors]\nposition_sigma_m = 0.01\n[estimator]\nkind = "ekf"\n', "estimator"),
    ]:
        with pytest.raises(ScenarioError) as e:
            _scenario(text)
        assert e.value.field == field, text


def test_truth_estimator_hands_the_true_state():
    s = build(C.parse({"preset": "rtk"}, {"kind": "truth"}), DT, 3, _x0())
    x, xh = _x0(), np.zeros(13)
    x[0] = 0.3
    for k in range(5):
        sense(s, k, x, xh)
    assert np.array_equal(xh, x)
