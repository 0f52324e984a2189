"""The experiment matrix (analysis/experiment_matrix.py): consistent with the shipped stacks and scenarios,
and the one definition that experiments, claims and report use."""

from __future__ import annotations

from quadmrac.analysis import claims, experiments, report
from quadmrac.analysis import experiment_matrix as matrix
from quadmrac.control import stacks as st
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
    for name in ("SCENARIOS", "CONTROLLERS", "PROPOSED", "PAPER_FIGURES", "PROFILES",
                 "REFERENCE", "matrix_jobs", "controllers_for", "missing_for"):
        assert getattr(experiments, name) is getattr(matrix, name), name
    for name in ("SCENARIOS", "NOMINAL_SCENARIOS", "BASELINES", "NN_STACKS", "CONTROLLERS",
                 "FAST", "SLOW", "ONLINE", "OFFLINE"):
        assert getattr(claims, name) is getattr(matrix, name), name
    for name in ("SCENARIOS", "CONTROLLERS", "PROFILES", "REFERENCE"):
        assert getattr(report, name) is getattr(matrix, name), name


# ----- profiles (issue 10) -------------------------------------------------------------------
def _tuned_has(monkeypatch, *names):
    fake = {n: STACKS[n] for n in names}
    monkeypatch.setitem(st.STACKS_BY_PROFILE, "tuned", fake)


def test_profiles_and_reference():
    assert matrix.PROFILES == st.PROFILES
    assert matrix.REFERENCE in st.STACKS_BY_PROFILE[matrix.REFERENCE_PROFILE]
    assert all(matrix.REFERENCE in st.STACKS_BY_PROFILE[p] for p in matrix.PROFILES)
    assert matrix.REFERENCE not in matrix.CONTROLLERS
    assert matrix.controllers_for("paper") == matrix.CONTROLLERS
    assert matrix.missing_for("paper") == ()
    # the tuned profile has its baselines; whatever else it has, is flown
    tuned = matrix.controllers_for("tuned")
    assert set(matrix.BASELINES) <= set(tuned)
    assert set(tuned) | set(matrix.missing_for("tuned")) == set(matrix.CONTROLLERS)


def test_matrix_jobs_follow_the_stack_table(monkeypatch):
    _tuned_has(monkeypatch, "lqr", "mrac", "se3")
    jobs = matrix.matrix_jobs()
    n = len(matrix.SCENARIOS)
    assert len(jobs) == n * (4 + 2 + 1) == 35
    assert jobs[:4 * n] == [(s, c, "paper") for s in matrix.SCENARIOS for c in matrix.CONTROLLERS]
    assert jobs[4 * n:6 * n] == [(s, c, "tuned") for s in matrix.SCENARIOS for c in ("lqr", "mrac")]
    assert jobs[6 * n:] == [(s, "se3", "paper") for s in matrix.SCENARIOS]
    assert matrix.missing_for("tuned") == matrix.NN_STACKS
    assert matrix.figure_controller("tuned") == "mrac"
    assert matrix.figure_controller("paper") == matrix.PROPOSED
    # the tuned NN stacks appear: picked up at run time
    _tuned_has(monkeypatch, *matrix.CONTROLLERS, "se3")
    assert len(matrix.matrix_jobs()) == n * (4 + 4 + 1)
    assert matrix.figure_controller("tuned") == matrix.PROPOSED
    assert matrix.matrix_jobs(reference=False, profiles=("tuned",)) == [
        (s, c, "tuned") for s in matrix.SCENARIOS for c in matrix.CONTROLLERS]


def test_figure_specs_both_profiles(monkeypatch, tmp_path):
    _tuned_has(monkeypatch, "lqr", "mrac", "se3")
    logs = dict.fromkeys(matrix.matrix_jobs())
    specs = experiments.figure_specs(logs, tmp_path)
    names = [sp[3].name for sp in specs]
    n = len(matrix.SCENARIOS)
    assert len(specs) == 2 * (len(matrix.PAPER_FIGURES) + 3 * n)
    assert len(set(names)) == len(names)
    by_name = {sp[3].name: sp for sp in specs}
    # figs 13-24: the proposed controller in paper, the tuned mrac (said so) in tuned
    assert by_name["fig13_helical_path.png"][0] == [("helical", matrix.PROPOSED, "paper")]
    sel, _, _, _, caption = by_name["tuned_fig13_helical_path.png"]
    assert sel == [("helical", "mrac", "tuned")]
    assert "tuned mrac" in caption and "no nnmrac-online yet" in caption
    # figs 25-26: every stack of the profile; comparison figures add the se3 reference
    assert by_name["fig25_main-unmatched-fast_error.png"][0] == [
        (matrix.FAST, c, "paper") for c in matrix.CONTROLLERS]
    assert by_name["tuned_fig25_main-unmatched-fast_error.png"][0] == [
        (matrix.FAST, c, "tuned") for c in ("lqr", "mrac")]
    sel, _, _, _, caption = by_name["tuned_cmp_main_position.png"]
    assert sel[-1] == ("main", "se3", "paper") and "se3 (reference)" in caption
    assert "se3 (reference)" in by_name["cmp_main_position.png"][4]


def test_warm_up_flies_every_stack_of_the_matrix(monkeypatch):
    import quadmrac.sim.simulate as sim

    flown = []
    monkeypatch.setattr(sim, "simulate", lambda sc, c, duration=None, weights=None,
                        profile="paper": flown.append((c, profile, duration)))
    experiments.warm_up()
    want = list(dict.fromkeys((c, p) for _, c, p in matrix.matrix_jobs()))
    assert [(c, p) for c, p, _ in flown] == want
    assert ("se3", "paper") in want and ("mrac", "tuned") in want
    assert all(d == 0.1 for _, _, d in flown)


def test_compile_order_one_pair_per_compiled_loop_neural_first():
    from quadmrac.control.stacks import get_stack
    from quadmrac.sim.loop import law_functions

    stacks = list(dict.fromkeys((c, p) for _, c, p in matrix.matrix_jobs()))
    order = experiments.compile_order(stacks)
    loops = set()
    for c, p in stacks:
        st = get_stack(c, p)
        fns = law_functions(st.position, st.attitude)
        loops.add(tuple(fns[k] for k in sorted(fns)))
    assert len(order) == len(loops) < len(stacks)  # lqr paper and tuned fly one loop
    assert set(order) <= set(stacks)
    neural = [s[0].startswith("nnmrac") for s in order]
    assert neural == sorted(neural, reverse=True) and neural[0]
