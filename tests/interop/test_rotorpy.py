"""quadmrac.interop.rotorpy: RotorPy's vehicles as QuadrotorParams, quadmrac stacks flying
RotorPy's Multirotor (docs/rotorpy.md). Skipped without RotorPy (the ``rotorpy`` extra).

- params_from_rotorpy: round trip of the dict tests/control/test_se3.py builds, RotorPy's Hummingbird
  and PX4 SIH quad (other rotor orders) mapped, the mapped layout against RotorPy's own wrench
  and allocation, and one-line refusals;
- the adapter: the state and reference conversions, multi-rate ticking (held outputs), a
  too-slow caller refused, a new flight when t goes back;
- se3 with RotorPy's gains gives SE3Control's motor speeds and attitude to 1e-9;
- the adapter driving quadmrac's own plant flies simulate()'s flight (bit for bit);
- the tuned mrac and se3 stacks fly RotorPy's Multirotor (Hummingbird) on RotorPy's circular and
  minimum-snap trajectories through its Environment; the README example runs.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.environments import Environment
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
from rotorpy.trajectories.minsnap import MinSnap
from rotorpy.vehicles.hummingbird_params import quad_params as HUMMINGBIRD
from rotorpy.vehicles.multirotor import Multirotor
from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params as PX4_QUAD
from tests.control.test_se3 import rotorpy_quad_params  # the repository root is on sys.path (tests/ is a package)

from quadmrac import QuadrotorParams
from quadmrac.control import se3
from quadmrac.interop.rotorpy import (
    QuadmracController,
    params_from_rotorpy,
    reference_from_flat,
    rotor_layout,
    se3_rotorpy_stack,
    state_from_rotorpy,
)
from quadmrac.model.plant import controls_from_rotor_speeds

DOCS = Path(__file__).resolve().parents[2] / "docs" / "rotorpy.md"


# ----- params_from_rotorpy ----------------------------------------------------------------------

@pytest.mark.parametrize("params", [QuadrotorParams(),
                                    QuadrotorParams(m=0.7, Jxx=5e-3, Jyy=6e-3, Jzz=9e-3, l=0.3,
                                                    b=4e-6, d=2e-7, rated_rpm=12000.0)])
def test_round_trip_of_test_se3s_dict(params):
    qp = rotorpy_quad_params(params, se3.Se3Gains())
    back = params_from_rotorpy(qp)
    for f in ("m", "Jxx", "Jyy", "Jzz", "l", "b", "d"):
        assert getattr(back, f) == pytest.approx(getattr(params, f), rel=1e-15), f
    assert back.w_max == pytest.approx(params.w_max, rel=1e-13)
    assert back.g == 9.81 and not back.drag and not back.ground_effect and back.Jp == 0.0
    assert (back.Cdx, back.Cdy, back.Cdz) == (0.0, 0.0, 0.0)  # that dict has no rotor drag
    assert back.model == "rigid_body"
    assert rotor_layout(qp)[1].tolist() == [0, 1, 2, 3]  # that dict is in our order already


def test_hummingbird_mapped():
    p = params_from_rotorpy(HUMMINGBIRD)
    arm = 0.17 * 0.70710678118
    assert (p.m, p.Jxx, p.Jyy, p.Jzz) == (0.5, 3.65e-3, 3.68e-3, 7.03e-3)
    assert p.l == pytest.approx(arm, rel=1e-15) and p.l == pytest.approx(0.120208, abs=1e-6)
    assert (p.b, p.d, p.R) == (5.57e-6, 1.36e-7, 0.10)
    assert p.w_max == pytest.approx(1500.0, rel=1e-14)
    # rotor drag at the hover speed sqrt(m g / (4 k_eta)) = 469.2 rad/s: 4 W k_d, 4 W k_z
    w_h = np.sqrt(0.5 * 9.81 / (4 * 5.57e-6))
    assert (p.Cdx, p.Cdy, p.Cdz) == pytest.approx((4 * w_h * 1.19e-4, 4 * w_h * 1.19e-4,
                                                   4 * w_h * 2.32e-4), rel=1e-14)
    assert p.Cdx == pytest.approx(0.2233, abs=1e-4) and p.drag and p.Cap == 0.0
    # RotorPy's r1 (+x, +y) is our rotor 4, r2 (+x, -y) our 3, r3 (-x, -y) our 2, r4 our 1
    assert rotor_layout(HUMMINGBIRD)[1].tolist() == [3, 2, 1, 0]
    assert params_from_rotorpy(HUMMINGBIRD, m=0.6).m == 0.6


@pytest.mark.parametrize("qp,order", [(HUMMINGBIRD, [3, 2, 1, 0]), (PX4_QUAD, [1, 3, 0, 2])],
                         ids=["hummingbird", "px4-sih"])
def test_mapped_layout_makes_rotorpys_wrench(qp, order):
    """Our eq. 18 with the mapped b, l, d and rotor order is RotorPy's own rotor model: the
    thrust and moments of Multirotor.compute_body_wrench (aero off) and SE3Control's
    allocation TM_to_f, on random rotor speeds."""
    p = params_from_rotorpy(qp)
    _, perm = rotor_layout(qp)
    assert perm.tolist() == order
    vehicle = Multirotor(qp, aero=False)
    alloc = SE3Control(qp).TM_to_f
    rng = np.random.default_rng(5)
    worst_u = worst_f = 0.0
    for _ in range(50):
        w_rp = rng.uniform(100.0, 0.9 * qp["rotor_speed_max"], 4)
        f, m = vehicle.compute_body_wrench(np.zeros(3), w_rp, np.zeros(3))
        u_rp = np.r_[f[2], m]
        u = np.empty(4)
        controls_from_rotor_speeds(w_rp[perm], p.to_array(), u)
        worst_u = max(worst_u, np.max(np.abs(u - u_rp)) / np.max(np.abs(u_rp)))
        worst_f = max(worst_f, np.max(np.abs(alloc @ u - qp["k_eta"] * w_rp ** 2))
                      / np.max(qp["k_eta"] * w_rp ** 2))
        assert np.allclose(f[:2], 0.0, atol=1e-15)
    assert worst_u < 1e-12 and worst_f < 1e-12


@pytest.mark.parametrize("qp", [HUMMINGBIRD, PX4_QUAD], ids=["hummingbird", "px4-sih"])
def test_mapped_drag_is_rotorpys_rotor_drag_at_hover(qp):
    """The laws' linear drag Cd (params_from_rotorpy) is RotorPy's rotor drag (H force) of
    Multirotor.compute_body_wrench at the hover rotor speeds, for any body airspeed (with
    the parasitic drag and translational lift, which it does not model, set to 0)."""
    qp = {**qp, "c_Dx": 0.0, "c_Dy": 0.0, "c_Dz": 0.0, "k_h": 0.0}
    p = params_from_rotorpy(qp)
    w_h = np.sqrt(qp["mass"] * 9.81 / (4 * qp["k_eta"]))
    vehicle = Multirotor(qp, aero=True)
    hover = vehicle.compute_body_wrench(np.zeros(3), np.full(4, w_h), np.zeros(3))[0]
    assert hover[2] == pytest.approx(qp["mass"] * 9.81, rel=1e-12)
    rng = np.random.default_rng(3)
    for v in rng.normal(0.0, 2.0, (20, 3)):
        f = vehicle.compute_body_wrench(np.zeros(3), np.full(4, w_h), v)[0] - hover
        np.testing.assert_allclose(f, -np.array([p.Cdx, p.Cdy, p.Cdz]) * v, rtol=1e-12,
                                   atol=1e-15)


def _changed(**changes):
    qp = copy.deepcopy(HUMMINGBIRD)
    for k, v in changes.items():
        if v is None:
            del qp[k]
        else:
            qp[k] = v
    return qp


_POS = HUMMINGBIRD["rotor_pos"]
REFUSALS = [
    (_changed(num_rotors=6), "'num_rotors'] must be 4"),
    (_changed(rotor_pos={**_POS, "r1": _POS["r1"] * np.array([1.1, 1.0, 1.0])}),
     "'rotor_pos'] must be a symmetric X"),
    (_changed(rotor_pos={**_POS, "r2": _POS["r1"]}), "'rotor_pos'] has two rotors"),
    (_changed(rotor_pos={k: np.array([0.17, 0.0, 0.0]) for k in _POS}),
     "'rotor_pos'] must be a symmetric X"),
    (_changed(rotor_directions=-HUMMINGBIRD["rotor_directions"]),
     "'rotor_directions'] of rotor 'r1' at \\(\\+x, \\+y\\) must be \\+1"),
    (_changed(Ixy=1e-4), "'Ixy'] must be 0"),
    (_changed(rotor_speed_min=100.0), "'rotor_speed_min'] must be 0"),
    (_changed(mass=-0.5), "'mass'] must be a finite number > 0"),
    (_changed(k_eta="big"), "'k_eta'] must be a number > 0"),
    (_changed(mass=None), "missing key 'mass'"),
    ([1, 2, 3], "quad_params must be a dict"),
]


@pytest.mark.parametrize("qp,match", REFUSALS, ids=[m[1][:28] for m in REFUSALS])
def test_refusals_are_one_line_naming_the_key(qp, match):
    with pytest.raises(ValueError, match=match) as e:
        params_from_rotorpy(qp)
    assert "\n" not in str(e.value)


# ----- conversions and ticking ------------------------------------------------------------------

def test_state_and_reference_conversions():
    state = {"x": [1.0, 2.0, 3.0], "v": [4.0, 5.0, 6.0], "q": [0.1, 0.2, 0.3, 0.9],
             "w": [7.0, 8.0, 9.0], "wind": np.zeros(3), "rotor_speeds": np.zeros(4)}
    x = state_from_rotorpy(state)
    assert x.tolist() == [1, 2, 3, 4, 5, 6, 0.9, 0.1, 0.2, 0.3, 7, 8, 9]
    flat = {"x": [1, 2, 3], "x_dot": [4, 5, 6], "x_ddot": [7, 8, 9], "x_dddot": [10, 11, 12],
            "x_ddddot": [99, 99, 99], "yaw": 0.5, "yaw_dot": 0.25, "yaw_ddot": -1.0}
    assert reference_from_flat(flat).tolist() == list(range(1, 13)) + [0.5, 0.25, -1.0]
    short = {k: flat[k] for k in ("x", "x_dot", "x_ddot", "yaw")}
    assert reference_from_flat(short)[[*range(9, 12), 13, 14]].tolist() == [0.0] * 5


def _hover(z=1.0):
    return {"x": np.array([0.0, 0.0, z]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
            "w": np.zeros(3)}


def _flat(p=(0.0, 0.0, 1.0), yaw=0.0):
    return {"x": np.array(p, dtype=float), "x_dot": np.zeros(3), "x_ddot": np.zeros(3),
            "x_dddot": np.zeros(3), "yaw": yaw, "yaw_dot": 0.0, "yaw_ddot": 0.0}


def test_hover_command_is_the_weight_in_rotorpys_order():
    for name in ("se3", "mrac"):
        out = QuadmracController(name).update(0.0, _hover(), _flat())
        w_hover = np.sqrt(0.5 * 9.81 / (4 * 5.57e-6))  # 469.2 rad/s
        assert np.allclose(out["cmd_motor_speeds"], w_hover, rtol=1e-9), name
        assert out["cmd_thrust"] == pytest.approx(0.5 * 9.81, rel=1e-9)
        assert np.allclose(out["cmd_moment"], 0.0, atol=1e-12)
        assert np.allclose(out["cmd_q"], [0.0, 0.0, 0.0, 1.0], atol=1e-12)
        assert np.allclose(out["cmd_motor_thrusts"], 0.5 * 9.81 / 4, rtol=1e-9)


def test_laws_tick_at_their_periods_and_hold_in_between():
    """Called at 1 kHz: se3 (100 Hz) changes its command only every 10th call; tuned mrac
    (position 100 Hz, attitude 200 Hz) every 5th (its attitude law)."""
    rng = np.random.default_rng(1)
    for name, period in (("se3", 10), ("mrac", 5)):
        c = QuadmracController(name)
        prev, changes = None, []
        for k in range(40):
            st = _hover()
            st["w"] = rng.normal(0.0, 0.3, 3)  # a new measurement every call
            speeds = c.update(k * 1e-3, st, _flat((0.1, 0.0, 1.0)))["cmd_motor_speeds"]
            if prev is not None and not np.array_equal(speeds, prev):
                changes.append(k)
            prev = speeds
        assert changes == list(range(period, 40, period)), name


def test_a_caller_slower_than_a_law_is_refused_and_t_back_restarts():
    c = QuadmracController("mrac")  # attitude law at 200 Hz
    first = c.update(0.0, _hover(), _flat((0.2, 0.0, 1.0)))["cmd_motor_speeds"]
    with pytest.raises(ValueError, match="longer than the attitude law's period 0.005 s"):
        c.update(0.01, _hover(), _flat((0.2, 0.0, 1.0)))
    again = c.update(0.0, _hover(), _flat((0.2, 0.0, 1.0)))["cmd_motor_speeds"]  # t went back
    assert np.array_equal(first, again)
    with pytest.raises(ValueError, match="attitude_rate_hz must be a finite number > 0"):
        QuadmracController("mrac", attitude_rate_hz=0.0)


# ----- se3 against RotorPy's SE3Control ---------------------------------------------------------

def _random_case(rng):
    """A state and a flat output; half near the reference (rotor speeds inside the limits),
    half far from it (yaw anywhere: the limits clip)."""
    s = 0.02 if rng.random() < 0.5 else 1.0
    q = np.r_[rng.normal(0.0, 0.1 * s, 3), 1.0]
    q *= rng.choice((-1.0, 1.0)) / np.linalg.norm(q)  # both signs of the same attitude
    state = {"x": rng.normal(0.0, s, 3), "v": rng.normal(0.0, s, 3), "q": q,
             "w": rng.normal(0.0, s, 3), "wind": np.zeros(3), "rotor_speeds": np.zeros(4)}
    flat = {"x": rng.normal(0.0, s, 3), "x_dot": rng.normal(0.0, s, 3),
            "x_ddot": rng.normal(0.0, s, 3), "x_dddot": rng.normal(0.0, 1.0, 3),
            "x_ddddot": rng.normal(0.0, 1.0, 3),
            "yaw": rng.normal(0.0, 0.01) if s < 1.0 else rng.uniform(-np.pi, np.pi),
            "yaw_dot": rng.normal(0.0, s), "yaw_ddot": rng.normal(0.0, 1.0)}
    return state, flat


@pytest.mark.parametrize("qp", [HUMMINGBIRD, PX4_QUAD], ids=["hummingbird", "px4-sih"])
def test_se3_motor_commands_equal_rotorpys_se3control(qp):
    """Same state and flat output: the adapter's se3 (RotorPy's gains) and SE3Control give the
    same motor speeds (RotorPy's order; SE3Control's limited to [0, max] as Multirotor does)
    and the same attitude, to 1e-9."""
    from scipy.spatial.transform import Rotation

    ours = QuadmracController(se3_rotorpy_stack(qp), quad_params=qp)
    theirs = SE3Control(qp)
    rng = np.random.default_rng(13)
    worst_w = worst_r = worst_u = 0.0
    limited = 0
    for _ in range(200):
        state, flat = _random_case(rng)
        ours.reset()
        a = ours.update(0.0, state, flat)
        b = theirs.update(0.0, state, flat)
        w_b = np.clip(b["cmd_motor_speeds"], qp["rotor_speed_min"], qp["rotor_speed_max"])
        limited += not np.array_equal(w_b, b["cmd_motor_speeds"])
        worst_w = max(worst_w, np.max(np.abs(a["cmd_motor_speeds"] - w_b)))
        worst_u = max(worst_u, abs(a["cmd_thrust"] - b["cmd_thrust"]),
                      np.max(np.abs(a["cmd_moment"] - b["cmd_moment"])))
        worst_r = max(worst_r, np.max(np.abs(Rotation.from_quat(a["cmd_q"]).as_matrix()
                                             - Rotation.from_quat(b["cmd_q"]).as_matrix())))
    print(f"worst: speeds {worst_w:.3g} rad/s, U {worst_u:.3g}, R_d {worst_r:.3g}; {limited} / 200 limited")
    assert worst_w < 1e-9 and worst_u < 1e-9 and worst_r < 1e-9
    assert 40 < limited < 160  # both sides of the rotor limits are exercised


# ----- flights on RotorPy's vehicle -------------------------------------------------------------

SIM_RATE = 200  # Hz: RotorPy's step; the laws tick at 100 Hz (position) and 200 Hz (attitude)
WAYPOINTS = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.5], [1.0, 1.0, 1.0], [0.0, 1.0, 1.5],
                      [0.0, 0.0, 1.0]])


def _trajectory(name):
    if name == "circle":
        return ThreeDCircularTraj(), 10.0  # RotorPy's defaults: r = 1 m, 0.2 Hz, 2.2 m/s
    return MinSnap(points=WAYPOINTS, v_avg=1.0, verbose=False), 6.0  # 4.47 s, then hover


def _fly(stack, traj_name):
    traj, t_final = _trajectory(traj_name)
    x0 = {"x": traj.update(0.0)["x"], "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
          "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, 469.2)}
    env = Environment(Multirotor(HUMMINGBIRD, initial_state=x0), QuadmracController(stack),
                      traj, sim_rate=SIM_RATE)
    r = env.run(t_final=t_final)
    err = np.linalg.norm(r["state"]["x"] - r["flat"]["x"], axis=1)
    return r, err


# (stack, trajectory, RMSE bound, max-error bound [m]); RMSE over t >= 3 s on the circle (the
# start at rest on a moving reference is a transient), whole flight on min-snap (starts at
# rest); measured (docs/rotorpy.md) in the comments
FLIGHTS = [
    # 0.41 cm, max 31.5 cm (t < 3 s: the prefilter enters the 2.2 m/s circle from rest at
    # <= 5.1 m/s^2 relative to it; 79.1 cm at 2 m/s^2, 15.4 cm from the path: docs/rotorpy.md)
    ("mrac", "circle", 0.008, 0.36),
    ("se3", "circle", 0.065, 0.33),  # 4.31 cm, max 22.1 cm
    # 0.52 cm, max 1.30 cm (1.27 / 2.45 cm with the lead on z too and no rotor drag in Cd)
    ("mrac", "minsnap", 0.008, 0.018),
    ("se3", "minsnap", 0.045, 0.076),  # 3.03 cm, max 5.09 cm
]


@pytest.mark.slow
@pytest.mark.parametrize("stack,traj,rmse_bound,max_bound", FLIGHTS,
                         ids=[f"{f[0]}-{f[1]}" for f in FLIGHTS])
def test_tuned_stacks_fly_rotorpys_multirotor(stack, traj, rmse_bound, max_bound):
    r, err = _fly(stack, traj)
    assert r["exit"].name == "TIMEOUT"  # flew to t_final (no speed, spin or divergence exit)
    t = r["time"]
    s = t >= (3.0 if traj == "circle" else 0.0)
    rmse = float(np.sqrt(np.mean(err[s] ** 2)))
    assert rmse < rmse_bound and err.max() < max_bound, (rmse, err.max())
    assert np.all(r["control"]["cmd_motor_speeds"] <= HUMMINGBIRD["rotor_speed_max"])


@pytest.mark.slow
def test_readme_example_runs():
    """The README snippet (docs/rotorpy.md, "README example"), as written."""
    text = DOCS.read_text()
    block = re.search(r"## README example.*?```python\n(.*?)```", text, re.DOTALL).group(1)
    assert 3 <= len(block.strip().splitlines()) <= 6
    scope: dict = {}
    exec(compile(block, str(DOCS), "exec"), scope)
    result = scope["result"]
    err = np.linalg.norm(result["state"]["x"] - result["flat"]["x"], axis=1)
    assert result["exit"].name == "TIMEOUT"
    assert err[result["time"] >= 3.0].max() < 0.012  # 0.62 cm measured


@pytest.mark.parametrize("stack", ["mrac", "se3"])
def test_the_adapter_is_the_flight_loop(stack):
    """On quadmrac's own plant (helical, Table 1, drag and ground effect), stepped at dt by
    hand and commanded through the adapter (RotorPy's dict conventions both ways, our rotor
    order: test_se3's dict), the flight is simulate()'s: same states to 1e-9 over 3 s."""
    from quadmrac import load_scenario, simulate
    from quadmrac.model.plant import Quadrotor

    sc = load_scenario("helical")
    log = simulate(sc, stack, duration=3.0, profile="tuned")
    ctrl = QuadmracController(stack, quad_params=rotorpy_quad_params(sc.params, se3.Se3Gains()),
                              params=sc.params)
    plant = Quadrotor(sc.params)
    x = np.asarray(sc.initial_state, dtype=float).copy()
    n = round(3.0 / sc.dt)
    every = round(1.0 / (sc.log_rate_hz * sc.dt))
    table = sc.trajectory.sample(np.arange(n + 1) * sc.dt).table()
    states = []
    for k, row in enumerate(table):
        if k % every == 0:
            states.append(x.copy())
        flat = {"x": row[0:3], "x_dot": row[3:6], "x_ddot": row[6:9], "x_dddot": row[9:12],
                "yaw": row[12], "yaw_dot": row[13], "yaw_ddot": row[14]}
        state = {"x": x[0:3], "v": x[3:6], "q": np.r_[x[7:10], x[6]], "w": x[10:13]}
        w = ctrl.update(k * sc.dt, state, flat)["cmd_motor_speeds"]
        x = plant.step(x, w, sc.dt)
    states = np.array(states)
    assert states.shape == log.state.shape
    print(f"{stack}: max |x - x_loop| = {np.max(np.abs(states - log.state)):.3g}")
    assert np.max(np.abs(states - log.state)) < 1e-9  # 0 measured: bit for bit
    assert np.max(np.abs(states[:, :3] - log.pos_des)) > 1e-3  # a real flight, not a hover
