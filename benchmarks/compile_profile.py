"""Where a cold ``bench quick``'s compile time goes: per compile task and per compiled function.

In one child process on a new empty ``NUMBA_CACHE_DIR`` (cold), the compile tasks a
campaign's workers run (:func:`quadmrac.campaign.engine._compile_tasks`), one after the
other: the shared functions (``compile_parts(..., laws=False)``), each stack's laws, then
each loop (``compile_loop``: a 0.05 s flight). For each task: wall and CPU seconds. For each
function Numba compiled (its ``numba:compile`` events, :mod:`numba.core.event`): the
seconds of its own compile (its event's length less the events nested in it: the callees it
compiled meanwhile), summed over its signatures, and how many signatures.

Run: python benchmarks/compile_profile.py [--src DIR] [--suite quick] [--top 30] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import _bench

CHILD = r'''
import json, sys, time
from collections import defaultdict
t0, c0 = time.perf_counter(), time.process_time()
from numba.core import event as ev
from quadmrac.campaign import engine
from quadmrac.campaign.bench import all_flights, batches
from quadmrac.campaign.suite import load_suite
from quadmrac.sim import simulate  # noqa: F401 (what a worker has imported)
imp = (time.perf_counter() - t0, time.process_time() - c0)
suite = load_suite(sys.argv[1])
tasks = []
for b in batches(all_flights(suite), 32):
    f = b[0]
    sc, _ = suite.scenarios[(f.condition, f.trajectory)]
    tasks.append((None, None, None, (f.stack, suite.profile, sc)))
loops = engine._loops(tasks)
need = engine.compile_order(loops)
sensing = any(k[2] for k in need)
first = next(k for k in need if k[2] == sensing)
steps = [("shared", engine.compile_parts, (*loops[first], False, sensing))]
steps += [(f"laws {k[0]}", engine.compile_parts, (*loops[k], True, k[2])) for k in need]
steps += [(f"loop {k[0]}", engine.compile_loop, (*loops[k], 1, k[2])) for k in need]
stack, own, count, rows = [], defaultdict(float), defaultdict(int), []

class L(ev.Listener):
    def on_start(self, event):
        stack.append([time.perf_counter(), 0.0])
    def on_end(self, event):
        t_start, inner = stack.pop()
        d = time.perf_counter() - t_start
        if stack:
            stack[-1][1] += d
        disp = event.data["dispatcher"]
        name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
        own[(task, name)] += d - inner
        count[(task, name)] += 1

ev.register("numba:compile", L())
for task, fn, args in steps:
    w, c = time.perf_counter(), time.process_time()
    fn(*args)
    rows.append((task, time.perf_counter() - w, time.process_time() - c))
print(json.dumps({"import": imp, "tasks": rows,
                  "functions": [[t, n, s, count[(t, n)]] for (t, n), s in own.items()]}))
'''


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", default=str(_bench.ROOT / "src"))
    ap.add_argument("--suite", default="quick")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="quadmrac-cp-"))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp), PYTHONPATH=a.src)
    load = os.getloadavg()
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, a.suite], env=env, check=True,
                             capture_output=True, text=True).stdout
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    r = json.loads(out.splitlines()[-1])
    print(f"load {load[0]:.2f} -> {os.getloadavg()[0]:.2f}; import {r['import'][0]:.1f} s wall "
          f"{r['import'][1]:.1f} s CPU")
    print(f"{'task':28s} {'wall s':>7s} {'CPU s':>7s}")
    for task, w, c in r["tasks"]:
        print(f"{task:28s} {w:7.1f} {c:7.1f}")
    print(f"total {sum(t[2] for t in r['tasks']):.1f} s CPU\n")
    print(f"{'task':22s} {'function':70s} {'own s':>6s} sigs")
    for task, name, s, n in sorted(r["functions"], key=lambda f: -f[2])[:a.top]:
        print(f"{task:22s} {name[-70:]:70s} {s:6.2f} {n:4d}")
    if a.json:
        Path(a.json).write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
