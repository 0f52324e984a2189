"""Linear models (quadmrac.linear, docs/linear.md): the plant's Jacobian against the analytic
hover and general-point linearisations, the paper's LQR gains through control.levels, the loop
margins against closed forms, the cascade poles of issue 10, `quadmrac info --margins`."""

import contextlib
import io
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ct = pytest.importorskip("control")

from quadmrac import QuadrotorParams, linearize  # noqa: E402
from quadmrac import linear  # noqa: E402
from quadmrac.control import levels, tuned  # noqa: E402
from quadmrac.model.plant import hover_state  # noqa: E402

P = QuadrotorParams()
ROOT = Path(__file__).resolve().parents[1]


def skew(a):
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def hover_ab(p, yaw=0.0):
    """The analytic hover linearisation, inputs U: double integrators with drag."""
    c, s = math.cos(yaw / 2), math.sin(yaw / 2)
    a, b = np.zeros((12, 12)), np.zeros((12, 4))
    a[0:3, 3:6] = np.eye(3)
    a[3:6, 3:6] = -np.diag([p.Cdx, p.Cdy, p.Cdz]) / p.m
    a[3:5, 6:8] = 2 * p.g * np.array([[s, c], [-c, s]])  # tilt: d(thrust direction)/d(q1, q2)
    a[6:9, 9:12] = 0.5 * np.array([[c, -s, 0], [s, c, 0], [0, 0, c]])  # q_vec' = (q0 w + q_v x w) / 2
    a[9:12, 9:12] = -np.diag([p.Cap / p.Jxx, p.Caq / p.Jyy, p.Car / p.Jzz])
    b[5, 0] = 1 / p.m
    b[9:12, 1:4] = np.diag([1 / p.Jxx, 1 / p.Jyy, 1 / p.Jzz])
    return a, b


def thrust_axis(qv):
    """Third column of R(q), q0 = sqrt(1 - |q_vec|^2)."""
    q1, q2, q3 = qv
    q0 = math.sqrt(1 - qv @ qv)
    return np.array([2 * (q1 * q3 + q0 * q2), 2 * (q2 * q3 - q0 * q1), q0 ** 2 - q1 ** 2 - q2 ** 2 + q3 ** 2])


def mixer(p, w):
    """dU/dW = 2 M diag(W) (eq. 18's forward map U = M W^2)."""
    m = np.array([[p.b] * 4, [p.b * p.l, -p.b * p.l, -p.b * p.l, p.b * p.l],
                  [p.b * p.l, p.b * p.l, -p.b * p.l, -p.b * p.l], [-p.d, p.d, -p.d, p.d]])
    return 2 * m * np.asarray(w)


# ----- the plant ------------------------------------------------------------------------------
def test_hover_matches_analytic_linearisation():
    sys_ = linearize(P)
    a, b = hover_ab(P)
    np.testing.assert_allclose(sys_.A, a, rtol=0, atol=1e-6)
    np.testing.assert_allclose(sys_.B, b, rtol=0, atol=1e-6)
    assert sys_.A[3, 7] == pytest.approx(2 * 9.81, abs=1e-6)
    assert sys_.A[4, 6] == pytest.approx(-2 * 9.81, abs=1e-6)
    assert sys_.A[9, 9] == pytest.approx(-0.25 / 4.856e-3, abs=1e-6)  # -Ca / J = -51.48
    assert sys_.nstates == 12 and sys_.ninputs == 4 and sys_.noutputs == 12
    assert list(sys_.state_labels) == list(linear.STATE_NAMES)
    assert list(sys_.input_labels) == ["U1", "U2", "U3", "U4"]
    x, u, xdot = linear.operating_point(P)
    assert x[2] == linear.HOVER_ALTITUDE and u[0] == pytest.approx(P.m * P.g)
    np.testing.assert_allclose(xdot, 0, atol=1e-12)  # hover is an equilibrium


