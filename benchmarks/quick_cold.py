"""A new user's first ``quadmrac bench quick`` (issue 17: under 60 s), cold and warm.

For each ``--src`` tree (default: this checkout's ``src``), on a new empty ``NUMBA_CACHE_DIR``
(cold: every compiled function compiles in the run), ``quadmrac bench quick --out DIR`` with
default workers (all cores), then the same command into a new folder on the now warm cache.
Each tree's cold rows (all columns but ``wall_s``) are compared with the first tree's.
Reported per run: wall seconds and the CPU seconds (user + sys) of the command and of every
process under it, polled from /proc every 0.1 s (the local workers are the forkserver's
children, not the command's, so ``/usr/bin/time`` and getrusage miss them), and the load
average before and after. Several trees run one after the other, each cold then warm, so
that a before/after sees the same machine load.

Run: python benchmarks/quick_cold.py [--src DIR ...] [--rounds 1] [--suite quick]
e.g. ``nice -n 10 python benchmarks/quick_cold.py --src /old/checkout/src --src src``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bench

TICK = os.sysconf("SC_CLK_TCK")


def _stat(pid: int):
    try:
        with open(f"/proc/{pid}/stat") as f:
            s = f.read()
    except OSError:
        return None
    rest = s[s.rindex(")") + 2:].split()
    return int(rest[1]), int(rest[11]) + int(rest[12])  # ppid, utime + stime (ticks)


def _name(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            args = f.read().split(b"\0")
    except OSError:
        return "?"
    text = " ".join(a.decode(errors="replace") for a in args if a)
    for mark in ("forkserver", "resource_tracker", "spawn_main"):
        if mark in text:
            return mark
    return text.rsplit("/", 1)[-1][:40]


def timed(cmd: list[str], env: dict) -> dict:
    """Wall and CPU seconds of ``cmd`` and all its descendants (``by``: CPU seconds per
    process, in the order they appeared, named after their command line)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    ticks = {p.pid: 0}
    names = {p.pid: "command"}
    while p.poll() is None:
        tree = {pid: st for pid in map(int, filter(str.isdigit, os.listdir("/proc")))
                if (st := _stat(pid))}
        grew = True
        while grew:
            grew = False
            for pid, (ppid, _) in tree.items():
                if ppid in ticks and pid not in ticks:
                    ticks[pid] = 0
                    names[pid] = _name(pid)
                    grew = True
        for pid in ticks:
            if pid in tree:
                ticks[pid] = max(ticks[pid], tree[pid][1])
        time.sleep(0.1)
    err = p.stderr.read()
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{err[-3000:]}")
    return {"wall_s": time.perf_counter() - t0, "cpu_s": sum(ticks.values()) / TICK,
            "compiling": sum(ln.startswith("quadmrac: compiling") for ln in err.splitlines()),
            "by": [(names[pid], t / TICK) for pid, t in ticks.items()]}


def rows(out: Path) -> list:
    """The rows of a bench folder's parts, sorted by their key, without ``wall_s`` (the only
    column that may differ between two runs of the same flights)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((out / "flights.parquet").glob("*.parquet"))  # campaign.bench.PARTS
    table = pa.concat_tables([pq.read_table(f) for f in files]).to_pylist()
    for r in table:
        r.pop("wall_s", None)
    table.sort(key=lambda r: (r["condition"], r["trajectory"], r["stack"], r["index"]))
    return [json.dumps(r, sort_keys=True, default=str) for r in table]  # (NaN == NaN here)


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", action="append", help="a tree's src folder (repeatable)")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--suite", default="quick")
    ap.add_argument("--by-process", action="store_true",
                    help="also the CPU seconds of each process (the workers: forkserver)")
    a = ap.parse_args(argv)
    srcs = a.src or [str(_bench.ROOT / "src")]
    exe = str(Path(sys.executable).with_name("quadmrac"))
    first = None
    print(f"{'tree':40s} {'run':5s} {'wall s':>7s} {'CPU s':>7s} {'lines':>5s}  load before -> after")
    for _ in range(a.rounds):
        for src in srcs:
            tmp = Path(tempfile.mkdtemp(prefix="quadmrac-qc-"))
            env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "cache"), PYTHONPATH=src)
            try:
                for run in ("cold", "warm"):
                    before = load()
                    r = timed([exe, "bench", a.suite, "--out", str(tmp / run)], env)
                    print(f"{src[-40:]:40s} {run:5s} {r['wall_s']:7.1f} {r['cpu_s']:7.1f} "
                          f"{r['compiling']:5d}  {before} -> {load()}", flush=True)
                    if a.by_process:
                        print("    " + "; ".join(f"{n} {c:.1f}" for n, c in r["by"]), flush=True)
                got = rows(tmp / "cold")
                if first is None:
                    first = got
                else:
                    same = "the same" if got == first else "DIFFERENT"
                    print(f"    rows (all but wall_s) {same} as the first tree's "
                          f"({len(got)} rows)", flush=True)
            finally:
                shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
