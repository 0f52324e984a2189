"""`quadmrac reproduce` (issue 5): outputs, determinism, bad input."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys

import pytest

from quadmrac.learning import loader as W
from quadmrac.analysis.matrix import CONTROLLERS, PAPER_FIGURES, SCENARIOS


def run(*args, timeout=600):
    return subprocess.run([sys.executable, "-c", "from quadmrac.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=timeout)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("reproduce")
    outs = []
    for name, jobs in (("a", "2"), ("b", "1")):
        out = base / name
        r = run("reproduce", "--quick", "--out", str(out), "--jobs", jobs)
        assert r.returncode == 0, r.stderr
        outs.append((out, r))
    return outs


def test_outputs_complete(two_runs):
    out, r = two_runs[0]
    assert "C1:" in r.stdout and "C5:" in r.stdout
    rows = _rows(out / "metrics.csv")
    assert [(x["scenario"], x["controller"]) for x in rows] == \
        [(s, c) for s in SCENARIOS for c in CONTROLLERS]
    assert {"rmse_position_m", "rmse_xyz_m_x", "control_energy_4", "wall_s"} <= set(rows[0])
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert len([f for f in figs if f.startswith("fig")]) == len(PAPER_FIGURES)
    assert len([f for f in figs if f.startswith("cmp_")]) == 3 * len(SCENARIOS)
    claims = (out / "claims.md").read_text()
    for cid in ("C1", "C2", "C3", "C4", "C5"):
        assert f"| {cid} |" in claims
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "Figure 25 of the paper" in html
    assert (out / "run.json").exists() and (out / "metrics.json").exists()


def test_two_runs_give_identical_metrics(two_runs):
    (a, _), (b, _) = two_runs
    ra, rb = _rows(a / "metrics.csv"), _rows(b / "metrics.csv")
    assert len(ra) == len(rb) == 20
    for x, y in zip(ra, rb):
        for key in x:
            if key != "wall_s":
                assert x[key] == y[key], key


def test_bad_input_exits_2_without_output(tmp_path):
    out = tmp_path / "out"
    r = run("reproduce", "--quick", "--out", str(out), "--jobs", "0")
    assert r.returncode == 2 and "--jobs" in r.stderr and not out.exists()
    shutil.copytree(W.shipped_dir(), tmp_path / "w")
    (tmp_path / "w" / "attitude_q3_ctrl.json").write_text("{not json")
    r = run("reproduce", "--quick", "--out", str(out), "--weights", str(tmp_path / "w"))
    assert r.returncode == 2 and "attitude_q3_ctrl.json" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
