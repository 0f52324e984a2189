"""Saturation-aware control (issue 18 item 3): thrust first in the conversion, pseudo-control
hedging of the tuned MRAC reference models, and raw reference steps that settle without a
limit cycle (tests/data/step-*.toml)."""

import sys
from pathlib import Path

import numpy as np
import pytest

from quadmrac.control import hedging as H
from quadmrac.control import mrac, tuned
from quadmrac.control.conversion import convert_limited, convert_thrust_first
from quadmrac.control.law import CMD_LIMITED, CMD_QD, CMD_U1, CMD_UACH, CMD_WIDTH
from quadmrac.model.params import QuadrotorParams
from quadmrac.model.plant import hover_state
from quadmrac.sim.simulate import simulate
from quadmrac.world.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
from saturation_steps import step_metrics  # noqa: E402

P = QuadrotorParams()
PA = P.to_array()
MG = P.m * P.g
DATA = Path(__file__).parents[1] / "data"


def test_thrust_first_keeps_the_vertical_force_and_gives_the_rest_to_tilt():
    budget = tuned.thrust_budget(P)  # 0.8 x 13.07 N
    tan60 = np.tan(np.radians(60.0))
    q = np.empty(4)
    # a climb (Uz = 5 N) with a large lateral demand, out of ground effect (z = 5 m)
    uv = np.array([20.0, 0.0, 5.0])
    u1 = convert_thrust_first(uv, 0.0, 5.0, PA, q, tan60, budget)
    fz = 5.0 + MG  # 9.59 N < budget: kept
    h = np.sqrt(budget ** 2 - fz ** 2)  # 4.2 N left for the tilt (< tan 60 fz)
    assert u1 == pytest.approx(budget, rel=1e-12)
    nz = q[0] ** 2 - q[1] ** 2 - q[2] ** 2 + q[3] ** 2  # R(q_d) e_z . e_z
    nx = 2 * (q[1] * q[3] + q[0] * q[2])
    assert u1 * nz == pytest.approx(fz, rel=1e-12)
    assert u1 * nx == pytest.approx(h, rel=1e-12)
    # the 60 deg limit alone gives the whole 20 N lateral (tan 60 fz = 16.6 N): 19 N of thrust
    u1_tilt = convert_limited(uv, 0.0, 5.0, PA, q, tan60)
    assert u1_tilt == pytest.approx(np.hypot(tan60 * fz, fz), rel=1e-12)
    # a vertical demand past the budget: all of it vertical
    u1 = convert_thrust_first(np.array([1.0, 0.0, 20.0]), 0.0, 5.0, PA, q, tan60, budget)
    assert u1 == pytest.approx(budget, rel=1e-12) and q[1] == q[2] == 0.0
    # no budget (the paper's cfg): convert_limited bit for bit
    rng = np.random.default_rng(0)
    q2 = np.empty(4)
    for _ in range(50):
        uv = rng.normal(0, 5, 3)
        z = rng.uniform(0.1, 2.0)
        a = convert_thrust_first(uv, 0.3, z, PA, q, 0.7, 0.0)
        b = convert_limited(uv, 0.3, z, PA, q2, 0.7)
        assert a == b and np.array_equal(q, q2)


def _attitude_law(hedging: bool):
    old = H.HEDGING
    H.HEDGING = hedging
    try:
        return mrac.build_attitude_tuned(P, 0.005, hover_state((0, 0, 1)))
    finally:
        H.HEDGING = old


@pytest.mark.parametrize("hedging", [True, False])
def test_hedged_attitude_model_stays_with_a_plant_the_limits_hold(hedging):
    """The plant is held at rest (identity) and the rotors make none of the demanded moments:
    the hedged reference model stays with the plant (eq. 27 with the matched gain k1 = 2 J wn^2:
    the moment the limits remove is exactly what would drive the model), so the adaptation sees
    no error; without hedging the model runs to the command."""
    law = _attitude_law(hedging)
    x = hover_state((0, 0, 1))
    cmd = np.zeros(CMD_WIDTH)
    q_d = np.array([np.cos(0.2), np.sin(0.2), 0.0, 0.0])  # 23 deg of roll asked
    cmd[CMD_U1], cmd[CMD_QD:CMD_QD + 4] = MG, q_d
    cmd[CMD_UACH] = MG  # achieved: the thrust, none of the moments
    cmd[CMD_LIMITED] = 1.0
    out = np.zeros(4)
    adaptive0 = law.state[mrac.S_KR:mrac.S_KR + 3].copy()
    refs = []
    for _ in range(200):  # 1 s at 200 Hz
        mrac.attitude_tick(law, x, cmd, out)
        refs.append(law.state[mrac.N_AX_STATE])
    assert out[1] > 0  # it does ask for a roll moment
    if hedging:
        assert np.max(np.abs(refs[1:])) < 1e-12  # vs q_d1 = 0.199
        # no model-following error, so no adaptation (round-off: 2e-16)
        np.testing.assert_allclose(law.state[mrac.S_KR:mrac.S_KR + 3], adaptive0, atol=1e-12)
    else:
        assert refs[-1] == pytest.approx(q_d[1], rel=1e-3)


def _step(stack, amplitude):
    log = simulate(load_scenario(str(DATA / f"step-{amplitude}.toml")), stack, profile="tuned")
    return step_metrics(log, float(amplitude))


@pytest.mark.parametrize("amplitude", ["0.5", "1"])
@pytest.mark.parametrize("stack", ["lqr", "mrac", "nnmrac-offline", "nnmrac-online",
                                   "nnmrac-lyap"])
def test_tuned_raw_steps_settle_without_a_limit_cycle(stack, amplitude):
    """The reference prefilter (control/prefilter.py) turns the raw step into a move at
    <= 1 m/s and <= 2 m/s^2: measured (benchmarks/saturation_steps.py) no overshoot
    (<= 0.03 % below the goal), 0.005-0.03 cm settled, no rotor at a limit."""
    m = _step(stack, amplitude)
    assert not m["diverged"]
    assert m["overshoot_pct"] <= 1.0
    assert m["limit_after_2s"] == 0.0  # no rotor at a limit from 2 s after the step
    assert m["settled_cm"] < 0.1 and m["p2p_last4s_cm"] < 0.1


# main-matched's settled RMSE [cm], tuned profile: with the prefilter (measured 2026-12-19,
# benchmarks/saturation_steps.py's flights) and with the 0.2 m position-error limit it
# replaces (69.8 / 12.8 / 67.5 / 79.2 / 14.6: the drag grows the error past 0.2 m)
MAIN_MATCHED_CM = {"lqr": 19.32, "mrac": 11.92, "nnmrac-offline": 12.07, "nnmrac-online": 12.23,
                   "nnmrac-lyap": 12.67}


@pytest.mark.slow
@pytest.mark.parametrize("stack", sorted(MAIN_MATCHED_CM))
def test_the_prefilter_leaves_a_slowly_growing_error_to_the_laws(stack):
    """main-matched (drag to 13 Cd0 over 124 s): the prefilter sees only the path, so the laws
    act on all of the error (the 0.2 m limit cost lqr 19 -> 70 cm, the NN stacks 12 -> 68-79)."""
    from quadmrac.analysis.metrics import flight_metrics

    m = flight_metrics(simulate(load_scenario("main-matched"), stack, profile="tuned"))
    assert not m["diverged"]
    assert 100 * m["rmse_position_settled_m"] == pytest.approx(MAIN_MATCHED_CM[stack], rel=0.02)
