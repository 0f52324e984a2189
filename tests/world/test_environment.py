"""The realistic world of issue 12: wind (steady, 1-cosine gusts, Dryden turbulence), rotor
faults, payload changes and sensors, against analytic results."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit
from scipy.signal import welch

from quadmrac import LawSpec, Stack, load_scenario, simulate, simulate_batch
from quadmrac.control import law as L
from quadmrac.model.params import QuadrotorParams
from quadmrac.model.plant import controls_from_rotor_speeds, hover_state
from quadmrac.world.environment import (Environment, Fault, Gust, Payload, Sensors, Wind,
                                        WIND_DT, dryden_series, wind_table)
from quadmrac.world.scenario import ScenarioError
from quadmrac.world.trajectories import hover
from quadmrac.world.world import env_array, make_world, world_rotors, world_step

P = QuadrotorParams()
Z0 = 5.0


# ----- test laws: constant rotor speeds; a position law that logs what it is given ---------
@njit
def _rotors_tick(law, x, ref, out):
    out[0:4] = law.cfg[0]


@njit
def _no_log(law, row):
    row[0] = 0.0


def _rotors_build(params, dt, x0, networks=None):
    return L.make_law(201, L.OUT_ROTORS, [math.sqrt(params.m * params.g / (4 * params.b))], [])


HOLD = Stack("hold-rotors", LawSpec("hold", 201, L.OUT_ROTORS, _rotors_build, _rotors_tick,
                                    ("unused",), _no_log))


@njit
def _seen_tick(law, x, ref, out):
    for i in range(13):
        law.state[i] = x[i]
    out[0:4] = law.cfg[0]


@njit
def _seen_log(law, row):
    for i in range(13):
        row[i] = law.state[i]


def _seen_build(params, dt, x0, networks=None):
    return L.make_law(202, L.OUT_ROTORS, [math.sqrt(params.m * params.g / (4 * params.b))],
                      np.zeros(13))


SEEN = Stack("seen", LawSpec("seen", 202, L.OUT_ROTORS, _seen_build, _seen_tick,
                             tuple(f"seen_{i}" for i in range(13)), _seen_log))


def _hover_scenario(env=None, rate=1000.0):
    sc = load_scenario("helical")
    return sc.with_(trajectory=hover((0.0, 0.0, Z0)), initial_state=tuple(hover_state((0, 0, Z0))),
                    position_rate_hz=rate, attitude_rate_hz=rate, log_rate_hz=rate,
                    environment=env)


# ----- wind --------------------------------------------------------------------------------
def _phi(omega, sigma, length, V, lateral):
    a = length * omega / V
    if not lateral:
        return sigma ** 2 * 2 * length / (math.pi * V) / (1 + a ** 2)
    return sigma ** 2 * length / (math.pi * V) * (1 + 3 * a ** 2) / (1 + a ** 2) ** 2


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_dryden_spectrum_and_variance_match_the_analytic_forms(axis):
    sigma, length, V = np.array([1.5, 1.2, 0.8]), np.array([60.0, 60.0, 9.0]), 5.0
    n, dt = 2 ** 19, WIND_DT
    u = dryden_series(sigma, length, V, n, dt, np.random.default_rng(3))[:, axis]
    assert np.var(u) == pytest.approx(sigma[axis] ** 2, rel=0.1)
    f, pxx = welch(u, fs=1 / dt, nperseg=2 ** 13)  # one-sided, per Hz
    omega = 2 * np.pi * f
    band = (omega > 4 * 2 * np.pi / (2 ** 13 * dt)) & (omega < 0.2 * np.pi / dt)
    ratio = pxx[band] / (2 * np.pi * _phi(omega[band], sigma[axis], length[axis], V, axis > 0))
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)
    assert np.all((ratio > 0.6) & (ratio < 1.6))


def test_light_turbulence_follows_mil_f_8785c_low_altitude():
    s, Lg, V = Wind(speed_m_s=3.0, turbulence="light").dryden(9.0)
    h = 9.0 / 0.3048
    k = 0.177 + 0.000823 * h
    assert s[2] == pytest.approx(0.1 * 15 * 0.514444)  # sigma_w = 0.1 W20
    assert s[0] == pytest.approx(s[2] / k ** 0.4) and s[1] == s[0]
    assert Lg[2] == pytest.approx(9.0) and Lg[0] == pytest.approx(h / k ** 1.2 * 0.3048)
    assert V == 3.0


@pytest.mark.slow
def test_steady_wind_and_gust_enter_as_drag_on_air_relative_velocity():
    w = Wind(speed_m_s=4.0, direction_deg=90.0,
             gusts=(Gust(start_s=1.0, length_s=2.0, amplitude_m_s=3.0, direction=(1, 0, 0)),))
    tab = wind_table(w, 5.0, 9.0, 0)
    p0 = P.to_array()
    env = env_array(Environment(wind=w), 0, 0.001)
    world = make_world(p0, wind=tab, env=env)
    p, f, tq = p0.copy(), np.zeros(3), np.zeros(3)
    for t, gust in ((0.5, 0.0), (2.0, 3.0), (1.5, 1.5), (3.5, 0.0)):
        world_step(world, t, np.zeros(13), p, f, tq)
        cd = np.array([P.Cdx, P.Cdy, P.Cdz])
        assert f == pytest.approx(cd * np.array([gust, 4.0, 0.0]), abs=1e-12)
    # in flight: hovering rotors in a steady wind drift downwind at the terminal speed
    sc = _hover_scenario(Environment(wind=Wind(speed_m_s=2.0)), rate=100.0)
    log = simulate(sc, HOLD, duration=20.0)
    assert log.state[-1, 3] == pytest.approx(2.0, rel=0.02)  # v -> v_wind (drag only force)


# ----- rotor faults ------------------------------------------------------------------------
@pytest.mark.slow
def test_a_dead_rotor_leaves_its_torque_imbalance():
    env = env_array(Environment(faults=(Fault(rotor=1, type="dead", start_s=0.5),
                                        Fault(rotor=3, type="loss", effectiveness=0.64),
                                        Fault(rotor=4, type="stuck", speed_rad_s=300.0))))
    world = make_world(P.to_array(), env=env)
    w = np.full(4, 400.0)
    out = np.zeros(4)
    world_rotors(world, 0.4, w, out)
    assert out == pytest.approx([400.0, 400.0, 320.0, 300.0])
    world_rotors(world, 0.5, w, out)
    assert out == pytest.approx([0.0, 400.0, 320.0, 300.0])
    # rotor 1 only, dead: the moments are what rotor 1 no longer makes (eq. 18's rows)
    world = make_world(P.to_array(), env=env_array(Environment(faults=(Fault(1, "dead"),))))
    world_rotors(world, 0.0, w, out)
    u0, u1 = np.zeros(4), np.zeros(4)
    controls_from_rotor_speeds(w, P.to_array(), u0)
    controls_from_rotor_speeds(out, P.to_array(), u1)
    s1 = 400.0 ** 2
    assert u1 - u0 == pytest.approx([-P.b * s1, -P.b * P.l * s1, -P.b * P.l * s1, P.d * s1])
    # in flight: the roll rate starts to grow as that moment over inertia (the rotational
    # drag, Cap / Jxx = 51 /s, takes 2.5 % of it over the first step)
    log = simulate(_hover_scenario(Environment(faults=(Fault(1, "dead", start_s=0.1),))), HOLD,
                   duration=0.12)
    dead = log.rotor_speeds[:, 0] == 0.0
    i = int(np.argmax(dead))
    assert log.t[i] == pytest.approx(0.1) and np.all(dead[i:]) and not np.any(dead[:i])
    w_hover = math.sqrt(P.m * P.g / (4 * P.b))
    dwx = (log.state[i + 1, 10] - log.state[i, 10]) / (log.t[i + 1] - log.t[i])
    assert dwx == pytest.approx(-P.b * P.l * w_hover ** 2 / P.Jxx, rel=0.03)


# ----- payload -----------------------------------------------------------------------------
def test_a_payload_drop_makes_the_acceleration_jump():
    dm = -0.1
    sc = _hover_scenario(Environment(payload=Payload(time_s=0.5, mass_kg=dm)))
    log = simulate(sc, HOLD, duration=1.0)
    t, vz = log.t, log.state[:, 5]
    az = np.diff(vz) / np.diff(t)
    before = az[(t[:-1] > 0.1) & (t[:-1] < 0.49)]
    after = az[np.searchsorted(t, 0.5 - 1e-9)]  # the first step with the lighter vehicle
    assert np.max(np.abs(before)) < 1e-6  # hovering
    # T / (m + dm) - g (the vertical drag, Cdz vz / m, is 5e-4 of it over that step)
    assert after == pytest.approx(P.m * P.g / (P.m + dm) - P.g, rel=1e-3)
    with pytest.raises(ScenarioError, match="payload.mass_kg"):
        _hover_scenario(Environment(payload=Payload(time_s=1.0, mass_kg=-1.0)))


# ----- sensors -----------------------------------------------------------------------------
@pytest.mark.slow
def test_sensors_delay_and_noise_reach_the_laws_not_the_log():
    delay = 0.005
    sc = _hover_scenario(Environment(sensors=Sensors(delay_s=delay)))
    sc = sc.with_(initial_state=tuple(hover_state((0, 0, Z0)) + np.r_[0, 0, 0, 0, 0, 1.0,
                                                                      np.zeros(7)]))
    log = simulate(sc, SEEN, duration=0.2)
    seen = log.adaptive[:, :13]
    k = round(delay / sc.dt)
    assert seen[k:, 2] == pytest.approx(log.state[:-k, 2], abs=1e-12)  # z, 5 steps late
    assert not np.allclose(seen[k:, 2], log.state[k:, 2])
    noisy = _hover_scenario(Environment(sensors=Sensors(0.01, 0.02, 0.005, 0.03)))
    a, b = simulate(noisy, SEEN, duration=2.0), simulate(noisy, SEEN, duration=2.0)
    err = a.adaptive[:, :13] - a.state
    assert np.std(err[:, 0:3]) == pytest.approx(0.01, rel=0.1)
    assert np.std(err[:, 3:6]) == pytest.approx(0.02, rel=0.1)
    assert np.std(err[:, 10:13]) == pytest.approx(0.03, rel=0.1)
    assert np.allclose(np.linalg.norm(a.adaptive[:, 6:10], axis=1), 1.0)
    assert np.array_equal(a.adaptive, b.adaptive)  # seeded: the same flight twice
    other = simulate(noisy.with_(seed=1), SEEN, duration=2.0)
    assert not np.array_equal(a.adaptive, other.adaptive)
    batch = simulate_batch([noisy, noisy.with_(seed=1)], SEEN, duration=2.0)
    assert np.array_equal(batch[0].adaptive, a.adaptive)
    assert np.array_equal(batch[1].adaptive, other.adaptive)


def test_tuned_mrac_holds_a_windy_hover():
    sc = _hover_scenario(Environment(wind=Wind(speed_m_s=3.0, turbulence="light")), rate=100.0)
    sc = sc.with_(attitude_rate_hz=200.0, log_rate_hz=50.0)
    log = simulate(sc, "mrac", duration=20.0, profile="tuned")
    assert not log.diverged
    e = np.linalg.norm(log.state[log.t > 10, :3] - [0, 0, Z0], axis=1)
    assert np.sqrt(np.mean(e ** 2)) < 0.1


# ----- bad input ---------------------------------------------------------------------------
@pytest.mark.parametrize("table, field", [
    ('[wind]\nturbulence = "hurricane"', "wind.turbulence"),
    ("[wind]\nspeed_m_s = -1", "wind.speed_m_s"),
    ("[wind]\nsigma_m_s = [1, 1, 1]", "wind.length_m"),
    ("[[wind.gusts]]\nstart_s = 1\nlength_s = 1", "wind.gusts[0].amplitude_m_s"),
    ("[[fault]]\nrotor = 5", "fault[0].rotor"),
    ('[[fault]]\nrotor = 1\ntype = "loss"\neffectiveness = 1.5', "fault[0].effectiveness"),
    ('[[fault]]\nrotor = 1\ntype = "dead"\n[[fault]]\nrotor = 1\ntype = "dead"', "fault"),
    ("[payload]\nmass_kg = 0.1", "payload.time_s"),
    ("[sensors]\ndelay_s = 0.0005", "sensors.delay_s"),
    ("[sensors]\nnoise = 1", "sensors.noise"),
    ("[sensors]\nposition_sigma_m = nan", "sensors.position_sigma_m"),
])
def test_bad_world_tables_are_refused_naming_the_field(tmp_path, table, field):
    f = tmp_path / "s.toml"
    f.write_text(f'duration = 5.0\n[trajectory]\nname = "hover"\n{table}\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(f))
    assert f"field '{field}'" in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("table, field", [
    ('[[fault]]\nrotor = 1\ntype = "stuck"', "fault[0].speed_rad_s"),
    ('[[fault]]\nrotor = 1\ntype = "loss"', "fault[0].effectiveness"),
    ('[[fault]]\nrotor = 1\ntype = "dead"\neffectiveness = 0.5', "fault[0].effectiveness"),
    ('[[fault]]\nrotor = 1\ntype = "stuck"\nspeed_rad_s = 5000', "fault[0].speed_rad_s"),
    ("[payload]\ntime_s = 1\ninertia_kg_m2 = [-1, 0, 0]", "payload.inertia_kg_m2[0]"),
    ("[plant]\ndrag = false\n[wind]\nspeed_m_s = 3", "wind"),
])
def test_inconsistent_world_tables_are_refused(tmp_path, table, field):
    f = tmp_path / "s.toml"
    f.write_text(f'duration = 5.0\n[trajectory]\nname = "hover"\n{table}\n')
    with pytest.raises(ScenarioError) as e:
        load_scenario(str(f))
    assert f"field '{field}'" in str(e.value)


def test_dryden_axes_have_their_own_noise_and_high_altitude_is_held_at_1000_ft():
    a = dryden_series([1.0, 1.0, 1.0], [50.0, 50.0, 10.0], 5.0, 1000, 0.01,
                      np.random.default_rng(0))
    b = dryden_series([1.0, 1.0, 1.0], [80.0, 50.0, 10.0], 5.0, 1000, 0.01,
                      np.random.default_rng(0))
    assert not np.allclose(a[:, 0], b[:, 0]) and np.array_equal(a[:, 1:], b[:, 1:])
    w = Wind(speed_m_s=5.0, turbulence="moderate")
    assert np.allclose(w.dryden(2000.0)[0], w.dryden(1000 * 0.3048)[0])


def test_the_docs_example_world_loads_and_flies(tmp_path):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "world.md").read_text()
    f = tmp_path / "world.toml"
    f.write_text(re.search(r"```toml\n(.*?)```", text, re.DOTALL).group(1))
    sc = load_scenario(str(f))
    env = sc.environment
    assert env.wind.turbulence == "moderate" and env.faults[0].rotor == 2
    assert env.payload.mass_kg == -0.1 and env.sensors.delay_s == 0.005
    log = simulate(sc, "indi", profile="tuned")  # 60 s: through the gust, fault and drop
    assert not log.diverged
    e = np.linalg.norm(log.state[log.t > 5, :3] - log.pos_des[log.t > 5], axis=1)
    assert np.sqrt(np.mean(e ** 2)) < 0.05  # 1.6 cm measured (docs/world.md)
