"""The tuned profile (issue 10): its design numbers, and that it tracks."""

from __future__ import annotations

import numpy as np
import pytest

from quadmrac import QuadrotorParams, load_scenario, simulate
from quadmrac.control import tuned
from quadmrac.control.stacks import STACKS_BY_PROFILE, UnknownControllerError, get_stack
from quadmrac.world.trajectories import helical

P = QuadrotorParams()


def test_tilt_limit_from_the_thrust_margin():
    # cos(tilt) = m g / (0.8 * 13.07 N) = 0.439 -> 63.9 deg, capped at 60 deg
    c = P.m * P.g / (0.8 * P.max_control[0])
    assert np.degrees(np.arccos(c)) == pytest.approx(63.96, abs=0.01)
    assert np.degrees(tuned.max_tilt_rad(P)) == pytest.approx(60.0)
    heavy = P.with_(m=1.0)  # cos = 9.81 / 10.46: 20.3 deg
    assert np.degrees(tuned.max_tilt_rad(heavy)) == pytest.approx(20.27, abs=0.01)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_gains_put_the_nominal_loop_on_the_reference_model(axis):
    """m s'' = u - Cd s' with u = k1 (r - s) - k2 s' has the reference model's poles."""
    k1, k2 = tuned.position_gain(P, axis)
    cd = (P.Cdx, P.Cdy, P.Cdz)[axis]
    closed = np.roots([P.m, k2 + cd, k1])
    wn, z = tuned.POSITION_MODEL.wn, tuned.POSITION_MODEL.zeta
    assert np.allclose(sorted(closed, key=np.imag), sorted(np.roots([1, 2 * z * wn, wn * wn]),
                                                            key=np.imag), atol=1e-12)
    # attitude, eq. 27: q'' = V / (2 J) - (Ca / J) q'
    k1, k2 = tuned.attitude_gain(P, axis)
    j, ca = (P.Jxx, P.Jyy, P.Jzz)[axis], (P.Cap, P.Caq, P.Car)[axis]
    closed = np.roots([1.0, k2 / (2 * j) + ca / j, k1 / (2 * j)])
    wn, z = tuned.ATTITUDE_MODEL.wn, tuned.ATTITUDE_MODEL.zeta
    assert np.allclose(np.sort_complex(closed), np.sort_complex(np.roots([1, 2 * z * wn, wn * wn])),
                       atol=1e-9)
    assert tuned.ATTITUDE_MODEL.wn / tuned.POSITION_MODEL.wn > 5  # bandwidth separation


def test_shaped_command_makes_the_path_the_reference_output():
    """x_m'' + 2 zeta wn x_m' + wn^2 x_m = wn^2 r holds for x_m = p_d when r is shaped; the
    exact ZOH model at 100 Hz (command half a tick ahead) then follows the helix to 0.1 mm, where the raw
    path (the paper's input) leaves the eq. 38-type model about a metre behind."""
    m = tuned.POSITION_MODEL
    h = 0.01
    t = np.arange(0, 20, h)
    s = helical().sample(t)
    ad, bd = m.discretize(h)
    c_v, c_a, c_j = tuned.shaping(h)
    for shaped, bound in ((True, 1e-4), (False, 0.05)):
        r = s.pos[:, 0] + ((c_v * s.vel[:, 0] + c_a * s.acc[:, 0] + c_j * s.jerk[:, 0]) if shaped else 0)
        xm = np.array([s.pos[0, 0], s.vel[0, 0]])
        err = []
        for k in range(t.size):
            err.append(xm[0] - s.pos[k, 0])
            xm = ad @ xm + bd * r[k]
        e = np.max(np.abs(err[100:]))
        assert (e < bound) if shaped else (e > bound)


