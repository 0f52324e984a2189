"""Issue 19's examples: SIGTERM during fly and reproduce, and API errors that name what is
wrong."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from probe import (
    TINY,
    listing,
    one_error_line,
    run_cli,
)

from quadmrac import simulate, simulate_batch
from quadmrac.analysis.metrics import flight_metrics
from quadmrac.world.scenario import load_scenario

# ----- the examples: signals ----------------------------------------------------------
ENV = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = Path(f"/proc/{d}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(args, cwd) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "from quadmrac.cli import main; main()",
                             *map(str, args)], cwd=cwd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for(cond, timeout: float, proc) -> None:
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None:
            pytest.fail(f"the command ended before the signal: {proc.communicate()}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail("the command did not start working in time")
        time.sleep(0.02)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])
def test_sigterm_during_fly_removes_the_staging_folder(tmp_path, sig, code):
    out = tmp_path / "out"
    p = _start(["fly", "--scenario", "helical", "--controller", "lqr", "--duration", 4,
                "--out", out], tmp_path)
    _wait_for(lambda: any(n.startswith(".out-") for n in os.listdir(tmp_path)), 600, p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    lines = [ln for ln in err.strip().splitlines()
             if ln and not ln.startswith("quadmrac: compiling")]  # a cold cache announces
    assert lines == [f"quadmrac: interrupted by {sig.name}"], err
    assert os.listdir(tmp_path) == []  # no staging folder, no half-made output


@pytest.mark.skipif(not Path("/proc/self/stat").exists() or sys.platform == "win32",
                    reason="needs /proc and fork")
def test_sigterm_during_reproduce_ends_its_workers(tmp_path):
    p = _start(["reproduce", "--quick", "--jobs", 2, "--out", tmp_path / "r"], tmp_path)
    kids = []

    def working():
        kids[:] = _children(p.pid)
        return len(kids) >= 2

    _wait_for(working, 900, p)
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "Traceback" not in err
    ours = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("quadmrac:")
            and not ln.startswith("quadmrac: compiling")]  # a cold cache announces its compiles
    assert ours == ["quadmrac: interrupted by SIGTERM"], err
    time.sleep(0.5)
    assert [k for k in kids if _alive(k)] == []
    assert os.listdir(tmp_path) == []


def test_interrupt_exit_codes():
    from quadmrac import cli

    cli._SIGNAL["last"] = signal.SIGTERM
    assert cli.interrupt_exit_code() == 143
    cli._SIGNAL["last"] = signal.SIGINT
    assert cli.interrupt_exit_code() == 130


def test_an_interrupt_whose_raise_python_ignored_still_ends_the_run(monkeypatch, capsys):
    """A handler's KeyboardInterrupt raised inside a GC callback is printed as "Exception
    ignored" and lost (Ctrl-C during distributed's GC callback: the bench then ran to its end).
    The handler records it: the engine ends at the next batch, the command exits 143."""
    from quadmrac import cli, interrupts
    from quadmrac.campaign import engine

    with pytest.raises(SystemExit) as ended:  # the command's handler, its raise lost
        def lost(*a, **k):
            try:
                cli._interrupt(signal.SIGTERM, None)
            except KeyboardInterrupt:
                pass  # what Python does with it in a GC callback

        monkeypatch.setattr("quadmrac.info.info_command", lost)
        cli.main(["info"])
    assert ended.value.code == 143
    assert capsys.readouterr().err.strip().splitlines()[-1] == "quadmrac: interrupted by SIGTERM"

    interrupts.clear()
    written = []

    def write(rows):
        written.append(rows)
        if len(written) == 2:
            interrupts.record(signal.SIGINT)  # (its raise lost)

    def fly(i, threads, sensing):
        return [{"i": i}]

    tasks = [(f"t{i}", fly, (i,), ("lqr", "tuned", None)) for i in range(5)]
    with pytest.raises(KeyboardInterrupt):
        engine.fly_tasks(lambda n, t: tasks, write, workers=1, progress=False)
    assert [r[0]["i"] for r in written] == [0, 1]  # no batch after the interrupt
    interrupts.clear()
    engine.fly_tasks(lambda n, t: tasks, written.append, workers=1, progress=False)
    assert len(written) == 7  # cleared: a new run flies all


# ----- the examples: the API names what is wrong ----------------------------------------
def test_simulate_takes_a_shipped_name_or_a_path():
    a = simulate("helical", "lqr", duration=TINY)
    b = simulate(load_scenario("helical"), "lqr", duration=TINY)
    assert np.array_equal(a.state, b.state)
    logs = simulate_batch([load_scenario("helical"), "helical"], "lqr", duration=TINY)
    assert np.array_equal(logs[0].state, logs[1].state) and np.array_equal(logs[0].state, a.state)


@pytest.mark.parametrize("bad", [3, None, 2.5, ["helical"], {"name": "helical"}, b"helical"])
def test_simulate_wrong_scenario_type_is_a_type_error(bad):
    with pytest.raises(TypeError, match="^scenario must be a Scenario"):
        simulate(bad, "lqr", duration=TINY)
    with pytest.raises(TypeError, match=r"^scenarios\[1\] must be a Scenario"):
        simulate_batch(["helical", bad], "lqr", duration=TINY)


def test_flight_metrics_w_max_must_be_positive():
    log = simulate("helical", "lqr", duration=TINY)
    for bad in (-1.0, 0.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="w_max must be a finite number > 0"):
            flight_metrics(log, w_max=bad)
    with pytest.raises(TypeError, match="w_max must be a number"):
        flight_metrics(log, w_max="700")
    assert flight_metrics(log)["saturation_fraction"] < 1.0


def test_rotorpy_dict_errors_name_the_key():
    from quadmrac.interop.rotorpy import (
        QuadmracController,
        _hummingbird,
        params_from_rotorpy,
    )

    qp = dict(_hummingbird())
    with pytest.raises(ValueError, match=r"quad_params\['rotor_directions'\]"):
        params_from_rotorpy({**qp, "rotor_directions": [1, "up", 1, -1]})
    pos = dict(qp["rotor_pos"])
    pos[next(iter(pos))] = "here"
    with pytest.raises(ValueError, match=r"quad_params\['rotor_pos'\]"):
        params_from_rotorpy({**qp, "rotor_pos": pos})
    params = params_from_rotorpy(qp)
    no_k_eta = {k: v for k, v in qp.items() if k != "k_eta"}
    with pytest.raises(ValueError, match="k_eta"):
        QuadmracController("lqr", quad_params=no_k_eta, params=params)


def test_a_scenario_with_a_byte_order_mark_loads(tmp_path):
    text = Path(str(load_scenario("helical").source)).read_text(encoding="utf-8")
    f = tmp_path / "bom.toml"
    f.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert load_scenario(f).describe() == {**load_scenario("helical").describe(),
                                           "name": "bom", "source": str(f)}
    code, _, err = run_cli(["fly", "--scenario", f, "--controller", "lqr", "--duration",
                              TINY, "--no-figures", "--out", tmp_path / "o"])
    assert code == 0, err


def test_scheduler_not_a_url_names_the_option(tmp_path):
    pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")
    spec = tmp_path / "spec.toml"
    spec.write_text("x = 1\n")
    code, _, err = run_cli(["campaign", spec, "--out", tmp_path / "c", "--scheduler",
                            "not a url"])
    line = one_error_line(err)
    assert code == 2 and "--scheduler" in line
    assert listing(tmp_path) == ["spec.toml"]
