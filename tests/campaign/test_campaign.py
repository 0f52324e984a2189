"""`quadmrac campaign`: rows independent of workers and batches, resume after a SIGKILL, a
killed worker loses nothing, an external scheduler gives the same rows, bad specs, --only,
and summary.html in headless Chromium (skipped without chromium outside CI, as in
tests/analysis/test_report.py).

One small campaign (2 controllers x 8 flights of 6 s, two varied values; the grid's last
rotational-drag rate flips every vehicle over) is flown once with ``workers=1`` (in this
process, no cluster) as the reference; every other run of it must give the same rows (all
columns but the wall time, rows sorted by controller and index).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pd = pytest.importorskip("pandas")
pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from quadmrac.campaign import run as crun  # noqa: E402
from quadmrac.campaign.spec import flight, load_spec  # noqa: E402
from quadmrac.cli import main as cli_main  # noqa: E402

pytestmark = pytest.mark.slow  # Dask clusters and whole campaigns

SRC = str(Path(__file__).resolve().parents[2] / "src")
SPEC = """\
name = "t-small"
scenario = "helical"
controllers = ["lqr", "mrac"]
flights = 8
duration = 6.0
seed = 7
[vary]
"plant.m" = [0.42, 0.52]
"uncertainty.rot_drag_rate" = [0.0, 0.02, 50.0]
"""
TOTAL = 16


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = SRC + os.pathsep + e.get("PYTHONPATH", "")
    e["NUMBA_NUM_THREADS"] = "1"
    return e


def write_spec(folder: Path, text: str = SPEC, name: str = "spec.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(text, encoding="utf-8")
    return p


def rows(out) -> "pd.DataFrame":
    """The campaign's rows, sorted, without the wall-time columns."""
    t = crun.read_flights(out)
    assert t is not None
    df = t.to_pandas().drop(columns=list(crun.WALL_COLUMNS))
    assert not df.duplicated(["controller", "index"]).any()
    return df.reset_index(drop=True)


def n_parts(out) -> int:
    d = Path(out) / crun.PARTS
    return len([p for p in d.iterdir() if p.name.startswith("part-")]) if d.is_dir() else 0


def wait_for_parts(out, n: int, proc=None, timeout: float = 240.0) -> None:
    end = time.monotonic() + timeout
    while n_parts(out) < n:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the campaign ended (rc {proc.returncode}) before {n} parts")
        assert time.monotonic() < end, "no part appeared in time"
        time.sleep(0.005)


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """The reference run: 1 worker (here, no cluster), default batch size."""
    d = tmp_path_factory.mktemp("ref")
    spec = write_spec(d)
    res = crun.run(spec, d / "out", workers=1, progress=False)
    assert res == {**res, "flown": TOTAL, "done": TOTAL, "total": TOTAL}
    return {"spec": spec, "out": d / "out", "rows": rows(d / "out")}


# ----- the rows ------------------------------------------------------------------------------
def test_reference_rows(ref):
    df = ref["rows"]
    assert len(df) == TOTAL
    assert list(df["controller"]) == ["lqr"] * 8 + ["mrac"] * 8
    assert list(df["index"]) == list(range(8)) * 2
    assert df["plant.m"].between(0.42, 0.52).all() and df["plant.m"].nunique() == TOTAL
    # grid: index % 3 -> 0.0, 0.02, 50.0
    assert list(df["uncertainty.rot_drag_rate"]) == [0.0, 0.02, 50.0, 0.0, 0.02, 50.0, 0.0, 0.02] * 2
    # a diverging flight is a row: diverged, why and when; no settled window
    flip = df["uncertainty.rot_drag_rate"] == 50.0
    assert list(df["diverged"]) == list(flip) and flip.sum() == 4
    assert (df.loc[flip, "diverged_reason"] == "attitude flip (body z below the horizon)").all()
    assert df.loc[flip, "diverged_time_s"].between(0.5, 2.0).all()
    assert df.loc[flip, "rmse_position_settled_m"].isna().all()
    assert (df.loc[~flip, "diverged_reason"] == "").all() and (df.loc[~flip, "flown_s"] == 6.0).all()
    assert df["seed"].nunique() == TOTAL and (df["seed"] >= 0).all()
    for col in ("rmse_position_settled_m", "rmse_xyz_m_x", "control_energy_4", "diverged",
                "diverged_reason", "saturation_fraction", "scenario", "profile"):
        assert col in df.columns
    assert (df["profile"] == "tuned").all() and (df["scenario"] == "helical").all()
    # the flight's values are those the spec gives it, wherever it was flown
    spec = load_spec(ref["spec"])
    for _, r in df.iterrows():
        f = flight(spec, r["controller"], int(r["index"]))
        assert (r["seed"], r["plant.m"]) == (f.seed, f.values["plant.m"])
    # every vehicle has its mass: the metrics differ between flights
    assert df["rmse_position_m"].nunique() == TOTAL
    state = json.loads((ref["out"] / crun.STATE).read_text())
    assert state["progress"] == {"done": TOTAL, "total": TOTAL}
    assert state["spec"]["vary"]["plant.m"] == {"uniform": [0.42, 0.52]}
    assert {"quadmrac", "numpy", "numba", "dask"} <= set(state["versions"])