def test_hover_rotor_speed_inputs_and_yawed_hover():
    w_h = P.hover_rotor_speed
    sys_w = linearize(P, inputs="rotor_speeds")
    a, b = hover_ab(P)
    np.testing.assert_allclose(sys_w.A, a, atol=1e-6)
    np.testing.assert_allclose(sys_w.B, b @ mixer(P, [w_h] * 4), atol=1e-6)
    assert sys_w.B[5, 0] == pytest.approx(2 * P.b * w_h / P.m, rel=1e-6)  # 7.90e-3 m/s^2 per rad/s
    a_y, b_y = hover_ab(P, yaw=0.7)
    sys_y = linearize(P, at=hover_state((1.0, -2.0, 5.0), yaw=0.7))
    np.testing.assert_allclose(sys_y.A, a_y, atol=1e-6)
    np.testing.assert_allclose(sys_y.B, b_y, atol=1e-6)


def test_hover_in_ground_effect():
    z = 0.5  # inside 0.125 .. 1.5 m
    f = 1 / (1 - P.gamma * (P.R / (4 * z)) ** 2)
    sys_ = linearize(P, at=hover_state((0, 0, z)))
    x, u, xdot = linear.operating_point(P, hover_state((0, 0, z)))
    assert u[0] == pytest.approx(P.m * P.g / f, rel=1e-12)
    np.testing.assert_allclose(xdot, 0, atol=1e-12)
    # d(vz')/dz = U1 f'(z) / m with f' = -f^2 gamma R^2 / (8 z^3); thrust gain f / m
    assert sys_.A[5, 2] == pytest.approx(-P.g * f * P.gamma * P.R ** 2 / (8 * z ** 3), abs=1e-6)
    assert sys_.B[5, 0] == pytest.approx(f / P.m, abs=1e-6)
    assert sys_.B[9, 1] == pytest.approx(f / P.Jxx, abs=1e-6)


def test_general_point_rigid_body_matches_analytic_jacobian():
    """At a tilted, rotating state with unequal rotors: the kinematics, drag, Euler and
    gyroscopic blocks of the Jacobian against their closed forms."""
    p = P.with_(model="rigid_body")
    q = np.array([0.9, 0.2, -0.3, 0.25])
    q /= np.linalg.norm(q)
    w = np.array([0.4, -0.3, 0.6])
    x = np.r_[1.0, 2.0, 3.0, 0.5, -0.4, 0.2, q, w]
    wr = np.array([600.0, 640.0, 620.0, 610.0])
    sys_ = linearize(p, model="rigid_body", at=x, u=wr, inputs="rotor_speeds")
    q0, qv = q[0], q[1:]
    jm = np.diag([p.Jxx, p.Jyy, p.Jzz])
    h = np.array([0, 0, p.Jp * (wr[0] - wr[1] + wr[2] - wr[3])])
    a_ww = np.linalg.inv(jm) @ (-skew(w) @ jm + skew(jm @ w + h) - np.diag([p.Cap, p.Caq, p.Car]))
    a_qq = 0.5 * (-np.outer(w, qv) / q0 - skew(w))
    a_qw = 0.5 * (q0 * np.eye(3) + skew(qv))
    a = sys_.A
    np.testing.assert_allclose(a[9:12, 9:12], a_ww, atol=1e-6)
    np.testing.assert_allclose(a[6:9, 6:9], a_qq, atol=1e-6)
    np.testing.assert_allclose(a[6:9, 9:12], a_qw, atol=1e-6)
    np.testing.assert_allclose(a[3:6, 3:6], -np.eye(3) * 0.2 / p.m, atol=1e-6)
    np.testing.assert_allclose(a[0:3, 3:6], np.eye(3), atol=1e-9)
    # the tilt block: thrust T times d(third column of R)/dq_vec, q0 = sqrt(1 - |q_vec|^2)
    t = p.b * np.sum(wr ** 2)
    d = np.column_stack([(thrust_axis(qv + 1e-7 * e) - thrust_axis(qv - 1e-7 * e)) / 2e-7 for e in np.eye(3)])
    np.testing.assert_allclose(a[3:6, 6:9], t * d / p.m, atol=1e-5)
    # paper and rigid body differ exactly by the Euler and gyroscopic terms
    a_paper = linearize(p, model="paper", at=x, u=wr, inputs="rotor_speeds").A
    drag = np.diag([p.Cap / p.Jxx, p.Caq / p.Jyy, p.Car / p.Jzz])
    np.testing.assert_allclose(a_paper[9:12, 9:12], -drag, atol=1e-6)
    _, _, xdot = linear.operating_point(p, x, wr, "rotor_speeds")
    assert np.linalg.norm(xdot) > 1  # off equilibrium: the drift is reported, not hidden


