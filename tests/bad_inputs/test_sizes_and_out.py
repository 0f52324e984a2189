"""Issue 19's examples: sizes over the budget, --out refused before the work, OSError in
one line."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from probe import (
    BASE,
    TINY,
    listing,
    one_error_line,
    run_cli,
    to_toml,
    with_value,
)

from quadmrac import simulate, simulate_batch
from quadmrac.budget import BudgetError
from quadmrac.world.scenario import load_scenario


# ----- the examples: sizes ------------------------------------------------------------
def _delay_toml(tmp_path) -> Path:
    f = tmp_path / "delay.toml"
    f.write_text('duration = 2.0\n[trajectory]\nname = "helical"\n[sensors]\ndelay_s = 1e7\n')
    return f


def test_delay_line_over_the_budget_is_refused_by_name(tmp_path):
    with pytest.raises(BudgetError, match=r"sensors\.delay_s .* needs 969 GiB .* limit of 2 GiB"):
        simulate(str(_delay_toml(tmp_path)), "lqr")
    out = tmp_path / "out"
    code, _, err = run_cli(["fly", "--scenario", _delay_toml(tmp_path), "--controller", "lqr",
                            "--out", out])
    line = one_error_line(err)
    assert code == 2 and "sensors.delay_s" in line and "QUADMRAC_MAX_FLIGHT_BYTES" in line
    assert listing(tmp_path) == ["delay.toml"]


def test_the_budget_follows_its_environment_variable(monkeypatch):
    monkeypatch.setenv("QUADMRAC_MAX_FLIGHT_BYTES", "1000")
    with pytest.raises(BudgetError, match=r"duration 0.02 s needs .* limit of 1000 bytes"):
        simulate("helical", "lqr", duration=TINY)
    monkeypatch.setenv("QUADMRAC_MAX_FLIGHT_BYTES", "lots")
    with pytest.raises(ValueError, match="QUADMRAC_MAX_FLIGHT_BYTES must be a number"):
        simulate("helical", "lqr", duration=TINY)


def test_batch_size_counts_against_the_budget(monkeypatch):
    sc = load_scenario("helical")
    simulate_batch([sc, sc], "lqr", duration=TINY)
    monkeypatch.setenv("QUADMRAC_MAX_FLIGHT_BYTES", str(2 * 1024**2))
    with pytest.raises(BudgetError, match="x 1000 vehicles"):
        simulate_batch([sc] * 1000, "lqr", duration=1.0)


@pytest.mark.parametrize("kw,field", [({"duration": 1e9}, "duration 1e+09 s"),
                                      ({"step_dt": 1e6}, "step_dt 1e+06 s")])
def test_gym_sizes_over_the_budget(kw, field):
    gym = pytest.importorskip("gymnasium")
    import quadmrac.gym  # noqa: F401  (registers the env)

    with pytest.raises(BudgetError, match=re.escape(field)):
        gym.make("QuadmracTrack-v0", **kw)


def test_vector_env_size_over_the_budget():
    pytest.importorskip("gymnasium")
    from quadmrac.gym.vector import QuadmracTrackVectorEnv

    with pytest.raises(BudgetError, match="num_envs 1000000000"):
        QuadmracTrackVectorEnv(num_envs=10**9)


def test_dryden_warm_up_over_the_budget(tmp_path):
    data = with_value(BASE, ("wind", "length_m", 0), 1e300)
    f = tmp_path / "w.toml"
    f.write_text(to_toml(data))
    with pytest.raises(BudgetError, match=r"wind\.length_m\[0\]"):
        simulate(str(f), "lqr", duration=TINY)


# ----- the examples: --out, checked before the work ------------------------------------
def _bad_outs(tmp_path) -> dict:
    (tmp_path / "file").write_text("x")
    return {"under a file": (tmp_path / "file" / "out", "regular file"),
            "name too long": (tmp_path / ("a" * 300), "NAME_MAX"),
            "no room for the staging folder": (tmp_path / ("b" * 250), "staging folder"),
            "an existing file": (tmp_path / "file", "is a file"),
            "under /proc": (Path("/proc/quadmrac-probe/out"), "/proc")}


COMMANDS = {"fly": ["fly", "--scenario", "helical", "--controller", "lqr", "--duration", TINY,
                    "--no-figures"],
            "reproduce": ["reproduce", "--quick", "--jobs", "1"],
            "train": ["train", "--no-figures"]}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_out_problems_are_refused_before_the_work(tmp_path, command, monkeypatch):
    import quadmrac.analysis.experiments as E
    import quadmrac.learning.training as T
    import quadmrac.sim.simulate as S

    def no_work(*a, **k):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(S, "_fly_one", no_work)
    monkeypatch.setattr(E, "run_matrix", no_work)
    monkeypatch.setattr(T, "train_all", no_work)
    for what, (out, says) in _bad_outs(tmp_path).items():
        before = listing(tmp_path)
        code, _, err = run_cli(COMMANDS[command] + ["--out", out])
        line = one_error_line(err)
        assert code == 2 and "--out" in line and says in line, (what, line)
        assert listing(tmp_path) == before, what


def test_reproduce_and_train_name_their_options(tmp_path):
    for args, name in ((["reproduce", "--weights", tmp_path / "nowhere"], "--weights"),
                       (["reproduce", "--jobs", "0"], "--jobs"),
                       (["reproduce", "--robust", "position=magic"], "--robust"),
                       (["train", "--seed", "-1"], "--seed"),
                       (["train", "--profile", "best"], "--profile")):
        code, _, err = run_cli(args + ["--out", tmp_path / "o"])
        line = one_error_line(err)
        assert code == 2 and name in line, (args, line)
    assert listing(tmp_path) == []


def test_read_only_parent_is_refused(tmp_path):
    """A read-only mount, made here if we may mount (as root in a container). Where we may
    not, sysfs stands in: a file system that refuses new folders even to root (without
    mount rights, as here, chmod cannot make a folder root may not write)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)],
                       capture_output=True, check=False)
    if r.returncode != 0:
        if not Path("/sys/kernel").is_dir():  # no sysfs either: the check's own statvfs test
            _statvfs_read_only_is_refused(ro)
            return
        target = Path("/sys/quadmrac-probe/out")
        code, _, err = run_cli(COMMANDS["fly"] + ["--out", target])
        line = one_error_line(err)
        assert code == 2 and "--out" in line and "/sys" in line
        assert not target.parent.exists()
        return
    try:
        code, _, err = run_cli(COMMANDS["fly"] + ["--out", ro / "a" / "out"])
        line = one_error_line(err)
        assert code == 2 and "read-only file system" in line and "--out" in line
    finally:
        subprocess.run(["umount", str(ro)], check=False)


