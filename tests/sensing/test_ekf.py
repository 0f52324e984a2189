"""The error-state EKF (issue 18, item 2): one predict and one update against a plain NumPy /
SciPy version of the same equations, NEES within its chi-square bounds over seeded runs,
delayed fusion equal to fusing at the measurement time, estimation RMSE in mocap and rtk."""

import math

import numpy as np
import pytest
from numba import njit
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from quadmrac.sensing import config as C
from quadmrac.sensing.complementary import cf_step  # noqa: F401 (compiled with the module)
from quadmrac.sensing.ekf import (
    E_F,
    E_OUT,
    E_U,
    SMALL_ANGLE2,
    inject,
    predict,
    propagate,
    quat_exp_mul,
    update_axis,
    update_yaw,
)
from quadmrac.sensing.sense import build, reads_only_at_ticks, sense, specific_force
from quadmrac.sensing.sensors import C_ACC_SIG, C_GYR_SIG, I_N_EST, I_OUT, S_BG, S_IMU

DT = 0.001
G = 9.81


def skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def rot(q):
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()


def quat_mul_exp(q, r):
    """q (x) Exp(r) with SciPy (scalar first out)."""
    out = (Rotation.from_quat([q[1], q[2], q[3], q[0]]) * Rotation.from_rotvec(r)).as_quat()
    return np.array([out[3], out[0], out[1], out[2]])


def same_quat(a, b, tol):
    assert min(np.abs(a - b).max(), np.abs(a + b).max()) < tol


def _random_state(rng):
    x = rng.normal(size=16)
    x[6:10] /= np.linalg.norm(x[6:10])
    x[10:16] *= 0.05
    L = rng.normal(size=(15, 15)) * 0.1
    return x, L @ L.T + 1e-3 * np.eye(15)


def test_quat_exp_mul_series_and_exact_branches_match_scipy():
    """q (x) Exp(r) against SciPy for rotations below SMALL_ANGLE2 (the series: an IMU
    sample's, an update's) and above it (sqrt, cos, sin), both sides of the switch: within a
    few ulps, and a unit quaternion out (also from a q that is not unit)."""
    rng = np.random.default_rng(3)
    edge = math.sqrt(SMALL_ANGLE2)
    for mag in (0.0, 1e-9, 1e-4, 0.01, edge * (1 - 1e-12), edge * (1 + 1e-12), 0.3, 2.0):
        for _ in range(50):
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            d = rng.normal(size=3)
            r = mag * d / np.linalg.norm(d)
            out = np.zeros(4)
            quat_exp_mul(q, r[0], r[1], r[2], out)
            same_quat(out, quat_mul_exp(q, r), 4e-16)
            assert abs(np.linalg.norm(out) - 1.0) < 4e-16
            quat_exp_mul(1.5 * q, r[0], r[1], r[2], out)  # not unit: normalised exactly
            same_quat(out, quat_mul_exp(q, r), 4e-16)