def test_paper_and_rigid_body_agree_at_hover_and_drag_switch():
    np.testing.assert_allclose(linearize(P, model="rigid_body").A, linearize(P).A, atol=1e-12)
    a = linearize(P.with_(drag=False)).A
    np.testing.assert_allclose(np.diag(a)[3:6], 0, atol=1e-9)
    np.testing.assert_allclose(np.diag(a)[9:12], 0, atol=1e-9)


@pytest.mark.parametrize("call, field", [
    (lambda: linearize(P, model="full"), "model"),
    (lambda: linearize(P, at="cruise"), "at"),
    (lambda: linearize(P, at=[0.0] * 12), "at"),
    (lambda: linearize(P, at=hover_state((0, 0, 0))), "at: z"),
    (lambda: linearize(P, at=hover_state((0, 0, 1e-6))), "at: z"),
    (lambda: linearize(P, at=np.r_[0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0]), "at: the quaternion"),
    (lambda: linearize(P, at=hover_state((0, 0, 1.5))), "ground-effect"),
    (lambda: linearize(P, inputs="W"), "inputs"),
    (lambda: linearize(P, u=[1.0, 5.0, 0, 0]), "u:"),
    (lambda: linearize(P, u=[1.0, 2.0], inputs="U"), "u must"),
    (lambda: linearize({"m": 1}), "params"),
    (lambda: linear.margins(P, profile="fast"), "profile"),
    (lambda: linear.gains(P, "tuned", "q4"), "axis"),
    (lambda: linear.lqr_model(P, "roll"), "channel"),
    (lambda: linear.position_loop(P, "paper", "x", inner="rnn"), "inner"),
])
def test_bad_input_refused_in_one_line_naming_the_field(call, field):
    with pytest.raises(ValueError) as exc:
        call()
    assert field in str(exc.value) and "\n" not in str(exc.value)


# ----- the paper's LQR (eq. 56-69) ----------------------------------------------------------
@pytest.mark.parametrize("axis", ["x", "y", "z", "q1", "q2", "q3"])
def test_control_lqr_recomputes_eq65_eq69_per_axis(axis):
    k, _, _ = ct.lqr(linear.lqr_model(P, axis), np.eye(2), np.eye(1))
    b = linear.lqr_model(P, axis).B[1, 0]
    np.testing.assert_allclose(k.ravel(), levels.axis_gain(b), rtol=0, atol=1e-9)
    np.testing.assert_allclose(k.ravel(), np.sign(b) * np.array([1, math.sqrt(1 + 2 / abs(b))]), atol=1e-9)