def test_attitude_lag_lead_cancels_a_first_order_force_lag():
    """Issue 18: per translational axis m s'' + Cd s' = L(s) u with L = 1 / (1 + tau s) (the
    attitude loop's lag), u = k1 (r - s) - k2 s' and r shaped with the lead c_j = tau c_a.
    The error's transfer from the path, E/P = 1 - L k1 (1 + c_v s + c_a s^2 + c_j s^3) /
    (m s^2 + Cd s + L (k1 + k2 s)), is Cd tau s^2 / (1 + tau s) / (...): zero without drag;
    without the lead (m s + Cd) tau s^2 / (1 + tau s) / (...)."""
    assert tuned.ATTITUDE_LAG_S == pytest.approx(2 * 0.9 / 40.0)
    tau = tuned.ATTITUDE_LAG_S
    k1, k2 = tuned.position_gain(P, 0)
    w = 1j * np.array([0.5, 1.0, 2.0])  # the helix turns at 1 rad/s
    lag = 1.0 / (1.0 + tau * w)

    def error(lead, cd):
        c_v, c_a, c_j = tuned.shaping(0.0, tau if lead else 0.0)
        kk2 = k2 + P.Cdx - cd  # the gains matched to drag cd
        return np.abs(1 - lag * k1 * (1 + c_v * w + c_a * w ** 2 + c_j * w ** 3)
                      / (P.m * w ** 2 + cd * w + lag * (k1 + kk2 * w)))

    assert np.max(error(True, 0.0)) < 1e-12
    cd = P.Cdx
    d = np.abs((P.m * w ** 2 + cd * w + lag * (k1 + k2 * w)) * (1.0 + tau * w))
    np.testing.assert_allclose(error(True, cd), np.abs(cd * tau * w ** 2) / d, rtol=1e-9)
    np.testing.assert_allclose(error(False, cd), np.abs((P.m * w + cd) * tau * w ** 2) / d,
                               rtol=1e-9)
    # at the helix' 1 rad/s: 1.3 mm per metre of path without the lead, 0.5 mm with it
    assert error(False, cd)[1] == pytest.approx(1.34e-3, rel=0.01)
    assert error(True, cd)[1] == pytest.approx(0.53e-3, rel=0.01)
    # the cfg holds the lead; the pre-issue-18 teacher of the tuned networks does not
    from quadmrac.control import mrac
    from quadmrac.control.levels import C_SHAPE

    from quadmrac.control import prefilter
    from quadmrac.control.levels import C_PF

    h = 0.01
    c_a = 1.0 / tuned.POSITION_MODEL.wn ** 2
    cfg = tuned.level_cfg(P, h, "position")
    # the lead is the prefilter's (a_d + tau j_d in its sample: r gains tau c_a j_d), on x and
    # y only (z's force is the collective's: no attitude loop in its way)
    assert cfg[C_SHAPE + 2] == pytest.approx(0.5 * h * c_a)
    lead = cfg[C_PF + prefilter.LEAD:C_PF + prefilter.LEAD + 3]
    assert lead.tolist() == [tau, tau, 0.0] and prefilter.on(cfg)
    pre = mrac.POSITION_TUNED_PRE.build(P, h, np.r_[np.zeros(6), 1.0, np.zeros(6)])
    assert pre.cfg[C_SHAPE + 2] == pytest.approx(0.5 * h * c_a)
    assert not prefilter.on(pre.cfg)  # no prefilter, so no lead


def test_the_entry_asks_for_a_fraction_of_the_vehicles_horizontal_acceleration():
    # Table 1 at the 60 deg cap: g tan 60 = 17.0 m/s^2, the entry 0.3 of it = 2.55 a_max
    assert tuned.lateral_acceleration(P) == pytest.approx(P.g * np.sqrt(3.0))
    assert tuned.prefilter_entry(P) == pytest.approx(
        tuned.PREFILTER_ENTRY_FRACTION * P.g * np.sqrt(3.0) / tuned.PREFILTER_A_MAX)
    # below the cap the tilt limit is where the budget holds the weight: sqrt((F/m)^2 - g^2)
    heavy = P.with_(m=1.0)
    f = tuned.thrust_budget(heavy) / heavy.m
    assert tuned.lateral_acceleration(heavy) == pytest.approx(np.sqrt(f * f - P.g ** 2))
    assert tuned.prefilter_entry(heavy) == 1.0  # 0.3 x 3.6 m/s^2 < a_max: the jumps' limits


