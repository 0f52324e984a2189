"""Cold and warm compile time of the flight loop, per stack (issue 19 item 1).

One loop flies every stack (``quadmrac.sim.loop.kernels``), calling the stack's laws by
address; the loop and each law are cached on disk. For each stack this runs two subprocesses
on one fresh, empty ``NUMBA_CACHE_DIR`` (so each cold figure includes the loop's compile):

- ``cold``: a new user's first flight: nothing compiled anywhere (the plant, the world, the
  laws and the loop all compile): the time of the first ``simulate(sc, stack, duration=1)``
  (compile + a 1 s flight), and of a second one in the same process (the flight alone);
- ``warm``: the next process: the first ``simulate`` loads the loop and the laws from the disk
  cache.

Also reported: ``import quadmrac`` and whether the cold child printed the one-line compile
notice to stderr. The flights are on ``--scenario`` (helical).

Run: python benchmarks/compile_time.py [--quick] [--stacks lqr mrac] [--profile tuned]
       [--json FILE]
``--quick``: lqr, mrac, nnmrac-online of the tuned profile. Default: every stack of
``--profile``.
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

PY = sys.executable
QUICK = ("lqr", "mrac", "nnmrac-online")

CHILD = r'''
import json, sys, time
t0 = time.perf_counter()
import quadmrac
from quadmrac import load_scenario, simulate
t1 = time.perf_counter()
stack, profile, scenario = sys.argv[1], sys.argv[2], sys.argv[3]
sc = load_scenario(scenario)
a = time.perf_counter()
log = simulate(sc, stack, duration=1.0, profile=profile)
b = time.perf_counter()
simulate(sc, stack, duration=1.0, profile=profile)
c = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "first_s": b - a, "second_s": c - b,
                  "diverged": bool(log.diverged), "quadmrac": quadmrac.__file__}))
'''


def child(stack: str, profile: str, scenario: str, cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache),
               PYTHONPATH=str(_bench.ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    p = subprocess.run([PY, "-c", CHILD, stack, profile, scenario], capture_output=True,
                       text=True, env=env, check=False)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"{stack} ({profile}) failed:\n{p.stderr[-3000:]}")
    r = json.loads(p.stdout.strip().splitlines()[-1])
    r["process_s"] = wall
    r["notice"] = [ln for ln in p.stderr.splitlines() if ln.startswith("quadmrac: compiling")]
    return r


def measure(stack: str, profile: str, scenario: str) -> dict:
    cache = Path(tempfile.mkdtemp(prefix="quadmrac-nc-"))
    try:
        cold = child(stack, profile, scenario, cache)
        warm = child(stack, profile, scenario, cache)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    return {"stack": stack, "profile": profile, "cold": cold, "warm": warm}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="lqr, mrac, nnmrac-online (tuned)")
    ap.add_argument("--stacks", nargs="*", default=None)
    ap.add_argument("--profile", default="tuned")
    ap.add_argument("--scenario", default="helical")
    ap.add_argument("--json", default=None, metavar="FILE")
    args = ap.parse_args(argv)
    if args.stacks:
        names = args.stacks
    elif args.quick:
        names = list(QUICK)
    else:
        from quadmrac.control.stacks import STACKS_BY_PROFILE

        names = list(STACKS_BY_PROFILE[args.profile])
    rows = []
    print(f"compile time per stack ({args.profile}), fresh NUMBA_CACHE_DIR each, "
          f"{_bench.machine_line(_bench.machine())}")
    print(f"  {'stack':<28}{'cold first':>11}{'warm first':>11}{'flight':>9}{'import':>8}"
          f"  notice (cold)")
    for name in names:
        r = measure(name, args.profile, args.scenario)
        rows.append(r)
        c, w = r["cold"], r["warm"]
        print(f"  {name:<28}{c['first_s']:>10.1f}s{w['first_s']:>10.2f}s{w['second_s']:>8.2f}s"
              f"{w['import_s']:>7.1f}s  {c['notice'][0] if c['notice'] else '(none)'}",
              flush=True)
    res = {"machine": _bench.machine(), "profile": args.profile, "scenario": args.scenario,
           "stacks": rows, "loadavg": os.getloadavg()[0],
           "command": "python benchmarks/compile_time.py " + " ".join(argv or sys.argv[1:])}
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