def test_control_lqr_recomputes_eq65_eq69_blocks():
    kp, _, _ = ct.lqr(linear.lqr_model(P, "position"), np.eye(6), np.eye(3))
    ka, _, _ = ct.lqr(linear.lqr_model(P, "attitude"), np.eye(6), np.eye(3))
    np.testing.assert_allclose(-kp, levels.position_gain(P), rtol=0, atol=1e-9)  # b < 0: K = -|k|
    np.testing.assert_allclose(-ka, levels.attitude_gain(P), rtol=0, atol=1e-9)
    assert np.round(-kp[0, :2], 4).tolist() == [1, 1.3914]  # eq. 65 as printed
    assert np.round(-ka[2, 4:], 4).tolist() == [1, 1.0174]  # eq. 69, yaw
    assert linear.lqr_model(P, "x").B[1, 0] == pytest.approx(-2.1368, abs=1e-4)  # eq. 63
    assert linear.lqr_model(P, "q1").B[1, 0] == pytest.approx(-102.9654, abs=1e-4)  # eq. 68


# ----- channel models, loops, margins ------------------------------------------------------
def test_channel_models_are_the_linearised_plant():
    """x / U3 of the 12-state hover model = 2 m g P_q2(s) P_x(s); q1 / U2 = P_q1; z / U1 = P_z."""
    g12 = linearize(P)
    for w in (0.3, 2.0, 15.0):
        s = 1j * w
        full = g12(s)
        chain = 2 * P.m * P.g * linear.channel_plant(P, "q2")(s) * linear.channel_plant(P, "x")(s)
        assert abs(full[0, 2] / chain - 1) < 1e-6
        assert abs(full[6, 1] / linear.channel_plant(P, "q1")(s) - 1) < 1e-6
        assert abs(full[2, 0] / linear.channel_plant(P, "z")(s) - 1) < 1e-6
        assert abs(full[8, 3] / linear.channel_plant(P, "q3")(s) - 1) < 1e-6


def pd_margin(k1, k2, m, c):
    """Closed form for L = (k1 + k2 s) / (s (m s + c)): gain crossover and phase margin [deg]."""
    d = k2 ** 2 - c ** 2
    wc = math.sqrt((d + math.sqrt(d * d + 4 * m * m * k1 * k1)) / (2 * m * m))
    return wc, 90 + math.degrees(math.atan(k2 * wc / k1) - math.atan(m * wc / c))


@pytest.mark.parametrize("profile", ["paper", "tuned"])
def test_pd_loop_margins_match_closed_form(profile):
    rows = {(r["loop"], r["axis"], r["inner"]): r for r in linear.margins(P, profile)}
    for axis, m, c in (("z", P.m, P.Cdz), ("q1", 2 * P.Jxx, 2 * P.Cap), ("q3", 2 * P.Jzz, 2 * P.Car)):
        r = rows[("position" if axis == "z" else "attitude", axis, "-")]
        wc, pm = pd_margin(*linear.gains(P, profile, axis), m, c)
        assert r["wc_rad_s"] == pytest.approx(wc, rel=1e-8)
        assert r["pm_deg"] == pytest.approx(pm, abs=1e-6)
        assert math.isinf(r["gm"]) and r["stable"]
        assert r["pm_hold_deg"] == pytest.approx(pm - math.degrees(wc * r["sample_time_s"] / 2), abs=1e-6)
    if profile == "paper":
        assert rows[("position", "z", "-")]["pm_deg"] == pytest.approx(84.68, abs=0.01)
    else:
        assert rows[("position", "z", "-")]["pm_deg"] == pytest.approx(74.56, abs=0.01)


