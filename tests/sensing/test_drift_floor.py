"""The drift floor (docs/sensors.md, "The drift floor"): the analytic expectation against the
compiled sensors' own seeded draws, and a seeded vio flight whose estimate and tracking error
carry the drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadmrac.sensing.config import parse
from quadmrac.sensing.drift_floor import drift_path, drift_rms_m, expected_floor_m

VIO = parse({"preset": "vio"}, None)  # 25 Hz, drift 5 mm/sqrt(s)


def test_the_closed_form_and_the_suite_windows():
    # 3 K^2 ((t0 + t1) / 2 + Tp / 2) within the discreteness of the 50 Hz log
    for t1 in (20.0, 30.0):
        approx = 0.005 * math.sqrt(3.0 * ((5.0 + t1) / 2.0 + 0.02))
        assert expected_floor_m(0.005, 25.0, 5.0, t1) == pytest.approx(approx, rel=2e-3)
    # the robust suite's settled windows: helical [5, 20] s, main [5, 30] s
    assert expected_floor_m(0.005, 25.0, 5.0, 20.0) == pytest.approx(0.03066, abs=5e-5)
    assert expected_floor_m(0.005, 25.0, 5.0, 30.0) == pytest.approx(0.03626, abs=5e-5)


def test_the_drift_is_the_sensors_random_walk():
    d, t = drift_path(VIO, 0.001, 3, 2.0)
    assert t[1] - t[0] == pytest.approx(0.04) and d.shape == (51, 3)
    steps = np.diff(d, axis=0).ravel()
    # 150 steps of K sqrt(Tp) = 1 mm: the sample std within 20 %
    assert np.std(steps) == pytest.approx(0.005 * math.sqrt(0.04), rel=0.2)
    assert np.all(d[0] != 0.0)  # the walk steps before the first sample is taken


def test_the_expected_floor_against_seeded_draws():
    # 150 seeds of the vio preset's drift, replayed through the compiled sensors: the root of
    # the mean over seeds of each flight's settled mean square is the expected floor (2 %
    # apart over 150 seeds at 5e-3 m/sqrt(s), 5 % allowed; without the factor 3 of the three
    # axes, or with t1 for the window's mean time, it would be 42 % / 26 % off)
    v = np.array([drift_rms_m(VIO, 0.001, s, 5.0, 20.0) for s in range(150)])
    e = expected_floor_m(0.005, 25.0, 5.0, 20.0)
    assert math.sqrt(np.mean(v ** 2)) == pytest.approx(e, rel=0.05)
    # one flight's RMS scatters: the median over seeds below the expectation
    assert 0.75 * e < np.median(v) < 0.98 * e


def test_a_vio_flight_carries_its_drift():
    # tuned indi on helical, vio and the EKF, on the seed of 0-19 with the largest drift (a
    # draw well above the 3.07 cm floor, so that the drift dominates): the estimate's error is
    # the drift plus 1.0 cm (the EKF's error without drift: docs/sensors.md), and the vehicle,
    # tracking the estimate, is off by minus the drift plus 1.5-1.7 cm
    from quadmrac import load_scenario, simulate
    from quadmrac.analysis.metrics import flight_metrics

    seed = max(range(20), key=lambda s: drift_rms_m(VIO, 0.001, s, 5.0, 20.0))
    sc = load_scenario("helical").with_(sensing=VIO, seed=seed)
    log = simulate(sc, "indi", duration=20.0, profile="tuned")
    d, ts = drift_path(VIO, sc.dt, seed, 20.0)
    k = log.t >= 5.0 - 1e-9
    dd = d[np.searchsorted(ts, log.t[k] + 1e-9, side="right") - 1]

    def rms(a):
        return math.sqrt(float(np.mean(np.sum(a ** 2, axis=1))))

    e = log.state_est[k, :3] - log.state[k, :3]
    track = log.state[k, :3] - log.pos_des[k]
    assert rms(dd) == pytest.approx(drift_rms_m(VIO, sc.dt, seed, 5.0, 20.0), rel=1e-12)
    assert rms(dd) > 1.3 * expected_floor_m(0.005, 25.0, 5.0, 20.0)
    # (seed 2 of the polar-method draws: drift 4.49 cm, e - d 1.11 cm, track + d 1.66 cm)
    assert rms(e - dd) < 0.015   # the estimate follows p + d, to the EKF's no-drift error
    assert rms(track + dd) < 0.02   # the vehicle sits at p_des - d, to the no-drift error
    settled = flight_metrics(log, sc.params.w_max)["rmse_position_settled_m"]
    assert settled >= 0.98 * rms(dd)  # no law beats the drift
