"""The sensing step in the flight loop (issue 18): the laws get the estimate, the log keeps
truth, estimate and measurement apart; ideal sensors with the truth estimator change nothing."""

from __future__ import annotations


import numpy as np
import pytest

from quadmrac import load_scenario, simulate, simulate_batch
from quadmrac.model.plant import hover_state
from quadmrac.sensing.config import parse
from quadmrac.world.trajectories import hover
from tests.world.test_environment import SEEN  # a law that logs the state it is handed

Z0 = 5.0


def _hover(sensing=None, rate=100.0):
    sc = load_scenario("helical")
    return sc.with_(trajectory=hover((0.0, 0.0, Z0)), initial_state=tuple(hover_state((0, 0, Z0))),
                    position_rate_hz=rate, attitude_rate_hz=min(2 * rate, 1000.0),
                    log_rate_hz=rate / 2,
                    sensing=sensing)


def test_laws_get_the_estimate_and_the_log_keeps_truth_apart():
    sc = _hover(parse({"preset": "mocap"}, None), rate=1000.0).with_(log_rate_hz=1000.0)
    a = simulate(sc, SEEN, duration=2.0)
    seen = a.adaptive[:, :13]
    assert np.array_equal(seen, a.state_est)  # what the law was handed = the logged estimate
    assert not np.array_equal(a.state_est, a.state)
    err = np.linalg.norm(a.state_est[:, :3] - a.state[:, :3], axis=1)
    assert err[500:].max() < 3e-3  # the EKF on mocap: mm
    meas = a.measurement
    assert np.isnan(meas[:5, 0]).all() and np.isfinite(meas[5:, 0]).all()  # 5 ms delay
    assert np.isnan(meas[:, 3]).all()  # mocap gives no velocity
    assert "x_est" in a.columns() and "yaw_meas" in a.columns()
    assert a.table().shape[1] == len(a.columns())
    b = simulate(sc, SEEN, duration=2.0)
    assert np.array_equal(a.state_est, b.state_est)  # seeded
    other = simulate(sc.with_(seed=2**62 + 1), SEEN, duration=2.0)
    assert not np.array_equal(a.state_est, other.state_est)
    batch = simulate_batch([sc, sc.with_(seed=2**62 + 1)], SEEN, duration=2.0)
    assert np.array_equal(batch[0].state_est, a.state_est)
    assert np.array_equal(batch[1].state_est, other.state_est)


def test_ideal_sensors_with_the_truth_estimator_change_nothing():
    plain = _hover()
    ideal = _hover(parse({"preset": "ideal"}, None))
    assert ideal.sensing.estimator == "truth"
    for stack in ("lqr", "mrac"):
        a = simulate(plain, stack, duration=3.0, profile="tuned")
        b = simulate(ideal, stack, duration=3.0, profile="tuned")
        assert np.array_equal(a.state, b.state)
        assert a.state_est is None and np.array_equal(b.state_est, b.state)


def test_a_tuned_stack_flies_on_the_ekf():
    sc = _hover(parse({"preset": "mocap"}, None))
    log = simulate(sc, "indi", duration=5.0, profile="tuned")
    assert not log.diverged
    e = np.linalg.norm(log.state[log.t > 2, :3] - [0, 0, Z0], axis=1)
    print(f"indi tuned, mocap + EKF hover: RMS {np.sqrt(np.mean(e ** 2)) * 100:.2f} cm")
    assert np.sqrt(np.mean(e ** 2)) < 0.05


def test_a_batch_needs_the_same_sensor_timing():
    import pytest

    a = _hover(parse({"preset": "mocap"}, None))
    b = _hover(parse({"preset": "rtk"}, None))
    with pytest.raises(ValueError, match="other sensors"):
        simulate_batch([a, b], SEEN, duration=0.1)


def test_delay_buffers_are_checked_against_the_budget():
    from quadmrac.budget import BudgetError
    from quadmrac.sim import prepare

    sc = _hover(parse({"preset": "mocap", "position": {"delay_s": 1e6}}, None))
    assert prepare.sensing_bytes(sc) > 8 * 1e6 / 0.005 * 16  # one ring row per filter period
    with pytest.raises(BudgetError, match="sensors"):
        prepare.prepare(sc, "lqr", 1.0, None, "tuned")
    # (the gym flies these sensors too since issue 18: tests/gym/test_gym_sensors.py)


def test_campaign_varies_the_preset_by_name():
    from quadmrac.campaign import spec

    assert "sensors.preset" in spec.CATEGORICAL and "sensors.preset" in spec.SHAPE_KEYS
    sc = spec.VARIABLES["sensors.preset"][1](load_scenario("helical"), "rtk")
    assert (sc.sensing.preset, sc.sensing.estimator, sc.sensing.position.rate_hz) == (
        "rtk", "ekf", 10.0)
    with pytest.raises(ValueError, match="sensors.preset"):
        spec.VARIABLES["sensors.preset"][1](sc, "lidar")


def test_sensing_compiled_without_the_runtime_neither_leaks_nor_frees_the_flights_arrays():
    # sensing/ is compiled without Numba's runtime (sensors.compiled): no reference counting
    # there, which is safe only while none of its compiled functions returns an array (its
    # NRT caller would release a reference it was never given: a double free) and the
    # flights' arrays are freed exactly once (the runtime's own counts balance)
    import gc

    from numba.core.runtime import _nrt_python, rtsys

    _nrt_python.memsys_enable_stats()  # (what NUMBA_NRT_STATS=1 switches on at start)
    for kind in ("ekf", "complementary", "truth"):
        sc = _hover(parse({"preset": "rtk"}, {"kind": kind}), rate=1000.0)
        simulate(sc, "lqr", duration=0.2, profile="tuned")  # compiled or loaded: not counted
        gc.collect()
        a = rtsys.get_allocation_stats()
        for seed in range(2):
            simulate(sc.with_(seed=seed), "lqr", duration=0.5, profile="tuned")
        gc.collect()
        b = rtsys.get_allocation_stats()
        assert b.mi_alloc - a.mi_alloc > 0
        assert b.mi_alloc - a.mi_alloc == b.mi_free - a.mi_free, kind
        assert b.alloc - a.alloc == b.free - a.free, kind
    # and that none of its compiled functions hands an array back: tests/test_runtime_free.py