def test_tuned_closed_loops_are_the_reference_models():
    for axis in ("q1", "q2", "q3"):
        law = linear.attitude_closed_loop(P, "tuned", axis, "law")
        model = linear.attitude_closed_loop(P, "tuned", axis, "model")
        np.testing.assert_allclose(np.array(law.den[0][0]) / law.den[0][0][0], [1, 72, 1600], rtol=1e-12)
        np.testing.assert_allclose(np.array(law.num[0][0]) / law.den[0][0][0], [1600], rtol=1e-12)
        np.testing.assert_allclose(model.den[0][0], [1, 72, 1600], rtol=1e-12)
    z = linear.cascade_poles(P, "tuned", "z")
    np.testing.assert_allclose(sorted(z, key=lambda c: c.imag), [-5.4 - 2.61534j, -5.4 + 2.61534j], atol=1e-5)
    # the paper's attitude loop (eq. 69 with drag): poles -154.8 and -0.665 rad/s (issue 10)
    den = linear.attitude_closed_loop(P, "paper", "q1", "law").den[0][0]
    b = 1 / (2 * P.Jxx)  # s^2 + (2 Ca / (2 J) + b k2) s + b k1, k = [1, sqrt(1 + 2 / b)]
    a1 = P.Cap / P.Jxx + b * math.sqrt(1 + 2 / b)
    hand = [(-a1 - math.sqrt(a1 * a1 - 4 * b)) / 2, (-a1 + math.sqrt(a1 * a1 - 4 * b)) / 2]
    np.testing.assert_allclose(sorted(np.roots(den).real), hand, rtol=1e-9)
    assert (round(hand[0], 1), round(hand[1], 3)) == (-154.8, -0.665)


def test_cascade_poles_reproduce_issue_10_and_closed_forms():
    m, cd = P.m, P.Cdx
    k1, k2 = levels.position_gain(P)[0, :2]
    # paper position gains, attitude following eq. 53 (the NN / MRAC stacks' target)
    hand = np.roots(np.polyadd(np.polymul([m, cd, 0], [1, 4, 4]), 4 * np.array([k2, k1])))
    got = linear.cascade_poles(P, "paper", "x", "model")
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(hand), atol=1e-9)
    top = got[0]
    assert (round(top.real, 3), round(abs(top.imag), 2)) == (0.016, 1.75)  # issue 10: +0.016 +- 1.75j
    # paper position gains with eq. 69's LQR attitude law (derivative on the measurement)
    a1, a2 = levels.attitude_gain(P)[1, 2:4]
    att = [2 * P.Jyy, 2 * P.Caq + a2, a1]
    hand = np.roots(np.polyadd(np.polymul([m, cd, 0], att), a1 * np.array([k2, k1])))
    got = linear.cascade_poles(P, "paper", "x", "law")
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(hand), atol=1e-7)
    assert got[0].real == pytest.approx(-0.18304, abs=1e-5)
    assert abs(got[0].imag) == pytest.approx(1.39928, abs=1e-5)
    # tuned: PD matched to 6 rad/s on the 40 rad/s attitude model
    t1, t2 = tuned.position_gain(P, 0)
    hand = np.roots(np.polyadd(np.polymul([m, cd, 0], [1, 72, 1600]), 1600 * np.array([t2, t1])))
    got = linear.cascade_poles(P, "tuned", "y")
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(hand), atol=1e-7)
    assert got[0].real == pytest.approx(-5.6465, abs=1e-4) and np.all(got.real < 0)


@pytest.mark.parametrize("profile, inner", [("paper", "law"), ("paper", "model"), ("tuned", "law")])
def test_position_margins_read_the_frequency_response(profile, inner):
    """GM and PM are where |L| = 1 and arg L = -180 deg, evaluated here from the polynomials."""
    loop = linear.position_loop(P, profile, "x", inner)
    r = next(r for r in linear.margins(P, profile) if r["axis"] == "x" and r["inner"] == inner)
    num, den = np.array(loop.num[0][0]), np.array(loop.den[0][0])
    lj = lambda w: np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    assert abs(lj(r["wc_rad_s"])) == pytest.approx(1, abs=1e-8)
    assert math.degrees(np.angle(lj(r["wc_rad_s"]))) % 360 - 180 == pytest.approx(r["pm_deg"], abs=1e-6)
    l180 = lj(r["w180_rad_s"])
    assert abs(l180.imag) < 1e-9 * abs(l180) and l180.real < 0
    assert r["gm"] == pytest.approx(1 / abs(l180), rel=1e-8)
    expect = {("paper", "law"): (29.35, 14.86, True), ("paper", "model"): (-0.42, -1.24, False),
              ("tuned", "law"): (15.54, 47.18, True)}[(profile, inner)]
    assert (round(r["gm_db"], 2), round(r["pm_deg"], 2), r["stable"]) == expect


