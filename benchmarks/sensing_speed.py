"""A flight's speed with sensors and the EKF against the same flight without sensors (issue 18).

The ``helical`` scenario (tuned profile, ``--seconds`` of flight at dt = 1 ms) is flown per
stack without sensors (``ideal``: the scenario as shipped, no sensing) and with the ``mocap``
and ``rtk`` presets and their default estimator (the EKF at 200 Hz, output predictor at the
1 kHz IMU rate). After one uncounted warm-up flight per case (compilation or cache load),
``--runs`` rounds fly every case once (round robin, so that a burst of load on the shared
machine hits all cases alike). Per case: the median over the rounds of the closed-loop time
(``FlightLog.wall_s``, the compiled loop alone) as plant steps/s and ns per plant step, and the
ratio of the sensing flight's median speed to the ideal flight's (the issue's target: >= 50 %);
also the best (fastest) run of each and their ratio, since load on the shared machine only ever
adds time. ``--cpu``: the loop's CPU time instead (``time.thread_time`` in place of the
clock ``simulate`` reads for ``wall_s``: one flight flies in the calling thread), the figure to
read when the shared machine is loaded (a process waiting for a core adds no CPU time).

``--src DIR,DIR2,...`` (A/B of source trees, e.g. ``/path/to/main/src,/path/to/branch/src``):
``--rounds`` rounds, each running this benchmark once per tree in a fresh process with that
tree first on ``PYTHONPATH`` (trees alternating, so that the load of the shared machine hits
both alike); printed per round and as the medians of the rounds' ratios per tree.

Run: python benchmarks/sensing_speed.py [--runs 7] [--seconds 20] [--stacks lqr,indi] [--cpu]
[--json] [--src DIR,DIR2 --rounds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import _bench
import quadmrac
import quadmrac.sim.simulate as _simulate
from quadmrac import load_scenario, simulate
from quadmrac.sensing.config import parse

TARGET = 0.5
PRESETS = ("mocap", "rtk")


def cases(seconds: float):
    sc = load_scenario("helical")
    out = {"ideal": sc}
    for p in PRESETS:
        out[p] = sc.with_(sensing=parse({"preset": p}, None))
    return out, round(seconds / sc.dt)


def measure(stacks: list[str], runs: int, seconds: float) -> list[dict]:
    scs, n = cases(seconds)
    keys = [(st, c) for st in stacks for c in scs]
    for st, c in keys:  # warm-up: compile / load the cache
        simulate(scs[c], st, duration=seconds, profile="tuned")
    wall = {k: [] for k in keys}
    for _ in range(runs):
        for st, c in keys:
            wall[(st, c)].append(simulate(scs[c], st, duration=seconds, profile="tuned").wall_s)
    rows = []
    for st in stacks:
        ideal = statistics.median(wall[(st, "ideal")])
        for c in scs:
            med = statistics.median(wall[(st, c)])
            best = min(wall[(st, c)])
            rows.append({"stack": st, "case": c, "steps": n, "runs": wall[(st, c)],
                         "median_s": med, "steps_per_s": n / med, "ns_per_step": med / n * 1e9,
                         "ratio_to_ideal": ideal / med, "best_ns_per_step": best / n * 1e9,
                         "best_ratio_to_ideal": min(wall[(st, "ideal")]) / best})
    return rows


def _text(r: dict) -> None:
    clock = "the loop's CPU time (--cpu)" if r.get("cpu") else "FlightLog.wall_s"
    print(f"helical, tuned, {r['seconds']} s ({r['rows'][0]['steps']} plant steps), "
          f"median of {len(r['rows'][0]['runs'])} rounds of {clock}")
    print(f"{'stack':8s} {'case':6s} {'steps/s':>10s} {'ns/step':>8s} {'speed / ideal':>14s}"
          f" {'best ns/step':>13s} {'best / ideal':>13s}")
    for x in r["rows"]:
        print(f"{x['stack']:8s} {x['case']:6s} {x['steps_per_s']:10.0f} "
              f"{x['ns_per_step']:8.0f} {x['ratio_to_ideal']:14.2f} "
              f"{x['best_ns_per_step']:13.0f} {x['best_ratio_to_ideal']:13.2f}")
    print(f"  {_bench.machine_line(r['machine'])}; quadmrac from {r['src']}")
    ok = all(x["ratio_to_ideal"] >= TARGET for x in r["rows"])
    print(f"  target: every sensing flight >= {TARGET:.0%} of the ideal flight's speed: "
          f"{'met' if ok else 'NOT met'}")


def compare(trees: list[str], rounds: int, args) -> dict:
    """The benchmark once per tree per round, each in its own process, trees alternating."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--json", "--runs", str(args.runs),
           "--seconds", str(args.seconds), "--stacks", args.stacks] + (["--cpu"] if args.cpu
                                                                        else [])
    out = {t: [] for t in trees}
    for r in range(rounds):
        for t in trees:
            env = dict(os.environ, PYTHONPATH=os.pathsep.join(
                [t] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
            res = json.loads(subprocess.run(cmd, env=env, check=True, capture_output=True,
                                            text=True).stdout)
            out[t].append(res)
            print(f"round {r + 1}, {t}: load {res['machine'].get('loadavg_1m', '?')}, "
                  + ", ".join(f"{x['stack']} {x['case']} {x['ratio_to_ideal']:.2f}"
                              for x in res["rows"] if x["case"] != "ideal"), flush=True)
    print("medians of the rounds (speed / ideal):")
    for t in trees:
        rows = [x for x in out[t][0]["rows"] if x["case"] != "ideal"]
        meds = [statistics.median(next(y["ratio_to_ideal"] for y in res["rows"]
                                       if (y["stack"], y["case"]) == (x["stack"], x["case"]))
                                  for res in out[t]) for x in rows]
        print(f"  {t}: " + ", ".join(f"{x['stack']} {x['case']} {m:.2f}"
                                     for x, m in zip(rows, meds)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--stacks", default="lqr,indi")
    ap.add_argument("--cpu", action="store_true", help="the loop's CPU time, not wall time")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--src", help="comma-separated source trees to compare (A/B, alternating)")
    ap.add_argument("--rounds", type=int, default=3, help="with --src: rounds per tree")
    args = ap.parse_args()
    if args.src:
        compare([t for t in args.src.split(",") if t], args.rounds, args)
        return
    if args.cpu:  # simulate's wall_s then reads the thread's CPU clock
        _simulate.time = types.SimpleNamespace(perf_counter=time.thread_time)
    stacks = [s for s in args.stacks.split(",") if s]
    result = {"machine": _bench.machine(), "seconds": args.seconds,
              "src": str(Path(quadmrac.__file__).parent),
              "rows": measure(stacks, args.runs, args.seconds), "target": TARGET,
              "cpu": args.cpu}
    _bench.emit(result, args.json, _text)


if __name__ == "__main__":
    main()
