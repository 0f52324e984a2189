"""The ``indi`` law (quadmrac.control.indi): INDI on differential-flatness feedforward
(docs/indi.md).

- the measurement filter: 2nd-order Butterworth, DC gain 1, |H| = 1/sqrt(2) at 30 Hz (the
  bilinear transform with the cut-off prewarped), equal to scipy's design, and the compiled
  filter step on a sine;
- one tick by hand: from rest at hover, a velocity and a body-rate change over one tick give
  the increments b0 dv/Ts and b0 dw/Ts (the filter's first-step response) in the thrust and the
  moment;
- synchronisation: with no force but thrust (drag, ground effect off) the law sees no
  external force along a helix; with drag on it sees the drag;
- a constant unknown force at hover: estimated and rejected with no steady position error;
- the registered stack flies every shipped scenario in the tuned profile.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadmrac import flight_metrics, load_scenario, simulate
from quadmrac.control import indi
from quadmrac.control import law as L
from quadmrac.model.plant import controls_from_rotor_speeds, hover_state
from quadmrac.world.disturbances import Bias, Disturbance
from quadmrac.world.trajectories import hover

TS = indi.PERIOD
HOVER = (0.0, 0.0, 5.0)


def _response(c, f_hz, ts):
    z = np.exp(-1j * 2 * np.pi * f_hz * ts)
    return (c[0] + c[1] * z + c[2] * z * z) / (1.0 + c[3] * z + c[4] * z * z)


def test_filter_dc_gain_and_cut_off():
    c = indi.butterworth2(30.0, TS)
    assert (c[0] + c[1] + c[2]) / (1.0 + c[3] + c[4]) == pytest.approx(1.0, abs=1e-14)
    assert abs(_response(c, 30.0, TS)) == pytest.approx(1.0 / np.sqrt(2.0), abs=1e-12)
    assert abs(_response(c, 3.0, TS)) == pytest.approx(1.0, abs=1e-3)  # flat in the pass band
    assert abs(_response(c, 300.0, TS)) < 0.02  # -40 dB / decade above


def test_filter_equals_scipys_butterworth():
    from scipy.signal import butter

    b, a = butter(2, 30.0, fs=1.0 / TS)
    c = indi.butterworth2(30.0, TS)
    assert np.allclose(c[:3], b, rtol=0, atol=1e-14) and np.allclose(c[3:], a[1:], atol=1e-14)


def test_compiled_filter_on_a_sine_at_the_cut_off():
    c = indi.butterworth2(30.0, TS)
    s = np.zeros(2)
    t = np.arange(2000) * TS
    x = np.sin(2 * np.pi * 30.0 * t)
    y = np.array([indi.filter_step(c, s, 0, v) for v in x])
    tail = slice(1000, None)  # transients gone
    amp = np.hypot(*np.linalg.lstsq(np.c_[np.sin(2 * np.pi * 30 * t[tail]),
                                          np.cos(2 * np.pi * 30 * t[tail])], y[tail],
                                    rcond=None)[0])
    assert amp == pytest.approx(1.0 / np.sqrt(2.0), abs=1e-6)
    # at rest at x, the output stays x
    s = indi.filter_rest(c, 2.5)
    assert [indi.filter_step(c, s, 0, 2.5) for _ in range(5)] == pytest.approx([2.5] * 5,
                                                                              abs=1e-14)
    with pytest.raises(ValueError, match="indi cutoff_hz must be in"):
        indi.butterworth2(600.0, TS)


def _ref_at(p):
    r = np.zeros(L.REF_WIDTH)
    r[L.REF_P:L.REF_P + 3] = p
    return r


def test_one_tick_by_hand():
    """From rest at hover (filters at rest: specific force g e3, rotor speeds at hover), a tick
    whose velocity grew by dv and body rate by dw (attitude unchanged): the filtered
    measurements move by b0 dv / Ts and b0 dw / Ts (the filter's first output step), so

        T_c  = m (g - b0 dv_z / Ts - Kv_z dv_z)             (tau_c vertical, R = R_d = I)
        mu_x = Jxx (-K_w,x dw_x - b0 dw_x / Ts)              (e_R = 0, mu(w_f) = 0)

    and the rotor speeds make [T_c, mu_x, 0, 0] through eq. 18."""
    from quadmrac import QuadrotorParams

    p = QuadrotorParams()
    x0 = hover_state(HOVER)
    law = indi.INDI.build(p, TS, x0)
    dv, dw = -0.002, 0.003
    x1 = x0.copy()
    x1[5] += dv
    x1[10] += dw
    out = np.zeros(L.CMD_WIDTH)
    indi.tick(law, x1, _ref_at(HOVER), out)
    g_ = indi.IndiGains()
    b0 = indi.butterworth2(30.0, TS)[0]
    t_c = p.m * (p.g - b0 * dv / TS - g_.kv[2] * dv)
    mu_x = p.Jxx * (-g_.kw[0] * dw - b0 * dw / TS)
    u = np.zeros(4)
    controls_from_rotor_speeds(out[:4].copy(), p.to_array(), u)
    assert u == pytest.approx([t_c, mu_x, 0.0, 0.0], abs=1e-12)
    names = indi.LOG_NAMES
    row = np.zeros(len(names))
    indi.log_into(law, row)
    assert row[names.index("dist_fz")] == pytest.approx(p.m * b0 * dv / TS, abs=1e-12)
    assert row[names.index("dist_mx")] == pytest.approx(p.Jxx * b0 * dw / TS, abs=1e-12)
    assert row[names.index("thrust")] == pytest.approx(t_c, abs=1e-12)
    # the next tick's rotor feedback is what was commanded
    assert law.state[indi.S_RP:indi.S_RP + 4] == pytest.approx(out[:4], abs=0)


def _no_external_force(sc):
    return sc.with_(params=sc.params.with_(drag=False, ground_effect=False))


def test_synchronised_filters_see_the_force_that_is_there():
    """Helix with drag and ground effect off: the only force is the thrust, so the filtered
    specific force equals the filtered thrust (the same filter on both) and the law's
    external-force estimate stays at 0 (measured max 5e-6 N after 0.5 s). With drag on it is
    the drag -Cd v, lagged by the filter (measured within 0.005 N)."""
    sc = load_scenario("helical")
    names = list(indi.LOG_NAMES)
    cols = [names.index(f"dist_f{a}") for a in "xyz"]
    log = simulate(_no_external_force(sc), "indi", duration=6.0, profile="tuned")
    s = log.t >= 0.5
    assert np.max(np.abs(log.adaptive[s][:, cols])) < 1e-4  # [N]
    log = simulate(sc, "indi", duration=6.0, profile="tuned")
    drag = -np.array([sc.params.Cdx, sc.params.Cdy, sc.params.Cdz]) * log.state[:, 3:6]
    assert np.max(np.abs(log.adaptive[s][:, cols] - drag[s])) < 0.01  # [N]
    assert np.max(np.abs(drag[s])) > 0.15  # it is there: Cd v up to 0.2 N per axis


def test_constant_force_at_hover_is_rejected():
    """In steady state a_f = 0 and tau_f = tau_c, so a_c = Kp e_p = 0: no position error,
    whatever the force (the increment integrates it)."""
    f = np.array([0.3, -0.2, 0.5])
    sc = load_scenario("helical").with_(
        trajectory=hover(HOVER), initial_state=tuple(hover_state(HOVER)),
        disturbance=Disturbance([Bias(f[0], "force", ("x",)), Bias(f[1], "force", ("y",)),
                                 Bias(f[2], "force", ("z",))]))
    log = simulate(sc, "indi", duration=4.0, profile="tuned")
    assert not log.diverged
    end = log.t >= 3.5
    names = list(log.adaptive_names)
    d = log.adaptive[end][:, [names.index(f"dist_f{a}") for a in "xyz"]]
    assert np.max(np.abs(d - f)) < 1e-4  # [N]
    assert np.max(np.abs(log.state[end, :3] - HOVER)) < 1e-5  # [m]


def test_gains_are_validated():
    with pytest.raises(ValueError, match="indi kp must be 3 finite numbers >= 0"):
        indi.IndiGains(kp=(1.0, 2.0))
    with pytest.raises(ValueError, match="indi cutoff_hz must be a finite number > 0"):
        indi.IndiGains(cutoff_hz=-1.0)


# (scenario, settled RMSE bound [m]); measured (docs/indi.md) in the comments
FLIGHTS = [("helical", 0.004),  # 0.258 cm
           ("main", 0.003),  # 0.133 cm
           ("main-unmatched-fast", 0.035),  # 2.712 cm (the attitude lags; docs/indi.md)
           ("main-unmatched-slow", 0.005),  # 0.140 cm
           ("main-matched", 0.05)]  # 3.576 cm


@pytest.mark.parametrize("name,bound", FLIGHTS, ids=[f[0] for f in FLIGHTS])
def test_indi_flies_the_scenarios(name, bound):
    log = simulate(load_scenario(name), "indi", profile="tuned")
    assert not log.diverged, log.diverged_reason
    assert flight_metrics(log)["rmse_position_settled_m"] < bound


def test_batch_equals_single_flights():
    from quadmrac import simulate_batch

    sc = load_scenario("main-unmatched-fast")
    scs = [sc, sc.with_(params=sc.params.with_(m=0.55))]
    logs = simulate_batch(scs, "indi", duration=3.0, profile="tuned")
    for s, b in zip(scs, logs):
        one = simulate(s, "indi", duration=3.0, profile="tuned")
        assert np.array_equal(one.state, b.state) and np.array_equal(one.adaptive, b.adaptive)