def _statvfs_read_only_is_refused(folder):
    """io.check_out_dir on a folder whose file system statvfs reports read-only (the flag the
    check reads first): one error naming the option and the read-only file system, nothing
    made."""
    import os
    from unittest import mock

    from quadmrac.io import OutputPathError, check_out_dir

    real = os.statvfs

    class ReadOnly:
        def __init__(self, st):
            self.st = st

        def __getattr__(self, name):
            return getattr(self.st, name)

        f_flag = os.ST_RDONLY

    with mock.patch("os.statvfs", lambda p: ReadOnly(real(p))):
        with pytest.raises(OutputPathError, match="--out.*read-only file system"):
            check_out_dir(folder / "a" / "out")
    assert not (folder / "a").exists()


def test_statvfs_read_only_is_refused(tmp_path):
    _statvfs_read_only_is_refused(tmp_path)


def test_an_os_error_during_the_work_is_one_line(tmp_path, monkeypatch):
    import errno

    import quadmrac.fly as F

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x"))

    monkeypatch.setattr(F, "write_outputs", full)
    code, _, err = run_cli(COMMANDS["fly"] + ["--out", tmp_path / "out"])
    line = one_error_line(err)
    assert code == 2 and "No space left on device" in line
    assert listing(tmp_path) == []  # the staging folder removed too


def test_check_out_dir_is_shared(tmp_path):
    from quadmrac.io import OutputPathError, check_out_dir

    assert check_out_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert listing(tmp_path) == []  # checking creates nothing
    with pytest.raises(OutputPathError, match="^--dir "):
        check_out_dir(tmp_path / ("c" * 300), option="--dir")
    with pytest.raises(TypeError, match="--out must be a folder path"):
        check_out_dir(3)
