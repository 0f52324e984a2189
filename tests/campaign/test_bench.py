"""`quadmrac bench`: rows independent of workers and batches, after a SIGKILL and on an external
scheduler; paired draws (every stack flies the same noise and turbulence); the shipped suites
load; a worst flight's `fly` command re-flies its row; bad suites and a second run into the
same folder exit 2 in one line; bench.html in headless Chromium.

One small suite (lqr and mrac, four conditions with different sensor delays, 3 seeds, 4 s
helical flights scored from 1 s) is flown once with ``workers=1`` (in this process, no
cluster) as the reference.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pd = pytest.importorskip("pandas")
pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from tests.campaign.test_campaign import env, run_cli, scheduler  # noqa: E402,F401  (the fixture)

from quadmrac.campaign import bench as cbench  # noqa: E402
from quadmrac.campaign.spec import SpecError  # noqa: E402
from quadmrac.campaign.suite import flight_scenario, load_suite, refly_command, suite_names  # noqa: E402

SUITE = """\
name = "t-bench"
profile = "tuned"
stacks = ["lqr", "mrac"]
reference = "lqr"
trajectories = ["helical"]
seeds = 3
seed = 5
fail_rmse_m = 0.05

[durations]
helical = 6.0  # the tuned laws enter the helix from rest in about 2.5 s (control/prefilter.py): settled from 3 s

[conditions.ideal]
description = "calm"
metrics = {settle_s = 3.0}

[conditions.vio]
description = "noisy sensors, 20 ms late"
metrics = {settle_s = 3.0}
sensors = {position_sigma_m = 0.03, velocity_sigma_m_s = 0.05, attitude_sigma_rad = 0.0175, rate_sigma_rad_s = 0.01, delay_s = 0.02}

[conditions.windy]
description = "moderate turbulence"
metrics = {settle_s = 3.0}
wind = {speed_m_s = 3.0, direction_deg = 30.0, turbulence = "moderate"}

