"""The experiment matrix (analysis/matrix.py): consistent with the shipped stacks and scenarios,
and the one definition that experiments, claims and report use."""

from __future__ import annotations

from quadmrac.analysis import claims, experiments, matrix, report
from quadmrac.control.stacks import STACKS
from quadmrac.world.scenario import load_scenario, scenario_names


def test_controllers_are_known_stacks():
    assert set(matrix.CONTROLLERS) <= set(STACKS)
    assert len(set(matrix.CONTROLLERS)) == len(matrix.CONTROLLERS) == 4
    assert matrix.CONTROLLERS == matrix.BASELINES + matrix.NN_STACKS
    assert not set(matrix.BASELINES) & set(matrix.NN_STACKS)
    assert matrix.NN_STACKS == (matrix.OFFLINE, matrix.ONLINE)
    assert matrix.PROPOSED in matrix.NN_STACKS
    assert not any(STACKS[c].neural for c in matrix.BASELINES)
    assert all(STACKS[c].neural for c in matrix.NN_STACKS)


def test_scenarios_are_shipped():
    assert set(matrix.SCENARIOS) <= set(scenario_names())
    assert len(set(matrix.SCENARIOS)) == len(matrix.SCENARIOS) == 5
    assert matrix.SCENARIOS == matrix.NOMINAL_SCENARIOS + (matrix.MATCHED, matrix.FAST,
                                                           matrix.SLOW)
    for name in matrix.NOMINAL_SCENARIOS:
        sc = load_scenario(name)
        assert sc.uncertainty is None and sc.disturbance is None, name
    sc = load_scenario(matrix.MATCHED)
    assert sc.uncertainty is not None and sc.disturbance is None
    for name in (matrix.FAST, matrix.SLOW):
        sc = load_scenario(name)
        assert sc.uncertainty is None and sc.disturbance is not None, name


def test_paper_figures():
    nums = [f[0] for f in matrix.PAPER_FIGURES]
    assert nums == list(range(13, 27))
    assert all(f[1] in matrix.SCENARIOS for f in matrix.PAPER_FIGURES)
    assert {f[2] for f in matrix.PAPER_FIGURES} == {"path", "position", "quaternion",
                                                   "control", "error"}
    assert [f[1] for f in matrix.PAPER_FIGURES if f[2] == "error"] == [matrix.FAST, matrix.SLOW]


def test_one_definition():
    for name in ("SCENARIOS", "CONTROLLERS", "PROPOSED", "PAPER_FIGURES"):
        assert getattr(experiments, name) is getattr(matrix, name), name
    for name in ("SCENARIOS", "NOMINAL_SCENARIOS", "BASELINES", "NN_STACKS", "CONTROLLERS",
                 "FAST", "SLOW", "ONLINE", "OFFLINE"):
        assert getattr(claims, name) is getattr(matrix, name), name
    for name in ("SCENARIOS", "CONTROLLERS"):
        assert getattr(report, name) is getattr(matrix, name), name