def _horizontal_errors(log, t0=10.0):
    """Along-track (e . v_hat; > 0: ahead of the path) and all horizontal errors [m] of a
    helix flight for t >= t0."""
    s = log.t >= t0
    e = (log.state[:, :2] - log.pos_des[:, :2])[s]
    v = np.gradient(log.pos_des[:, :2], log.t, axis=0)[s]
    along = np.sum(e * v, axis=1) / np.linalg.norm(v, axis=1)
    return along, np.sqrt(np.mean(np.sum(e * e, axis=1)))


def test_the_lead_removes_the_attitude_lags_push_in_the_compiled_loop(monkeypatch):
    """Closed loop (issue 18 review): the nominal helix (1 rad/s, r = 1 m), tuned profile. A
    force that arrives tau late is m a(t - tau) ~ m a - m tau j: on a circle -m tau j =
    m tau w^2 v, a push along the velocity, which the 6 rad/s loop turns into the vehicle
    running ahead of the path by tau w^2 |v| / wn^2 = tau R w^3 / wn^2 = 1.25 mm. lqr (no
    adaptation to blur it): the lead takes that along-track offset off to 15 % and more than
    half of the horizontal error. mrac: the lead takes a third of its horizontal error off."""
    sc = load_scenario("helical")
    tau, wn = tuned.ATTITUDE_LAG_S, tuned.POSITION_MODEL.wn
    out = {}
    for name in ("lqr", "mrac"):
        for lead in (True, False):
            monkeypatch.setattr(tuned, "ATTITUDE_LAG_S", tau if lead else 0.0)
            out[name, lead] = _horizontal_errors(simulate(sc, name, profile="tuned"))
    push = tau / wn ** 2  # R w^3 = 1 m/s^3
    shift = np.mean(out["lqr", False][0]) - np.mean(out["lqr", True][0])
    print({k: (1e3 * np.mean(v[0]), 1e3 * v[1]) for k, v in out.items()})
    assert shift == pytest.approx(push, rel=0.15)
    assert out["lqr", True][1] < 0.5 * out["lqr", False][1]
    assert out["mrac", True][1] < 0.85 * out["mrac", False][1]


@pytest.mark.parametrize("name", ["lqr", "mrac"])
def test_tuned_stacks_track_the_helix_at_centimetre_level(name):
    log = simulate(load_scenario("helical"), name, profile="tuned")
    assert not log.diverged and log.profile == "tuned"
    s = log.t >= 5.0
    rmse = np.sqrt(np.mean(np.sum((log.state[s, :3] - log.pos_des[s]) ** 2, axis=1)))
    assert rmse < 0.02  # measured: lqr 0.14 cm, mrac 0.57 cm
    paper = simulate(load_scenario("helical"), name, profile="paper")
    assert np.sqrt(np.mean(np.sum((paper.state[s, :3] - paper.pos_des[s]) ** 2, axis=1))) > 0.5


def test_tuned_mrac_adapts_to_the_slow_disturbance():
    """sin(0.03 t) N on each axis: the tuned PD+feedforward (no integral action) is left
    about 7 cm off; the tuned MRAC's theta_1 takes the force up (1.3 cm measured)."""
    sc = load_scenario("main-unmatched-slow").with_(duration=60.0)
    out = {}
    for name in ("lqr", "mrac"):
        log = simulate(sc, name, profile="tuned")
        s = log.t >= 5.0
        out[name] = np.sqrt(np.mean(np.sum((log.state[s, :3] - log.pos_des[s]) ** 2, axis=1)))
    assert out["mrac"] < 0.5 * out["lqr"]


def test_profiles_are_checked():
    assert get_stack("mrac", "tuned") is STACKS_BY_PROFILE["tuned"]["mrac"]
    with pytest.raises(UnknownControllerError, match="has no 'paper' profile yet"):
        get_stack("nnmrac-zero", "paper")
    with pytest.raises(UnknownControllerError, match="unknown profile 'fast'"):
        get_stack("mrac", "fast")
