"""Peak memory of one 120 s flight with full logging, per controller stack (issue 6, item 4).

Each measurement runs in a fresh Python process (``--child``), so that ``ru_maxrss`` belongs
to that flight alone: import quadmrac, fly 1 s once (compilation or Numba cache load, weights
loading), then start ``tracemalloc`` and fly 120 s of the ``main`` survey with the FlightLog
holding every column. Reported:

- tracemalloc peak: the Python-side allocations during the 120 s flight (NumPy arrays report
  to tracemalloc: the prepared trajectory / disturbance arrays, the log buffers, the
  FlightLog); the arrays Numba's runtime allocates inside the compiled loop are not seen;
- ru_maxrss: the process's peak resident set (interpreter, NumPy/SciPy/Numba/LLVM, compiled
  code, and the flight), and the RSS before the flight (after the warm-up) for comparison;
- the FlightLog's own arrays (sum of nbytes).

Two log rates: the scenario's 50 Hz and 100 Hz, the highest a scenario allows (the log period
must be a whole multiple of the position law's, 10 ms). ``--runs`` processes per case,
median (memory hardly varies; the spread is printed).

Run: python benchmarks/memory.py [--runs 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
from pathlib import Path

import _bench

DURATION = 120.0
LOG_RATES = (50.0, 100.0)


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def child(stack: str, log_rate: float, weights) -> dict:
    import tracemalloc

    import numpy as np

    from quadmrac.world.scenario import load_scenario
    from quadmrac.sim.simulate import simulate

    rss_import = _rss_mb()
    sc = load_scenario("main").with_(log_rate_hz=log_rate)
    simulate(sc, stack, duration=1.0, weights=weights)  # warm-up
    rss_before = _rss_mb()
    tracemalloc.start()
    log = simulate(sc, stack, duration=DURATION, weights=weights)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    log_bytes = sum(v.nbytes for v in vars(log).values() if isinstance(v, np.ndarray))
    return {"stack": stack, "log_rate_hz": log_rate, "log_samples": int(log.t.size),
            "diverged": bool(log.diverged), "tracemalloc_peak_mb": peak / 2 ** 20,
            "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "rss_after_import_mb": rss_import, "rss_before_flight_mb": rss_before,
            "flightlog_mb": log_bytes / 2 ** 20}


def run_child(stack: str, log_rate: float, weights_arg) -> dict:
    cmd = [sys.executable, __file__, "--child", stack, str(log_rate)]
    if weights_arg:
        cmd += ["--weights", weights_arg]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _text(r: dict) -> None:
    print(f"peak memory of one {DURATION:g} s `main` flight with full logging "
          f"(fresh process each, median of {r['runs']})")
    print(f"  {_bench.machine_line(r['machine'])}")
    print(f"  {'stack':<16}{'log Hz':>7}{'samples':>9}{'tracemalloc peak':>18}{'FlightLog':>11}"
          f"{'ru_maxrss':>11}{'RSS before':>12}{'RSS import':>12}")
    for c in r["cases"]:
        print(f"  {c['stack']:<16}{c['log_rate_hz']:>7g}{c['log_samples']:>9}"
              f"{c['tracemalloc_peak_mb']:>15.2f} MB{c['flightlog_mb']:>8.2f} MB"
              f"{c['ru_maxrss_mb']:>8.0f} MB{c['rss_before_flight_mb']:>9.0f} MB"
              f"{c['rss_after_import_mb']:>9.0f} MB"
              f"   (ru_maxrss {c['ru_maxrss_min']:.0f}-{c['ru_maxrss_max']:.0f})")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--stacks", nargs="*", default=None)
    ap.add_argument("--weights", default=None, help="weights folder (default: shipped)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", nargs=2, metavar=("STACK", "LOG_HZ"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child[0], float(args.child[1]), args.weights)))
        return {}
    weights = _bench.load_weights_or_none(args.weights)
    cases = []
    for stack in _bench.stacks_for(weights, args.stacks):
        for rate in LOG_RATES:
            runs = [run_child(stack, rate, args.weights) for _ in range(args.runs)]
            c = dict(runs[0])
            for key in ("tracemalloc_peak_mb", "ru_maxrss_mb", "rss_before_flight_mb",
                        "rss_after_import_mb", "flightlog_mb"):
                c[key] = statistics.median(r[key] for r in runs)
            c["ru_maxrss_min"] = min(r["ru_maxrss_mb"] for r in runs)
            c["ru_maxrss_max"] = max(r["ru_maxrss_mb"] for r in runs)
            cases.append(c)
    result = {"machine": _bench.machine(), "duration_s": DURATION, "runs": args.runs,
              "cases": cases}
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