[conditions.late]
description = "5 ms late"
metrics = {settle_s = 3.0}
sensors = {delay_s = 0.005}
"""
TOTAL = 2 * (1 + 3 + 3 + 1)  # ideal and late draw nothing at random: one flight each


def write_suite(folder: Path, text: str = SUITE, name: str = "suite.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def rows(out) -> "pd.DataFrame":
    t = cbench.read_rows(out)
    assert t is not None
    df = t.to_pandas().drop(columns=["wall_s"])
    assert not df.duplicated(list(cbench.KEY)).any()
    return df.reset_index(drop=True)


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    d = tmp_path_factory.mktemp("bref")
    suite = write_suite(d)
    res = cbench.run(suite, d / "out", workers=1, progress=False)
    assert (res["flown"], res["done"], res["total"]) == (TOTAL, TOTAL, TOTAL)
    return {"suite": suite, "out": d / "out", "rows": rows(d / "out"), "res": res}


def test_reference_rows(ref):
    df = ref["rows"]
    assert len(df) == TOTAL
    assert sorted(set(df["condition"])) == ["ideal", "late", "vio", "windy"]
    assert (df["suite"] == "t-bench").all() and (df["trajectory"] == "helical").all()
    # paired: flight i of a condition has the same seed for both stacks, others differ
    seeds = df.pivot_table(index=["condition", "index"], columns="stack", values="seed")
    assert (seeds["lqr"] == seeds["mrac"]).all() and seeds["lqr"].nunique() == 8
    assert sorted(df.groupby("condition").size().items()) == [
        ("ideal", 2), ("late", 2), ("vio", 6), ("windy", 6)]
    for col in ("failed", "failure_reason", "saturation_cmd_fraction", "saturation_fraction",
                "rmse_position_settled_m", "control_energy_4", "diverged_reason"):
        assert col in df.columns
    fail = df["diverged"] | (df["rmse_position_settled_m"] > 0.05)
    assert list(df["failed"]) == list(fail)
    assert set(df.loc[df["failed"] & ~df["diverged"], "failure_reason"]) <= {
        "settled RMSE above 0.05 m"}
    assert (df.loc[~df["failed"], "failure_reason"] == "").all()
    # the conditions act: noisy sensors cost settled RMSE on the same seeds
    med = df.groupby(["condition", "stack"])["rmse_position_settled_m"].median()
    assert med["vio", "lqr"] > med["ideal", "lqr"]
    assert (df["saturation_cmd_fraction"].between(0, 1)).all()


def test_paired_draws_same_noise_and_turbulence_for_every_stack(ref):
    """Two stacks, the same condition and seed: the same sensor-noise sequence (the law that
    logs what it is given, test_environment.SEEN, on two constant-rotor outputs) and the same
    turbulence (the wind part of force_dist, -Cd v_wind, depends on the wind only)."""
    from tests.world.test_environment import SEEN

    from quadmrac import simulate
    from quadmrac.control.stacks import Stack

    suite = load_suite(ref["suite"])
    sc = flight_scenario(suite, "vio", "helical", 1)
    assert sc.seed == int(ref["rows"].query("condition == 'vio' and index == 1")["seed"].iloc[0])
    quiet = sc.with_(environment=type(sc.environment)(
        sensors=type(sc.environment.sensors)(0.03, 0.05, 0.0175, 0.01, 0.0)))
    a = simulate(quiet, SEEN, duration=1.0)
    # the same law with another rotor speed: another true state, the same noise
    faster = Stack("seen-2", dataclasses.replace(SEEN.position, build=_faster))
    b = simulate(quiet, faster, duration=1.0)
    assert not np.allclose(a.state[:, 2], b.state[:, 2])
    ea, eb = a.adaptive[:, :3] - a.state[:, :3], b.adaptive[:, :3] - b.state[:, :3]
    assert np.std(ea) == pytest.approx(0.03, rel=0.25)
    assert np.allclose(ea, eb, atol=1e-9)
    other = simulate(flight_scenario(suite, "vio", "helical", 2).with_(
        environment=quiet.environment), SEEN, duration=1.0)
    assert not np.allclose(other.adaptive[:, :3] - other.state[:, :3], ea)
    # turbulence: the same wind for lqr and mrac (their drag forces differ by Cd v only)
    w = flight_scenario(suite, "windy", "helical", 0)
    la, lb = simulate(w, "lqr", profile="tuned"), simulate(w, "mrac", profile="tuned")
    cd = np.array([w.params.Cdx, w.params.Cdy, w.params.Cdz])
    n = min(len(la.t), len(lb.t))
    wind_a = la.force_dist[:n] / cd
    wind_b = lb.force_dist[:n] / cd
    assert np.std(wind_a[:, 0]) > 0.3  # turbulent
    assert np.allclose(wind_a, wind_b, atol=1e-9)


def _faster(params, dt, x0, networks=None):
    from tests.world.test_environment import SEEN

    law = SEEN.position.build(params, dt, x0, networks)
    law.cfg[0] *= 1.01
    return law


def test_two_workers_and_batches_of_one_same_rows(ref, tmp_path):
    res = cbench.run(ref["suite"], tmp_path / "out", workers=2, batch_size=1, progress=False)
    assert res["flown"] == TOTAL
    assert len(list((tmp_path / "out" / cbench.PARTS).glob("part-*"))) == TOTAL
    pd.testing.assert_frame_equal(rows(tmp_path / "out"), ref["rows"], check_exact=True)


def test_sigkill_midway_then_rerun_same_rows(ref, tmp_path):
    from tests.campaign.test_campaign import wait_for_parts

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quadmrac.cli", "bench", str(ref["suite"]), "--out", str(out),
           "--workers", "1", "--batch-size", "1"]
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for_parts(out, 1, proc)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    kept = len(rows(out))
    assert 1 <= kept < TOTAL
    res = cbench.run(ref["suite"], out, workers=1, progress=False)
    assert res["flown"] == TOTAL - kept
    pd.testing.assert_frame_equal(rows(out), ref["rows"], check_exact=True)
    assert not list((out / cbench.PARTS).glob(".*"))


def test_external_scheduler_same_rows(ref, scheduler, tmp_path):  # noqa: F811
    res = cbench.run(ref["suite"], tmp_path / "out", scheduler=scheduler["address"],
                     batch_size=2, progress=False)
    assert res["flown"] == TOTAL
    pd.testing.assert_frame_equal(rows(tmp_path / "out"), ref["rows"], check_exact=True)


def test_results_and_page(ref):
    res = ref["res"]["results"]
    cells = {(c["condition"], c["stack"]): c for c in res["cells"]}
    assert len(cells) == 8 and res["reference"] == "lqr"
    df = ref["rows"]
    for (cond, stack), c in cells.items():
        sub = df[(df["condition"] == cond) & (df["stack"] == stack)]
        assert c["flights"] == (3 if cond in ("vio", "windy") else 1)
        assert c["failures"] == int(sub["failed"].sum())
        ok = sub.loc[~sub["diverged"], "rmse_position_settled_m"]
        assert c["median_settled_rmse_m"] == pytest.approx(float(ok.median()))
        if stack == "mrac":
            p = c["paired_vs_reference"]
            lq = df[(df["condition"] == cond) & (df["stack"] == "lqr")].set_index("index")
            mr = sub.set_index("index")
            d = (mr["rmse_position_settled_m"] - lq["rmse_position_settled_m"]).dropna()
            assert p["n"] == len(d) and p["median_m"] == pytest.approx(float(d.median()))
            if p["n"] >= 2:
                lo, hi = p["ci95_m"]
                assert lo <= p["median_m"] <= hi
            else:
                assert p["ci95_m"] is None
    state = json.loads((ref["out"] / cbench.STATE).read_text())
    assert state["progress"] == {"done": TOTAL, "total": TOTAL}
    assert state["results"]["cells"][0]["condition"] == "ideal"
    page = (ref["out"] / cbench.PAGE).read_text()
    for i in ('id="bench-table"', 'id="worst"', 'id="failures"'):
        assert i in page
    assert page.count('src="data:image/png;base64,') == 4  # a figure per condition
    assert "quadmrac fly --scenario" in page


def test_worst_flight_command_reflies_its_row(ref, tmp_path, capsys):
    from quadmrac.cli import main as cli_main

    df = ref["rows"]
    r = df[(df["condition"] == "vio") & (df["stack"] == "mrac")].iloc[2].to_dict()
    suite = load_suite(ref["suite"])
    cmd = shlex.split(refly_command(ref["out"], suite, r))
    assert cmd[:2] == ["quadmrac", "fly"]
    cmd[cmd.index("--out") + 1] = str(tmp_path / "re")
    try:
        cli_main(cmd[1:] + ["--no-figures"])
    except SystemExit as e:
        assert e.code in (0, None)
    m = json.loads((tmp_path / "re" / "metrics.json").read_text())
    for k in ("rmse_position_settled_m", "rmse_position_m", "saturation_cmd_fraction",
              "max_position_error_m"):
        assert m[k] == pytest.approx(r[k], rel=1e-12, abs=1e-15), k


def test_shipped_suites_load():
    assert suite_names() == ["quick", "robust"]
    robust = load_suite("robust")
    names = [c.name for c in robust.conditions]
    for n in ("ideal", "mocap", "rtk", "vio", "wind-light", "wind-moderate", "gust",
              "rotor-loss-20", "rotor-loss-30", "payload+30", "payload-30", "drop", "step-0.5",
              "step-1", "delay-20ms", "combined", "stress", "combined-vio", "stress-vio"):
        assert n in names
    assert len(robust.stacks) == 8 and robust.seeds == 10 and robust.profile == "tuned"
    cases = robust.cases()
    assert ("step-0.5" in [c.name for c, t in cases if t == "step"])
    assert len(cases) == 17 * 2 + 2
    sc, _ = robust.scenarios[("mocap", "main")]
    assert sc.environment is None and sc.duration == 30.0  # issue-18 sensors, not issue 12's
    assert (sc.sensing.preset, sc.sensing.estimator, sc.sensing.position.delay_s) == (
        "mocap", "ekf", 0.005)
    # issue 18's combined (rtk: "sensors between the two") and stress (its GNSS/VIO figures)
    sc, _ = robust.scenarios[("combined", "helical")]
    w = sc.environment.wind
    assert (sc.sensing.preset, w.speed_m_s, w.turbulence, w.gusts[0].amplitude_m_s) == (
        "rtk", 3.5, "light", 3.0)
    assert sc.environment.faults[0].effectiveness == 0.75
    assert sc.environment.payload.mass_kg == pytest.approx(0.25 * 0.468)
    sc, _ = robust.scenarios[("stress", "main")]
    w = sc.environment.wind
    assert (sc.sensing.position.sigma_m, sc.sensing.position.drift_m_sqrt_s,
            sc.sensing.position.delay_s) == ((0.03,) * 3, 0.0, 0.02)
    assert (w.speed_m_s, w.turbulence, w.gusts[0].amplitude_m_s) == (5.0, "moderate", 4.0)
    assert sc.environment.faults[0].effectiveness == 0.7
    assert sc.environment.payload.mass_kg == pytest.approx(0.25 * 0.468)
    sc, _ = robust.scenarios[("stress-vio", "main")]
    assert sc.sensing.position.drift_m_sqrt_s == 0.005
    sc, _ = robust.scenarios[("step-0.5", "step")]
    assert sc.trajectory.name == "step" and sc.duration == 10.0
    quick = load_suite("quick")
    assert quick.total <= 100 and quick.trajectories == ("helical",)
    two = load_suite("quick", stacks=["se3"], seeds=2)
    assert [two.seeds_for(c.name, t) for c, t in two.cases()] == [1, 2, 2, 1, 1]
    assert two.total == 7


def test_a_user_suite_adds_conditions(tmp_path):
    p = write_suite(tmp_path, 'name = "mine"\nextends = "quick"\n[conditions.hot]\n'
                    'plant = {m = 0.5}\n')
    s = load_suite(p)
    assert [c.name for c in s.conditions][-1] == "hot"
    assert len(s.conditions) == len(load_suite("quick").conditions) + 1


BAD = [
    (SUITE.replace('"mrac"]', '"nope"]'), "field 'stacks': unknown controller 'nope'"),
    (SUITE.replace("seeds = 3", "seeds = 0"), "field 'seeds': must be an integer in [1,"),
    (SUITE.replace("seed = 5", "seed = 5\nwhat = 1"), "field 'what': unknown key"),
    (SUITE.replace("delay_s = 0.005", "delay_s = 0.0005"), "field 'conditions.late': on helical: sensors.delay_s"),
    (SUITE.replace("delay_s = 0.005", "delay_s = 1e7"), "field 'conditions.late': a batch of"),
    (SUITE.replace("helical = 6.0", "helical = 1e9"), "GiB of arrays"),
    (SUITE.replace('turbulence = "moderate"', 'turbulence = "hurricane"'), "wind.turbulence"),
    (SUITE.replace('["helical"]', '["nowhere"]'), "field 'trajectories':"),
    (SUITE.replace("fail_rmse_m = 0.05", "fail_rmse_m = -1"), "field 'fail_rmse_m'"),
    ("name = [", "TOML syntax error"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_suite_exits_2_with_one_line(tmp_path, capsys, text, message):
    p = write_suite(tmp_path, text)
    code, err = run_cli(["bench", str(p), "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("quadmrac: error: "), err
    assert message in err, err
    assert not (tmp_path / "out").exists()


def test_bad_options_and_a_second_run_refused(ref, tmp_path, capsys):
    from quadmrac.campaign.engine import folder_lock

    for args, msg in ((["--seeds", "0"], "--seeds: must be an integer in [1,"),
                      (["--stacks", "lqr,nope"], "--stacks: unknown controller 'nope'"),
                      (["--workers", "0"], "--workers must be an integer >= 1"),
                      (["nowhere-suite"], "unknown suite; shipped suites: quick, robust")):
        suite = [] if args == ["nowhere-suite"] else [str(ref["suite"])]
        code, err = run_cli(["bench", *suite, "--out", str(tmp_path / "o"),
                             *(a for a in args if a != "nowhere-suite"),
                             *(["nowhere-suite"] if not suite else [])], capsys)
        assert (code, err.count("\n")) == (2, 1) and msg in err, err
    assert not (tmp_path / "o").exists()
    # another run holds the folder: refused in one line, nothing touched
    busy = tmp_path / "busy"
    with folder_lock(busy, "bench"):
        code, err = run_cli(["bench", str(ref["suite"]), "--out", str(busy)], capsys)
        assert code == 2 and "another bench is running into this folder" in err
        assert [p.name for p in busy.iterdir()] == [".lock"]
    assert not busy.exists()  # the lock's folder, made for it, is gone again
    # another suite into a finished folder: refused
    other = write_suite(tmp_path, SUITE.replace("seeds = 3", "seeds = 4"), "other.toml")
    code, err = run_cli(["bench", str(other), "--out", str(ref["out"])], capsys)
    assert code == 2 and "another suite or options" in err and "seeds" in err


def test_a_finished_bench_reruns_nothing(ref):
    res = cbench.run(ref["suite"], ref["out"], workers=1, progress=False)
    assert res["flown"] == 0 and res["done"] == TOTAL


def test_page_in_headless_chromium(ref, tmp_path):
    import matplotlib.image as mpimg

    from tests.analysis.test_report import chromium, open_in_chromium

    exe = chromium()
    got = open_in_chromium(exe, ref["out"] / cbench.PAGE, tmp_path, "bench")
    img = mpimg.imread(got["shot"])[..., :3]
    assert img.std() > 0.01 and not np.all(img > 0.99)
    dom = got["dom"]
    for i in ('id="bench-table"', 'id="worst"', 'id="conditions"'):
        assert i in dom
    assert got["console"] == []
    assert [(i, u) for i, u in got["requests"] if not u.startswith(("file:", "data:"))] == []


def test_failure_rule():
    base = {"diverged": False, "diverged_reason": "", "rmse_position_settled_m": 0.2}
    assert cbench.failure(base, 0.5) == ""
    assert cbench.failure({**base, "rmse_position_settled_m": 0.7}, 0.5) == \
        "settled RMSE above 0.5 m"
    assert cbench.failure({**base, "diverged": True, "diverged_reason": "runaway"}, 0.5) == \
        "diverged: runaway"
    assert "no settled window" in cbench.failure({**base, "rmse_position_settled_m": math.nan},
                                                 0.5)
    with pytest.raises(SpecError):
        load_suite("no-such-suite")


@pytest.mark.parametrize("sig, workers", [("SIGINT", "2"), ("SIGTERM", "2"), ("SIGINT", "1")])
def test_ctrl_c_or_sigterm_one_line_and_the_cluster_ends(ref, tmp_path, sig, workers):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) or SIGTERM to the
    command: exit 130, one line, no KeyboardInterrupt traceback from the workers, no process
    of the group left (the workers, their server); the rerun finishes with the same rows.
    With 1 worker (no cluster) the interrupt lands between two batches."""
    import time

    from tests.campaign.test_campaign import wait_for_parts

    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quadmrac.cli", "bench", str(ref["suite"]), "--out", str(out),
           "--workers", workers, "--batch-size", "1", "--seeds", "12"]  # long enough
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        wait_for_parts(out, 1, proc)
        if sig == "SIGINT":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        err = err.decode()
        assert proc.returncode == 130, err
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
        assert err.rstrip().splitlines()[-1].startswith("quadmrac: interrupted;"), err
        end = time.monotonic() + 20
        while True:  # the workers end with the cluster
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                break
            assert time.monotonic() < end, "processes of the bench still running"
            time.sleep(0.1)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert 1 <= len(rows(out)) < 2 * (1 + 12 + 12 + 1), "interrupted before the end"
    res = cbench.run(ref["suite"], out, workers=1, seeds=12, progress=False)
    assert res["done"] == res["total"] == 2 * (1 + 12 + 12 + 1)
    # seed indices 0-2 are the reference's flights (a seed depends on its index only)
    got = rows(out)
    got = got[got["index"] < 3].reset_index(drop=True)
    pd.testing.assert_frame_equal(got, ref["rows"], check_exact=True)


def test_report_section_for_reproduce(ref, tmp_path):
    from quadmrac.campaign.bench import report_section

    html = report_section(tmp_path / "bench-quick", workers=1, suite_src=str(ref["suite"]))
    assert html.startswith('<section id="bench-quick">') and html.endswith("</section>")
    assert html.count("<tr>") == 1 + 4 and "lqr" in html and "windy" in html
    md = (tmp_path / "bench-quick.md").read_text()
    assert "| condition | trajectory | lqr | mrac |" in md and md.count("| helical |") == 4
    assert (tmp_path / "bench-quick" / "bench.html").is_file()


def test_an_out_that_cannot_be_written_is_refused_in_one_line(ref, tmp_path, capsys):
    f = tmp_path / "a-file"
    f.write_text("x")
    for out in (f / "sub", tmp_path / ("n" * 300)):
        code, err = run_cli(["bench", str(ref["suite"]), "--out", str(out)], capsys)
        assert (code, err.count("\n")) == (2, 1) and "cannot write there" in err, err
