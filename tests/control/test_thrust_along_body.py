"""The tuned position laws' thrust along the measured body axis (issue 18, payload-30 /
delay-20ms on the helix; control/conversion.thrust_along_body, docs/paper-map.md): U1 (n_d . b3)
against an independent SciPy rotation, and the +-60 deg limit cycle it removes."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadmrac.control.conversion import ALONG_BODY_FLOOR, thrust_along_body
from quadmrac.sim.simulate import simulate
from quadmrac.world.scenario import load_scenario


def _body_z(q):
    """Third column of R(q) for q = [q0, q1, q2, q3] (scalar first), by SciPy."""
    return Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()[:, 2]


def test_thrust_along_body_is_the_commanded_force_on_the_measured_axis():
    rng = np.random.default_rng(1)
    x = np.zeros(13)
    for _ in range(200):
        qd = rng.normal(size=4)
        qd /= np.linalg.norm(qd)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x[6:10] = q
        u1 = rng.uniform(0.5, 10.0)
        c = float(_body_z(qd) @ _body_z(q))
        got = thrust_along_body(u1, qd, x, 10.46)
        assert got == pytest.approx(u1 * max(c, ALONG_BODY_FLOOR), rel=1e-12, abs=1e-14)
        # no budget (the paper's cfg and the pre-issue-18 teacher): U1 as it is
        assert thrust_along_body(u1, qd, x, 0.0) == u1
    # level vehicle, q_d tilted 60 deg about x: half the thrust (its vertical part)
    qd = np.array([np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0, 0.0])
    x[6:10] = [1.0, 0.0, 0.0, 0.0]
    assert thrust_along_body(4.0, qd, x, 10.46) == pytest.approx(2.0, rel=1e-12)


def _scenario(tmp_path, name, extra):
    text = (f'name = "{name}"\nduration = 20.0\nseed = 0\n[trajectory]\nname = "helical"\n'
            'yaw = -0.5\n[plant]\nmodel = "paper"\ndt = 0.001\n[rates]\n'
            'position_rate_hz = 100\nattitude_rate_hz = 200\nlog_rate_hz = 50\n' + extra)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_scenario(str(path))


def _settled(log):
    e = log.state[:, :3] - log.pos_des
    m = log.t >= log.settle_s
    w = log.rotor_speeds[m]
    at_limit = np.mean(((w < 1.0) | (w > log.w_max - 1.0)).any(axis=1))
    return float(np.sqrt(np.mean(np.sum(e[m] ** 2, axis=1)))), float(at_limit)


# (stack, scenario table, settled RMSE [m] measured now, and before issue 18's mends): the
# issue 17 suite's payload-30 (30 % lighter than the laws assume) and delay-20ms cells; lqr
# since the thrust along the body axis, the MRAC family since the prefilter's start at the
# vehicle (tuned.PREFILTER_FROM_VEHICLE, with the attitude-lag lead)
PAYLOAD_30 = '[payload]\ntime_s = 0.0\nmass_kg = -0.1404\n'
DELAY_20 = '[sensors]\ndelay_s = 0.02\n'
CASES = [("lqr", PAYLOAD_30, 0.0821, 0.431),
         ("mrac", PAYLOAD_30, 0.0207, 0.337),
         ("mrac", DELAY_20, 0.0301, 0.370),
         ("nnmrac-offline", DELAY_20, 0.0301, 0.432),
         ("nnmrac-lyap", DELAY_20, 0.0304, 0.423)]
IDS = [f"{c[0]}-{'payload-30' if c[1] is PAYLOAD_30 else 'delay-20ms'}" for c in CASES]


@pytest.mark.slow
@pytest.mark.parametrize("stack,extra,after,before", CASES, ids=IDS)
def test_the_helix_start_no_longer_locks_into_the_tilt_limit_cycle(tmp_path, stack, extra,
                                                                   after, before):
    """Before: from the helix start the cascade swung between the +-60 deg tilt limits to the
    end (rotors at a limit in ~50 % of the settled samples, 37-43 cm); now it settles."""
    rmse, at_limit = _settled(simulate(_scenario(tmp_path, "c", extra), stack, profile="tuned"))
    assert at_limit == 0.0
    assert rmse == pytest.approx(after, rel=0.05)
    assert rmse < 0.25 * before
