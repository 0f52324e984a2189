"""Issue 18: the NN-MRAC stacks within 1.2x of tuned mrac in every condition, the raw steps
included (docs/bench.md, "The steps: NN-MRAC against mrac"). A step is deterministic: one
flight each of the robust suite's step-0.5 (its worst cell: 1.52-1.59x before the networks'
learnt change was made zero at rest)."""

from __future__ import annotations

from pathlib import Path

import pytest

from quadmrac.analysis.metrics import flight_metrics
from quadmrac.sim.simulate import simulate
from quadmrac.world.scenario import load_scenario

STEP = Path(__file__).resolve().parents[1] / "data" / "step-0.5.toml"


@pytest.fixture(scope="module")
def rmse():
    return {s: flight_metrics(simulate(load_scenario(str(STEP)), s, profile="tuned"))
            ["rmse_position_settled_m"] for s in ("mrac", "nnmrac-offline", "nnmrac-online")}


@pytest.mark.slow
def test_offline_nnmrac_settles_the_step_within_1_2x_of_mrac(rmse):
    assert 0.5e-4 < rmse["mrac"] < 1.5e-4  # the settled tail of mrac's bias adaptation, ~0.09 mm
    assert rmse["nnmrac-offline"] <= 1.2 * rmse["mrac"]  # 1.08x (1.52x before)


@pytest.mark.slow
def test_online_nnmrac_settles_the_step_within_1_2x_of_mrac(rmse):
    assert rmse["nnmrac-online"] <= 1.2 * rmse["mrac"]  # 1.08x (1.59x before)