def second_order_bandwidth(a1, a0):
    """-3 dB bandwidth of a0 / (s^2 + a1 s + a0): w^4 + (a1^2 - 2 a0) w^2 - a0^2 = 0."""
    c = a1 * a1 - 2 * a0
    return math.sqrt((-c + math.sqrt(c * c + 4 * a0 * a0)) / 2)


def test_bandwidth_separation():
    """The position loop's crossover against the closed attitude loop's bandwidth: the paper's
    attitude loops are slower than the position loop they serve, the tuned one 2.85 x faster."""
    rows = {(r["profile"], r["axis"], r["inner"]): r for prof in ("paper", "tuned")
            for r in ({**r, "profile": prof} for r in linear.margins(P, prof))}
    k1, k2 = levels.attitude_gain(P)[1, 2:4]
    paper_law = second_order_bandwidth((2 * P.Caq + k2) / (2 * P.Jyy), k1 / (2 * P.Jyy))
    cases = {("paper", "law"): paper_law, ("paper", "model"): 2 * math.sqrt(math.sqrt(2) - 1),  # eq. 53
             ("tuned", "law"): second_order_bandwidth(72, 1600)}
    for (prof, inner), bw in cases.items():
        r = rows[(prof, "x", inner)]
        assert r["attitude_bandwidth_rad_s"] == pytest.approx(bw, rel=1e-9)
    assert rows[("paper", "x", "law")]["attitude_bandwidth_rad_s"] == pytest.approx(0.6652, abs=1e-4)
    ratio = {k: rows[(*k[:1], "x", k[1])]["attitude_bandwidth_rad_s"] / rows[(*k[:1], "x", k[1])]["wc_rad_s"]
             for k in cases}
    assert ratio[("paper", "law")] == pytest.approx(0.48, abs=0.005)
    assert ratio[("paper", "model")] == pytest.approx(0.73, abs=0.005)
    assert ratio[("tuned", "law")] == pytest.approx(2.85, abs=0.005)
    # crossover at the plant input says the opposite for the paper: 90 rad/s against 1.39
    assert rows[("paper", "q2", "-")]["wc_rad_s"] / rows[("paper", "x", "law")]["wc_rad_s"] > 60
    # the 40 rad/s attitude loop costs the tuned position loop 27 deg of phase (74.6 -> 47.2)
    free = pd_margin(*linear.gains(P, "tuned", "x"), P.m, P.Cdx)[1]
    assert free - rows[("tuned", "x", "law")]["pm_deg"] == pytest.approx(27.4, abs=0.1)
    assert math.isnan(rows[("tuned", "z", "-")]["attitude_bandwidth_rad_s"])


STEP_TOML = """description = "5 cm x step at 10 m (out of ground effect)"
duration = 12.0
seed = 0
[trajectory]
name = "step"
amplitude = 0.05
axis = "x"
t_step = 1.0
start = [0.0, 0.0, 10.0]
"""