def test_predict_matches_a_dense_numpy_version():
    rng = np.random.default_rng(5)
    qn = np.array([2.4e-4, 1.7e-3, 1.9e-5, 3e-3]) ** 2
    for T in (0.001, 0.004):
        x, P = _random_state(rng)
        u = np.concatenate([rng.normal(size=3), rng.normal(size=3) + [0, 0, G]])
        xo, Po = np.zeros(16), np.zeros((15, 15))
        predict(x, P, u, T, qn, G, xo, Po, np.zeros(27))
        R = rot(x[6:10])
        w, a = u[:3] - x[10:13], u[3:] - x[13:16]
        aw = R @ a + [0, 0, -G]
        A = np.zeros((15, 15))
        A[0:3, 3:6] = np.eye(3)
        A[3:6, 6:9] = -R @ skew(a)
        A[3:6, 12:15] = -R
        A[6:9, 6:9] = -skew(w)
        A[6:9, 9:12] = -np.eye(3)
        F = np.eye(15) + A * T
        Q = np.diag(np.repeat([0.0, qn[1], qn[0], qn[2], qn[3]], 3) * T)
        np.testing.assert_allclose(Po, F @ P @ F.T + Q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(xo[0:3], x[0:3] + x[3:6] * T + 0.5 * aw * T * T, atol=1e-12)
        np.testing.assert_allclose(xo[3:6], x[3:6] + aw * T, atol=1e-12)
        same_quat(xo[6:10], quat_mul_exp(x[6:10], w * T), 1e-12)
        np.testing.assert_array_equal(xo[10:16], x[10:16])


def _reference_update(x, P, H, y, Rm):
    """Batch EKF update, injection and reset in NumPy."""
    S = H @ P @ H.T + Rm
    K = P @ H.T @ np.linalg.inv(S)
    dx = K @ y
    P = (np.eye(15) - K @ H) @ P
    xn = x.copy()
    xn[0:6] += dx[0:6]
    xn[6:10] = quat_mul_exp(x[6:10], dx[6:9])
    xn[10:16] += dx[9:15]
    Gm = np.eye(15)
    Gm[6:9, 6:9] -= skew(0.5 * dx[6:9])
    P = Gm @ P @ Gm.T
    return xn, 0.5 * (P + P.T)


def test_position_velocity_update_matches_the_batch_numpy_update():
    rng = np.random.default_rng(6)
    x, P = _random_state(rng)
    z = x[0:6] + rng.normal(size=6) * 0.1
    r = np.array([1e-4, 2e-4, 3e-4, 4e-3, 4e-3, 4e-3])
    xe, Pe, dx, ph = x.copy(), P.copy(), np.zeros(15), np.zeros(15)
    for i in range(6):
        update_axis(xe, Pe, dx, i, z[i], r[i], ph)
    inject(xe, Pe, dx)
    H = np.zeros((6, 15))
    H[:, 0:6] = np.eye(6)
    xr, Pr = _reference_update(x, P, H, z - x[0:6], np.diag(r))
    np.testing.assert_allclose(xe[0:6], xr[0:6], atol=1e-12)
    np.testing.assert_allclose(xe[10:16], xr[10:16], atol=1e-12)
    same_quat(xe[6:10], xr[6:10], 1e-12)
    np.testing.assert_allclose(Pe, Pr, atol=1e-12)
    assert not dx.any()


def test_heading_update_matches_numpy():
    rng = np.random.default_rng(7)
    x, P = _random_state(rng)
    R = rot(x[6:10])
    psi = math.atan2(R[1, 0], R[0, 0])
    z = psi + 0.05
    xe, Pe, dx = x.copy(), P.copy(), np.zeros(15)
    update_yaw(xe, Pe, dx, z, 1e-3, np.zeros(15), np.zeros(9))
    inject(xe, Pe, dx)
    J = -R @ skew([1.0, 0.0, 0.0])  # d(R e1)/d(dtheta)
    H = np.zeros((1, 15))
    H[0, 6:9] = (R[0, 0] * J[1] - R[1, 0] * J[0]) / (R[0, 0] ** 2 + R[1, 0] ** 2)
    xr, Pr = _reference_update(x, P, H, np.array([z - psi]), np.array([[1e-3]]))
    np.testing.assert_allclose(xe[[0, 1, 2, 3, 4, 5] + list(range(10, 16))],
                               xr[[0, 1, 2, 3, 4, 5] + list(range(10, 16))], atol=1e-12)
    same_quat(xe[6:10], xr[6:10], 1e-12)
    np.testing.assert_allclose(Pe, Pr, atol=1e-12)
    # and the heading moved towards the measurement
    R2 = rot(xe[6:10])
    assert abs(z - math.atan2(R2[1, 0], R2[0, 0])) < 0.05


def test_position_and_heading_of_one_tick_are_one_batch_update():
    """The filter's updates of one tick (three position axes, then the heading, on P's upper
    triangle) and one injection: the batch NumPy update with the four rows stacked."""
    rng = np.random.default_rng(8)
    x, P = _random_state(rng)
    R = rot(x[6:10])
    psi = math.atan2(R[1, 0], R[0, 0])
    z = np.concatenate([x[0:3] + rng.normal(size=3) * 0.05, [psi - 0.03]])
    r = np.array([1e-4, 2e-4, 3e-4, 1e-3])
    xe, Pe, dx, ph = x.copy(), P.copy(), np.zeros(15), np.zeros(15)
    for i in range(3):
        update_axis(xe, Pe, dx, i, z[i], r[i], ph)
    update_yaw(xe, Pe, dx, z[3], r[3], ph, np.zeros(9))
    inject(xe, Pe, dx)
    J = -R @ skew([1.0, 0.0, 0.0])
    H = np.zeros((4, 15))
    H[0:3, 0:3] = np.eye(3)
    H[3, 6:9] = (R[0, 0] * J[1] - R[1, 0] * J[0]) / (R[0, 0] ** 2 + R[1, 0] ** 2)
    y = np.concatenate([z[0:3] - x[0:3], [z[3] - psi]])
    xr, Pr = _reference_update(x, P, H, y, np.diag(r))
    np.testing.assert_allclose(xe[[0, 1, 2, 3, 4, 5] + list(range(10, 16))],
                               xr[[0, 1, 2, 3, 4, 5] + list(range(10, 16))], atol=1e-12)
    same_quat(xe[6:10], xr[6:10], 1e-12)
    np.testing.assert_allclose(Pe, Pr, atol=1e-12)
    assert np.array_equal(Pe, Pe.T)


# ----- closed runs on a true motion -----------------------------------------------------------
@njit
def _truth(n, T, g, x0, out):
    """A smooth 3-D motion integrated with the filter's own kinematics (noiseless IMU, no
    bias), so that the IMU the sensors derive from it is exact."""
    xi = np.zeros(16)
    xo = np.zeros(16)
    for c in range(10):
        xi[c] = x0[c]
    u = np.zeros(6)
    w = np.zeros(27)
    for k in range(n):
        t = k * T
        for c in range(10):
            out[k, c] = xi[c]
        out[k, 10] = 0.3 * np.sin(0.9 * t)
        out[k, 11] = 0.2 * np.cos(1.1 * t)
        out[k, 12] = 0.1 * np.sin(0.5 * t)
        tm = t + 0.5 * T  # the rate over [t, t + T]
        u[0], u[1], u[2] = 0.3 * np.sin(0.9 * tm), 0.2 * np.cos(1.1 * tm), 0.1 * np.sin(0.5 * tm)
        u[3], u[4], u[5] = 0.8 * np.sin(0.6 * t), 0.6 * np.cos(0.7 * t), g + 0.5 * np.sin(1.3 * t)
        propagate(xi, u, T, g, xo, w)
        for c in range(16):
            xi[c] = xo[c]


@njit
def _run(s, xs, every, est, cov, bias):
    xh = np.zeros(13)
    m = 0
    n_ring = s.ring_x.shape[0]
    for k in range(xs.shape[0]):
        sense(s, k, xs[k], xh)
        if k % every == 0:
            slot = (k // s.icfg[I_N_EST]) % n_ring
            for c in range(16):
                est[m, c] = s.ring_x[slot, c]
            for a in range(15):
                for b in range(15):
                    cov[m, a, b] = s.ring_P[slot, a, b]
            for c in range(6):
                bias[m, c] = s.state[S_BG + c]
            m += 1


def _flight(preset, seed, n, every=100, perturb=True, sensors=None, est=None, ticks=False):
    """``ticks``: read only at filter ticks, as the flight loop does (reads_only_at_ticks: the
    output predictor off and the IMU's white noise drawn per filter period)."""
    xs = np.zeros((n, 13))
    x0 = np.zeros(13)
    x0[2], x0[6] = 5.0, 1.0
    _truth(n, DT, G, x0, xs)
    cfg = C.parse(sensors or {"preset": preset}, est)
    s = build(cfg, DT, seed, xs[0], G)
    if ticks:
        assert reads_only_at_ticks(s, every, 0, 0)
    if perturb:  # an initial estimate drawn from the initial covariance
        rng = np.random.default_rng([seed, 99])
        e = rng.multivariate_normal(np.zeros(9), s.ring_P[0][:9, :9])
        s.ring_x[0, 0:6] += e[0:6]
        s.ring_x[0, 6:10] = quat_mul_exp(s.ring_x[0, 6:10], e[6:9])
    m = n // every + 1
    out, cov, bias = np.zeros((m, 16)), np.zeros((m, 15, 15)), np.zeros((m, 6))
    _run(s, xs, every, out, cov, bias)
    m = len(xs[::every])
    return xs[::every], out[:m], cov[:m], bias[:m]


def _errors(xs, est, bias):
    e = np.zeros((len(xs), 15))
    e[:, 0:6] = xs[:, 0:6] - est[:, 0:6]
    for i in range(len(xs)):
        qh, qt = est[i, 6:10], xs[i, 6:10]
        rh = Rotation.from_quat([qh[1], qh[2], qh[3], qh[0]])
        rt = Rotation.from_quat([qt[1], qt[2], qt[3], qt[0]])
        e[i, 6:9] = (rh.inv() * rt).as_rotvec()
    e[:, 9:15] = bias - est[:, 10:16]
    return e


@pytest.mark.parametrize("ticks", [False, True], ids=["per-sample", "period-draws"])
@pytest.mark.parametrize("preset, n_runs", [("mocap", 25), ("rtk", 15)])
def test_nees_within_chi_square_bounds(preset, n_runs, ticks):
    n = 20_000
    nees = []
    for seed in range(n_runs):
        xs, est, cov, bias = _flight(preset, seed, n, every=500, ticks=ticks)
        e = _errors(xs, est, bias)
        nees.append([e[i] @ np.linalg.solve(cov[i], e[i]) for i in range(len(e))])
    anees = np.mean(nees, axis=0)[1:]  # average over the runs, at each time after t = 0
    lo, hi = chi2.ppf([0.005, 0.995], 15 * n_runs) / n_runs
    inside = np.mean((anees > lo) & (anees < hi))
    print(f"{preset} ({'period draws' if ticks else 'per sample'}): ANEES mean "
          f"{anees.mean():.2f} (15 expected), bounds [{lo:.2f}, {hi:.2f}], "
          f"inside {inside:.0%}")
    assert inside >= 0.9
    assert lo < anees.mean() < hi


def _rmse(preset, seed=0, n=30_000, ticks=False):
    xs, est, _cov, bias = _flight(preset, seed, n, every=10, perturb=False, ticks=ticks)
    e = _errors(xs, est, bias)[len(xs) // 6:]  # after 5 s
    return (np.sqrt(np.mean(np.sum(e[:, 0:3] ** 2, 1))),
            np.degrees(np.sqrt(np.mean(np.sum(e[:, 6:9] ** 2, 1)))))


@pytest.mark.parametrize("preset, max_pos, max_att", [("mocap", 0.0005, 0.2),
                                                      ("rtk", 0.02, 1.0)])
def test_estimation_rmse_beside_the_sensor_sigmas(preset, max_pos, max_att):
    pos, att = _rmse(preset)
    sig = np.linalg.norm(C.PRESETS[preset][1].sigma_m)  # the sensor's 3-D position sigma
    print(f"{preset}: position RMSE {pos * 1000:.3f} mm (sensor 3-D sigma {sig * 1000:.2f} mm)"
          f", attitude RMSE {att:.3f} deg")
    assert pos < max_pos and att < max_att


def test_delayed_fusion_equals_fusing_at_the_measurement_time():
    base = {"preset": "mocap", "position": {"velocity_sigma_m_s": 0.01},
            "heading": {"rate_hz": 50.0}}
    est = {"rate_hz": 1000.0}  # the filter at the IMU rate: 7 ms is 7 of its periods
    delayed = dict(base, position=dict(base["position"], delay_s=0.007),
                   heading={"rate_hz": 50.0, "delay_s": 0.007})
    now = dict(base, position=dict(base["position"], delay_s=0.0),
               heading={"rate_hz": 50.0, "delay_s": 0.0})
    n = 3000
    _, ea, _, _ = _flight(None, 4, n, every=1, perturb=False, sensors=delayed, est=est)
    _, eb, _, _ = _flight(None, 4, n, every=1, perturb=False, sensors=now, est=est)
    k = np.arange(n)
    # steps where the delayed filter has been given all the undelayed filter has
    same = (k % 10 >= 7)
    assert not np.array_equal(ea, eb)
    np.testing.assert_allclose(ea[same], eb[same], rtol=0, atol=1e-10)
    assert np.abs(ea[~same] - eb[~same]).max() > 1e-8  # the others do differ


@njit
def _estimates(s, xs, out, force):
    xh = np.zeros(13)
    f = np.zeros(3)
    for k in range(xs.shape[0]):
        sense(s, k, xs[k], xh)
        specific_force(s, f)
        for c in range(13):
            out[k, c] = xh[c]
        for c in range(3):
            force[k, c] = f[c]


@pytest.mark.parametrize("kind", ["ekf", "complementary"])
def test_output_predictor_off_changes_nothing_read_at_ticks(kind):
    """reads_only_at_ticks: with reads every 10, 5, 20 steps and the filter every 5 the output
    predictor goes off, and the estimate at every filter tick, the rates and the specific
    force at every step are bit for bit those with it on; between ticks p, v, q are held.
    A read every 2 steps keeps it on. (On an IMU without white noise: with it, the output
    predictor off also draws the noise per filter period, other draws of the same
    distribution: test_period_draws_have_the_per_sample_distribution.)"""
    n = 2000
    xs = np.zeros((n, 13))
    x0 = np.zeros(13)
    x0[2], x0[6] = 5.0, 1.0
    _truth(n, DT, G, x0, xs)
    cfg = C.parse({"preset": "mocap", "imu": {"gyro_noise_density": 0.0,
                                              "accel_noise_density": 0.0}}, {"kind": kind})
    on, off = build(cfg, DT, 3, xs[0], G), build(cfg, DT, 3, xs[0], G)
    assert on.icfg[I_N_EST] == 5 and on.icfg[I_OUT] == 1
    assert not reads_only_at_ticks(on, 10, 2, 20) and on.icfg[I_OUT] == 1
    assert reads_only_at_ticks(off, 10, 5, 20) and off.icfg[I_OUT] == 0
    (ea, fa), (eb, fb) = [(np.zeros((n, 13)), np.zeros((n, 3))) for _ in range(2)]
    _estimates(on, xs, ea, fa)
    _estimates(off, xs, eb, fb)
    tick = np.arange(n) % 5 == 0
    assert np.array_equal(ea[tick], eb[tick])
    assert np.array_equal(ea[:, 10:13], eb[:, 10:13]) and np.array_equal(fa, fb)
    assert not np.array_equal(ea[~tick, 0:10], eb[~tick, 0:10])  # the predictor did move them
    held = np.flatnonzero(~tick)
    assert np.array_equal(eb[held, 0:10], eb[held - held % 5, 0:10])


@njit
def _at_ticks(s, n, x, out):
    xh = np.zeros(13)
    j = 0
    for k in range(n):
        sense(s, k, x, xh)
        if k > 0 and k % 5 == 0:
            for a in range(6):
                out[j, a] = s.est[E_U + a]  # the period's IMU average, the filter's input
            for a in range(3):
                out[j, 6 + a] = s.state[S_IMU + a]  # the tick's gyro sample: the laws' rates
                out[j, 9 + a] = s.est[E_F + a]  # the low-passed specific force
            j += 1


def test_period_draws_have_the_per_sample_distribution():
    """With the output predictor off, the white noise of a filter period's IMU samples is drawn
    once per period (the tick's own sample, the others' sum and their share in the
    specific-force low-pass, jointly Gaussian): what is read at the ticks has the per-sample
    model's distribution. 80,000 periods of a rotating vehicle (0.37 rad/s), no bias: the std
    of the filter's input is sigma / sqrt(5) (gyro and accel), the tick's gyro sample sigma,
    its correlation with the period's mean 1 / sqrt(5), and the std, the correlation with the
    period's mean and the lag-1 autocorrelation of the low-passed specific force are those of
    the per-sample draws (within 3 % / 0.02)."""
    cfg = C.parse({"preset": "mocap", "imu": {"gyro_bias_walk": 0.0, "accel_bias_walk": 0.0,
                                              "gyro_bias_initial": 0.0,
                                              "accel_bias_initial": 0.0},
                   "position": {"rate_hz": 1.0}, "heading": {"rate_hz": 1.0}}, None)
    x = np.zeros(13)
    x[2], x[6], x[10], x[11], x[12] = 5.0, 1.0, 0.3, -0.2, 0.1
    n = 400_000
    stats = []
    for period in (False, True):
        s = build(cfg, DT, 7, x, G)
        assert reads_only_at_ticks(s, 5, 0, 0)
        if not period:
            s.icfg[I_OUT] = 1  # the output predictor on: the noise drawn per sample
        out = np.zeros((n // 5, 12))
        _at_ticks(s, n + 1, x, out)
        d = out[200:] - out[200:].mean(0)
        c = np.corrcoef(d.T)
        stats.append((d.std(0), np.array([c[6 + a, a] for a in range(3)]),
                      np.array([c[9 + a, 3 + a] for a in range(3)]),
                      np.array([np.corrcoef(d[1:, 9 + a], d[:-1, 9 + a])[0, 1]
                                for a in range(3)])))
    sg, sa = s.cfg[C_GYR_SIG], s.cfg[C_ACC_SIG]
    for std, c_rate, _, _ in stats:
        np.testing.assert_allclose(std[0:3], sg / math.sqrt(5), rtol=0.03)
        np.testing.assert_allclose(std[3:6], sa / math.sqrt(5), rtol=0.03)
        np.testing.assert_allclose(std[6:9], sg, rtol=0.03)
        np.testing.assert_allclose(c_rate, 1 / math.sqrt(5), atol=0.02)
    (std0, _, cf0, lag0), (std1, _, cf1, lag1) = stats
    print(f"specific force: std {std0[9:12]} / {std1[9:12]}, corr with the mean {cf0} / {cf1}, "
          f"lag 1 {lag0} / {lag1} (per sample / period draws)")
    np.testing.assert_allclose(std1[9:12], std0[9:12], rtol=0.03)
    np.testing.assert_allclose(cf1, cf0, atol=0.02)
    np.testing.assert_allclose(lag1, lag0, atol=0.02)


def test_complementary_filter_tracks():
    xs, est, _, _ = _flight("mocap", 0, 20_000, every=10, perturb=False,
                            est={"kind": "complementary", "bandwidth_hz": 2.0})
    err = np.linalg.norm(xs[500:, 0:3] - est[500:, 0:3], axis=1)
    print(f"complementary mocap: position RMSE {np.sqrt(np.mean(err ** 2)) * 1000:.2f} mm")
    assert np.sqrt(np.mean(err ** 2)) < 0.01


def test_output_state_is_the_estimate_with_bias_corrected_rates():
    cfg = C.parse({"preset": "rtk"}, None)  # the filter at 200 Hz, the IMU at 1 kHz
    x0 = np.zeros(13)
    x0[2], x0[6] = 1.0, 1.0
    s = build(cfg, DT, 1, x0, G)
    assert s.icfg[I_N_EST] == 5
    xh = np.zeros(13)
    for k in range(53):
        sense(s, k, x0, xh)
        out = s.est[E_OUT:E_OUT + 16]
        np.testing.assert_array_equal(xh[0:10], out[0:10])
        if k:
            np.testing.assert_array_equal(xh[10:13], s.state[S_IMU:S_IMU + 3] - out[10:13])
        if k % 5 == 0:  # at a filter tick the output is the filter's state
            np.testing.assert_array_equal(out, s.ring_x[(k // 5) % s.ring_x.shape[0]])
    f = np.zeros(3)
    specific_force(s, f)  # at rest: +g along body z, through the 30 Hz low-pass
    np.testing.assert_allclose(f, [0.0, 0.0, G], atol=0.1)


def test_the_filter_rate_averages_the_imu_exactly():
    """A noiseless 1 kHz IMU averaged over 5 samples by the 200 Hz filter: the filter's
    propagation follows the truth over 2 s to 2.6e-7 at 1 kHz (the gyro model: the mean of
    the rates at the period's ends) and 1.6e-5 at 200 Hz (the averaging)."""
    sens = {"imu": {"gyro_noise_density": 0.0}, "position": {"rate_hz": 1.0},
            "heading": {"rate_hz": 0.0}}
    for rate, tol in ((1000.0, 1e-6), (200.0, 2e-5)):
        xs, est, _, _ = _flight(None, 0, 2000, every=5, perturb=False, sensors=sens,
                                est={"rate_hz": rate, "kind": "ekf"})
        e = _errors(xs, est, np.zeros((len(xs), 6)))
        print(f"filter at {rate:g} Hz on a noiseless 1 kHz IMU: max error {np.abs(e[:, 0:9]).max():.2e}")
        assert np.abs(e[:, 0:9]).max() < tol, rate


@pytest.mark.parametrize("ticks", [False, True], ids=["per-sample", "period-draws"])
@pytest.mark.parametrize("preset", ["mocap", "rtk"])
def test_estimation_rmse_at_the_kalman_bound(preset, ticks):
    # the filter's position error on the smooth motion (after 5 s; the RMS over seeds 0-3)
    # against the linear Kalman filter's at hover with the same Q, R, P0 and rates
    # (sensing.kalman_bound): measured 1.05 (mocap) and 1.06 (rtk) of it; the same filter
    # with its process noise 100 times the IMU's was 1.58 / 1.38 of it on seed 0, with 0.01
    # times 2.65 / 2.52: a filter that is not tuned to the sensors fails
    from quadmrac.sensing.kalman_bound import position_bound_m

    bound = position_bound_m(C.parse({"preset": preset}, None))
    assert bound == pytest.approx({"mocap": 2.728e-4, "rtk": 9.908e-3}[preset], rel=1e-3)
    pos = np.array([_rmse(preset, seed, ticks=ticks)[0] for seed in range(4)])
    rms = math.sqrt(np.mean(pos ** 2))
    print(f"{preset} ({'period draws' if ticks else 'per sample'}): {np.round(pos * 1000, 3)} "
          f"mm, RMS {rms / bound:.3f} of the bound")
    assert 0.9 * bound < rms < 1.2 * bound