def test_seeds_depend_only_on_campaign_seed_controller_and_index(tmp_path):
    a = load_spec(write_spec(tmp_path, SPEC, "a.toml"))
    more = SPEC.replace('["lqr", "mrac"]', '["se3", "mrac"]').replace("flights = 8",
                                                                      "flights = 50")
    b = load_spec(write_spec(tmp_path, more, "b.toml"))
    assert flight(a, "mrac", 5) == flight(b, "mrac", 5)
    assert flight(a, "mrac", 5) != flight(a, "lqr", 5)
    other = load_spec(write_spec(tmp_path, SPEC.replace("seed = 7", "seed = 8"), "c.toml"))
    assert flight(other, "mrac", 5).seed != flight(a, "mrac", 5).seed


def test_two_workers_and_other_batches_same_rows(ref, tmp_path):
    res = crun.run(ref["spec"], tmp_path / "out", workers=2, batch_size=3, progress=False)
    assert res["flown"] == TOTAL
    names = sorted(p.name for p in (tmp_path / "out" / crun.PARTS).iterdir())
    assert "part-lqr-0-2.parquet" in names and "part-mrac-6-7.parquet" in names
    assert len(names) == 6  # 3 + 3 + 2 per controller
    pd.testing.assert_frame_equal(rows(tmp_path / "out"), ref["rows"], check_exact=True)