@pytest.mark.parametrize("profile, tol", [("paper", 4e-4), ("tuned", 6e-4)])
def test_linear_cascade_predicts_the_flown_lqr_step(tmp_path, profile, tol):
    """The nonlinear, sampled LQR stack flies a 5 cm step as the linear cascade predicts.
    Paper: x / x_d = k1 T_att P_x / (1 + (k1 + k2 s) T_att P_x) (the law's derivative acts on
    v). Tuned: the laws see the step through the reference prefilter (control/prefilter.py;
    linear for 5 cm: F = wn^2 / (s + wn)^2, wn = 2 k) and feed its velocity and acceleration
    forward with the channel's own m s^2 + C s: x / x_d = F (k1 + k2 s + m s^2 + C s) T_att P_x
    / (1 + (k1 + k2 s) T_att P_x)."""
    from quadmrac import load_scenario, simulate
    from quadmrac.control import tuned

    (tmp_path / "step.toml").write_text(STEP_TOML)
    log = simulate(load_scenario(str(tmp_path / "step.toml")), "lqr", profile=profile)
    t, x = np.asarray(log.t), np.asarray(log.state)[:, 0]
    k1, k2 = linear.gains(P, profile, "x")
    plant = linear.attitude_closed_loop(P, profile, "q2") * linear.channel_plant(P, "x")
    s = ct.tf("s")
    if profile == "paper":
        cl = ct.feedback(k1 * plant, 1 + ct.tf([k2, 0], [k1]))  # k1 P / (1 + (k1 + k2 s) P)
    else:
        wn = 2.0 * tuned.PREFILTER_GAIN
        prefilter = ct.tf([wn ** 2], [1.0, 2.0 * wn, wn ** 2])
        cl = ct.feedback(plant, k1 + k2 * s) * (k1 + k2 * s + P.m * s * s + P.Cdx * s) * prefilter
    _, y = ct.step_response(cl, t[t >= 1.0] - 1.0)
    err = np.max(np.abs(x[t >= 1.0] - 0.05 * y))
    assert err < tol  # paper 0.18 mm, tuned 0.34 mm of 50 mm
    if profile == "paper":  # the lightly damped dominant pair: 18 % overshoot, flown and linear
        assert x.max() == pytest.approx(0.05 * y.max(), abs=2e-4) and x.max() > 0.058


# ----- the command and the optional dependency ----------------------------------------------
def run(*args, code=None):
    cmd = [sys.executable, "-c", code] if code else [sys.executable, "-m", "quadmrac.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_info_margins_text_and_json():
    r = run("info", "--margins", "--profile", "paper")
    assert r.returncode == 0, r.stderr
    assert "UNSTABLE (0.016 +- 1.752j)" in r.stdout and "eq. 53 model" in r.stdout
    assert re.search(r"position\s+x\s+eq\. 69 LQR\s+29\.35\s+7\.61\s+14\.86", r.stdout)
    r = run("info", "--margins", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["profile"] == "tuned" and len(d["margins"]) == 6
    assert d["margins"][0]["gm"] is None and d["margins"][3]["pm_deg"] == pytest.approx(47.18, abs=0.01)
    assert d["margins"][3]["attitude_bandwidth_rad_s"] == pytest.approx(29.84, abs=0.01)
    assert d["margins"][0]["attitude_bandwidth_rad_s"] is None
    r = run("info", "--profile", "paper")
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "--margins" in r.stderr


@pytest.mark.slow
def test_without_python_control():
    hide = "import sys; sys.modules['control'] = None\n"
    r = run(code=hide + "from quadmrac.cli import main; main(['info', '--margins'])")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().count("\n") == 0 and "pip install 'quadmrac[linear]'" in r.stderr
    r = run(code=hide + "import quadmrac\nfrom quadmrac import *\nprint(callable(linearize))\n"
                        "try:\n    linearize()\nexcept ImportError as e:\n    print(e)")
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["True", linear._INSTALL]


def test_docs_example_runs():
    text = (ROOT / "docs" / "linear.md").read_text()
    code = re.search(r"<!-- example -->\s*```python\n(.*?)```", text, re.S).group(1)
    assert 3 <= len(code.strip().splitlines()) <= 6
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/linear.md", "exec"), {})
    lines = out.getvalue().splitlines()
    assert float(lines[0]) == pytest.approx(19.62, abs=1e-6)
    assert lines[1] == "0.016 +- 1.752j"
    assert lines[2] == "[47.2, 47.2]"