def test_each_loop_compiles_once_whatever_the_workers(tmp_path):
    """On an empty Numba cache, 2 local workers and 4 batches of lqr: one worker compiles the
    loop and another the laws (the simulator's 'compiling' lines once each, after the
    campaign's own line naming the stack), and the flights load them from the cache; the next
    run compiles nothing and says nothing."""
    spec = write_spec(tmp_path, SPEC.replace('["lqr", "mrac"]', '["lqr"]')
                      .replace("flights = 8", "flights = 4"))
    e = {**env(), "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    errs = []
    for out in ("cold", "warm"):
        p = subprocess.run([sys.executable, "-m", "quadmrac.cli", "campaign", str(spec),
                            "--out", str(tmp_path / out), "--workers", "2", "--batch-size",
                            "1"], env=e, capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, p.stderr
        errs.append(p.stderr)
    cold, warm = errs
    assert cold.count("compiling the flight loop") == 1, cold
    assert cold.count("the laws 'lqr', 'lqr-att'") == 1, cold
    assert ("quadmrac: compiling the flights of 1 stack (lqr; without sensors) on 2 workers, "
            "first time only") in cold.splitlines()[0]
    assert "compiling" not in warm, warm
    pd.testing.assert_frame_equal(rows(tmp_path / "cold"), rows(tmp_path / "warm"),
                                  check_exact=True)


def test_sigkill_midway_then_rerun_same_rows(ref, tmp_path):
    """The command (2 local workers) killed mid-run, then rerun here (1 worker: no cluster)."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quadmrac.cli", "campaign", str(ref["spec"]), "--out",
           str(out), "--workers", "2", "--batch-size", "1"]
    err = open(tmp_path / "stderr.txt", "w")
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.DEVNULL, stderr=err,
                            start_new_session=True)
    try:
        wait_for_parts(out, 1, proc)
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
    finally:
        try:  # its local workers, orphaned by the kill
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        err.close()
    kept = n_parts(out)
    assert 1 <= kept < TOTAL, kept
    assert "t-small:" in (tmp_path / "stderr.txt").read_text()  # the progress bar, on stderr
    state = json.loads((out / crun.STATE).read_text())  # still whole JSON
    assert state["progress"]["total"] == TOTAL
    first = rows(out)
    res = crun.run(ref["spec"], out, workers=1, progress=False)
    assert res["flown"] == TOTAL - len(first)  # only the missing flights
    pd.testing.assert_frame_equal(rows(out), ref["rows"], check_exact=True)
    assert json.loads((out / crun.STATE).read_text())["progress"]["done"] == TOTAL
    assert not list((out / crun.PARTS).glob(".*"))  # no temporary file left


# ----- a cluster started apart: dask scheduler / dask worker on 127.0.0.1 ---------------------
@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    d = tmp_path_factory.mktemp("sched")
    sfile = d / "scheduler.json"
    procs = [subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--no-dashboard", "--scheduler-file", str(sfile)],
        env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]

    def worker():
        p = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file",
             str(sfile), "--host", "127.0.0.1", "--nthreads", "1", "--no-nanny",
             "--no-dashboard"], env=env(), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        procs.append(p)
        return p

    from distributed import Client

    try:
        end = time.monotonic() + 60
        while not sfile.exists():
            assert time.monotonic() < end and procs[0].poll() is None, "no scheduler"
            time.sleep(0.05)
        address = json.loads(sfile.read_text())["address"]
        worker()
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        yield {"address": address, "worker": worker}
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=30)


def test_external_scheduler_same_rows(ref, scheduler, tmp_path):
    assert scheduler["address"].startswith("tcp://127.0.0.1:")
    res = crun.run(ref["spec"], tmp_path / "out", scheduler=scheduler["address"],
                   batch_size=4, progress=False)
    assert res["flown"] == TOTAL
    pd.testing.assert_frame_equal(rows(tmp_path / "out"), ref["rows"], check_exact=True)


def test_worker_killed_midway_loses_no_flight(ref, scheduler, tmp_path):
    from distributed import Client

    def times_processing(dask_scheduler, prefix):  # nested: pickled by value to the scheduler
        """How often each task key of ``prefix`` went to a worker."""
        from collections import Counter

        return dict(Counter(str(t.key) for t in dask_scheduler.transition_log
                            if str(t.key).startswith(prefix) and t.finish == "processing"))

    victim = scheduler["worker"]()
    out = tmp_path / "out"
    result = []

    def go():
        try:  # batches of 8 (keys unlike the other test's): 2 tasks of about 0.1 s
            result.append(crun.run(ref["spec"], out, scheduler=scheduler["address"],
                                   batch_size=8, progress=False))
        except BaseException as e:  # noqa: BLE001 - reported below
            result.append(e)

    with Client(scheduler["address"], timeout="30s") as c:
        c.wait_for_workers(2, timeout=60)
        addr = next(a for a, pid in c.run(os.getpid).items() if pid == victim.pid)
        t = threading.Thread(target=go)
        t.start()
        end = time.monotonic() + 120
        while not any(str(k).startswith("quadmrac-campaign-t-small-")  # it holds a batch
                      for k in c.processing(workers=[addr]).get(addr, ())):  # (not a compile)
            assert time.monotonic() < end and t.is_alive(), "the victim got no batch"
            time.sleep(0.002)
        victim.send_signal(signal.SIGKILL)
        assert victim.wait(timeout=30) == -signal.SIGKILL
        assert n_parts(out) < 2  # killed mid-run
        t.join(timeout=240)
        assert not t.is_alive()
        counts = c.run_on_scheduler(times_processing, prefix="quadmrac-campaign-t-small-")
    assert isinstance(result[0], dict), result[0]
    assert result[0]["done"] == TOTAL
    pd.testing.assert_frame_equal(rows(out), ref["rows"], check_exact=True)
    # the killed worker's batch went to a worker again
    counts = {k: v for k, v in counts.items() if "-0-7-" in k}
    assert len(counts) == 2 and max(counts.values()) >= 2, counts


# ----- bad input -------------------------------------------------------------------------------
def run_cli(args, capsys) -> tuple[int, str]:
    with pytest.raises(SystemExit) as e:
        cli_main(args)
    return e.value.code, capsys.readouterr().err


BAD = [
    (SPEC.replace("[vary]", '[vary]\n"wind.gale_m_s" = [0.0, 10.0]'),
     "field 'vary.wind.gale_m_s': unknown key; allowed keys: plant.m"),
    (SPEC.replace("[vary]", '[vary]\n"fault.effectiveness" = [0.5, 1.5]'),
     "field 'vary.fault.effectiveness': value"),
    (SPEC.replace('[0.42, 0.52]', "[0.52, 0.42]"), "field 'vary.plant.m': [low, high] needs low < high"),
    (SPEC.replace('[0.42, 0.52]', "[nan, 0.52]"), "field 'vary.plant.m': values must be finite"),
    (SPEC.replace('[0.42, 0.52]', "[-0.1, 0.52]"), "field 'vary.plant.m': value -0.1 is not allowed"),
    (SPEC.replace('[0.42, 0.52]', "[0.42]"), "field 'vary.plant.m': must be [low, high]"),
    (SPEC.replace("flights = 8", "flights = 0"), "field 'flights': must be an integer in [1,"),
    (SPEC.replace('"mrac"]', '"nope"]'), "field 'controllers': unknown controller 'nope'"),
    (SPEC.replace('"helical"', '"nowhere"'), "field 'scenario':"),
    (SPEC.replace("seed = 7", "seed = 7\nwind = 3"), "field 'wind': unknown key; allowed keys: name"),
    (SPEC.replace("duration = 6.0", "duration = -1.0"), "field 'duration': must be a finite number > 0"),
    (SPEC.replace('[0.0, 0.02, 50.0]', "{values = [1.0]}"), "field 'vary.uncertainty.rot_drag_rate': a table must be {grid"),
    (SPEC.replace('[0.0, 0.02, 50.0]', "[0.0, 0.0, 1.0]"), "field 'vary.uncertainty.rot_drag_rate': grid values must differ"),
    (SPEC + '"disturbance.amplitude" = [0.0, 1.0]\n', "no disturbance component with 'amplitude'"),
    ("name = [", "TOML syntax error"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_spec_exits_2_with_one_line(tmp_path, capsys, text, message):
    spec = write_spec(tmp_path, text)
    code, err = run_cli(["campaign", str(spec), "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("quadmrac: error: "), err
    assert message in err, err
    assert not (tmp_path / "out").exists()  # nothing written


def test_bad_options_and_changed_spec_refused(ref, tmp_path, capsys):
    code, err = run_cli(["campaign", str(ref["spec"]), "--out", str(tmp_path / "o"),
                         "--workers", "0"], capsys)
    assert (code, err.count("\n")) == (2, 1) and "--workers must be an integer >= 1" in err
    before = {p.name: p.read_bytes() for p in ref["out"].rglob("*") if p.is_file()}
    changed = write_spec(tmp_path, SPEC.replace("flights = 8", "flights = 9"))
    code, err = run_cli(["campaign", str(changed), "--out", str(ref["out"])], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "with another spec ('spec.flights': 8 there, 9 here)" in err
    assert {p.name: p.read_bytes() for p in ref["out"].rglob("*") if p.is_file()} == before
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "x.txt").write_text("mine")
    code, err = run_cli(["campaign", str(ref["spec"]), "--out", str(junk)], capsys)
    assert code == 2 and "not a campaign folder" in err


def test_only_refly_gives_the_rows_metrics(ref, tmp_path, capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(ref["out"], out)
    df = crun.read_flights(out).to_pandas()
    worst = df[df["diverged"]].iloc[-1]  # a diverged flight: it must diverge the same way
    who = f"{worst['controller']}:{worst['index']}"
    cli_main(["campaign", str(ref["spec"]), "--out", str(out), "--only", who])  # returns
    dest = out / "reflown" / f"{worst['controller']}-{worst['index']}"
    m = json.loads((dest / "metrics.json").read_text())
    assert (dest / "flight.csv").is_file() and (dest / "figures").is_dir()
    for k, v in m.items():
        if k in ("wall_s", "controller"):
            continue
        vals = v if isinstance(v, list) else [v]
        cols = [k] if not isinstance(v, list) else [
            f"{k}_{n}" for n in ("xyz" if len(v) == 3 else ["1", "2", "3", "4"])]
        for c, x in zip(cols, vals):
            y = worst[c]
            if x is None:
                assert y is None or (isinstance(y, float) and math.isnan(y)), (c, y)
            else:
                assert x == y, (c, x, y)
    assert m["diverged"] and m["diverged_time_s"] == worst["diverged_time_s"]
    good = df[~df["diverged"]].iloc[0]
    cli_main(["campaign", str(ref["spec"]), "--out", str(out), "--only",
              f"{good['controller']}:{good['index']}"])
    m = json.loads((out / "reflown" / f"{good['controller']}-{good['index']}" /
                    "metrics.json").read_text())
    assert m["rmse_position_settled_m"] == good["rmse_position_settled_m"]
    assert m["control_energy"] == [good[f"control_energy_{i}"] for i in range(1, 5)]
    code, err = run_cli(["campaign", str(ref["spec"]), "--out", str(out), "--only", "lqr:99"],
                        capsys)
    assert code == 2 and "INDEX in [0, 7]" in err


# ----- summary.html ------------------------------------------------------------------------------
def test_summary_content(ref):
    text = (ref["out"] / crun.SUMMARY).read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "Content-Security-Policy" in text
    assert "<script" not in text.lower() and "http://" not in text and "https://" not in text
    # box plots, scatter, one heatmap for the two varied values
    assert text.count('src="data:image/png;base64,') == 3
    assert "binned over plant.m and uncertainty.rot_drag_rate" in text
    df = ref["rows"]
    for c in ("lqr", "mrac"):  # 2 of 8 flights diverge; a failure: also settled RMSE > 0.5 m
        d = df[df["controller"] == c]
        n_fail = int((d["diverged"] | (d["rmse_position_settled_m"] > 0.5)).sum())
        assert (f'<td class="id">{c}</td><td class="num">8 of 8</td><td class="num">2</td>'
                f'<td class="num">{n_fail}</td><td class="num">{100 * (8 - n_fail) / 8:.1f} %'
                '</td>') in text
    assert "settled RMSE &gt; 0.5 m" in text and "saturation (cmd)" in text
    worst = text[text.index('<table id="worst">'):]
    worst = worst[:worst.index("</table>")]
    assert worst.count("<tr") == 1 + 10
    # by settled RMSE (a diverged flight by its RMSE up to the divergence), not diverged first
    score = df["rmse_position_settled_m"].fillna(df["rmse_position_m"])
    first = df.loc[score.idxmax()]
    assert f"--only {first['controller']}:{first['index']}" in worst.split("<tr")[2]
    assert f"quadmrac campaign {ref['spec']} --out {ref['out']} --only" in worst


def test_summary_in_headless_chromium(ref, tmp_path):
    import matplotlib.image as mpimg
    import numpy as np

    from tests.analysis.test_report import chromium, open_in_chromium

    exe = chromium()
    got = open_in_chromium(exe, ref["out"] / crun.SUMMARY, tmp_path, "summary")
    img = mpimg.imread(got["shot"])[..., :3]
    assert img.std() > 0.01 and not np.all(img > 0.99)
    dom = got["dom"]
    for i in ('id="per-controller"', 'id="worst"', 'id="varied"'):
        assert i in dom
    assert dom.count('src="data:image/png;base64,') == 3
    assert got["console"] == []
    assert [(i, u) for i, u in got["requests"] if not u.startswith(("file:", "data:"))] == []


def test_the_world_can_be_varied():
    """Issue 12 item 1's keys: wind speed and a rotor's effectiveness reach the flight."""
    from quadmrac.campaign.spec import apply_values
    import numpy as np

    from quadmrac import load_scenario, simulate

    base = load_scenario("main").with_(duration=6.0)
    sc = apply_values(base, {"wind.speed_m_s": 4.0, "fault.effectiveness": 0.7,
                             "sensors.delay_s": 0.002}, seed=3)
    env = sc.environment
    assert env.wind.speed_m_s == 4.0 and env.faults[0].effectiveness == 0.7
    assert env.faults[0].rotor == 1 and env.sensors.delay_s == 0.002 and sc.seed == 3
    log = simulate(sc, "mrac", profile="tuned")
    assert not log.diverged
    # the fault: rotor 1's thrust-equivalent speed is sqrt(0.7) of what it was commanded
    calm = simulate(base, "mrac", profile="tuned")
    assert np.mean(log.rotor_speeds[:, 0]) < np.mean(calm.rotor_speeds[:, 0])


# ----- issue 17 item 4 / issue 19: the cases that broke ---------------------------------------
def test_wind_of_a_scenario_with_gusts_can_be_varied(tmp_path):
    from quadmrac.campaign.spec import apply_values

    sc_file = tmp_path / "gusty.toml"
    sc_file.write_text('duration = 2.0\n[trajectory]\nname = "hover"\nposition = [0, 0, 2]\n'
                       '[[wind.gusts]]\nstart_s = 0.5\nlength_s = 1.0\namplitude_m_s = 3.0\n'
                       'direction = [0, 1, 0]\n', encoding="utf-8")
    spec = load_spec(write_spec(tmp_path, f'name = "g"\nscenario = "{sc_file}"\n'
                                'controllers = ["lqr"]\nflights = 2\n[vary]\n'
                                '"wind.speed_m_s" = [1.0, 3.0]\n'
                                '"wind.turbulence" = ["none", "light"]\n'))
    sc = apply_values(spec.base, flight(spec, "lqr", 1).values, 1)
    assert sc.environment.wind.gusts[0].amplitude_m_s == 3.0
    assert sc.environment.wind.gusts[0].direction == (0.0, 1.0, 0.0)
    assert 1.0 <= sc.environment.wind.speed_m_s <= 3.0
    assert [flight(spec, "lqr", i).values["wind.turbulence"] for i in range(2)] == \
        ["none", "light"]


def test_delay_grid_whatever_the_batch_size(tmp_path):
    """Two delays and two turbulence levels in one campaign: batches never mix them, so any
    --batch-size flies (a batch of mixed delays used to kill the campaign)."""
    text = ('name = "d"\nscenario = "helical"\ncontrollers = ["lqr"]\nflights = 4\n'
            'duration = 1.0\n[vary]\n"sensors.delay_s" = {grid = [0.0, 0.004]}\n'
            '"wind.turbulence" = {grid = ["none", "light"]}\n')
    spec_path = write_spec(tmp_path, text)
    spec = load_spec(spec_path)
    b = crun.batches(spec, crun.all_flights(spec), 32)
    assert len(b) == 4 and all(len(x) == 1 for x in b)
    res = crun.run(spec_path, tmp_path / "out", workers=1, batch_size=32, progress=False)
    assert res["flown"] == 4
    df = rows(tmp_path / "out")
    assert list(df["sensors.delay_s"]) == [0.0, 0.0, 0.004, 0.004]
    assert list(df["wind.turbulence"]) == ["none", "light", "none", "light"]
    assert not df["diverged"].any()


@pytest.mark.parametrize("vary,message", [
    ('"sensors.delay_s" = [0.0, 0.01]', "must be a grid"),
    ('"sensors.delay_s" = {grid = [0.0, 0.0005]}', "value 0.0005 is not allowed"),
    ('"wind.turbulence" = [1.0, 2.0]', "takes names"),
    ('"wind.turbulence" = ["light", "hurricane"]', "'hurricane' is not allowed"),
    ('"duration" = {grid = [1.0, 1e9]}', "GiB of arrays"),
])
def test_values_refused_before_the_first_flight(tmp_path, capsys, vary, message):
    spec = write_spec(tmp_path, 'name = "v"\nscenario = "helical"\ncontrollers = ["lqr"]\n'
                      f'flights = 4\nduration = 2.0\n[vary]\n{vary}\n')
    code, err = run_cli(["campaign", str(spec), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "out").exists()


def test_duration_1e9_refused_and_a_huge_grid_is_never_built(tmp_path, capsys):
    spec = write_spec(tmp_path, SPEC.replace("duration = 6.0", "duration = 1e9"))
    code, err = run_cli(["campaign", str(spec), "--out", str(tmp_path / "out")], capsys)
    assert code == 2 and "field 'duration'" in err and "GiB" in err and not (tmp_path / "out").exists()
    keys = ["plant.m", "plant.Jxx", "plant.Jyy", "plant.Jzz", "plant.Cdx", "plant.Cdy"]
    grid = "".join(f'"{k}" = {{grid = {[round(1.0 + i / 100, 3) * (0.468 if k == "plant.m" else 4.856e-3 if k.startswith("plant.J") else 0.2) for i in range(100)]}}}\n' for k in keys)
    huge = load_spec(write_spec(tmp_path, 'name = "h"\nscenario = "helical"\n'
                                'controllers = ["lqr"]\nflights = 1000000\n[vary]\n' + grid,
                                "huge.toml"))
    assert huge.grid_size == 100 ** 6
    f = flight(huge, "lqr", 999_999)
    import itertools

    assert tuple(f.values[k] for k in sorted(keys)) == next(itertools.islice(
        itertools.product(*[v.values for v in huge.vary]), 999_999, None))


def test_a_second_campaign_into_a_running_folder_is_refused(ref, tmp_path, capsys):
    from quadmrac.campaign.engine import folder_lock

    busy = tmp_path / "busy"
    with folder_lock(busy, "campaign"):
        code, err = run_cli(["campaign", str(ref["spec"]), "--out", str(busy)], capsys)
        assert (code, err.count("\n")) == (2, 1) and "another campaign is running" in err
    assert not busy.exists()
