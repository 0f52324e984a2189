"""Closed-loop steps per second of one flight, per controller stack (issue 6, item 1).

The ``main`` survey scenario (123.8 s at dt = 1 ms: 123,828 plant steps) is flown with each
stack through the public ``quadmrac.sim.simulate.simulate``; after one uncounted warm-up flight
per stack (compilation or Numba cache load, weights loading) ``--runs`` rounds are timed,
each flying every stack once (round robin, so that a burst of load on the shared machine
hits all stacks alike). Two figures per stack, each the median over the rounds:

- closed loop: plant steps / the time of the compiled flight loop alone (``FlightLog.wall_s``,
  which ``simulate`` measures around ``_fly``);
- end to end: plant steps / the wall time of the whole ``simulate()`` call (preparation of the
  trajectory, disturbance and controller arrays, the loop, FlightLog assembly).

``--profile`` adds where the time of one plant step goes, from the best (fastest) run of each,
since load on the shared machine only ever adds time: the whole step (best closed-loop run),
the RK4 step alone (a compiled loop of ``plant.rk4_step_into`` as ``_fly`` calls it), the
controller kernels amortised over their rates (the medians of ``controller_latency.py``:
position law every ``pos_every`` steps, attitude law and allocation every ``att_every``
steps), and the rest of the loop (logging, divergence checks, indexing) as the remainder.

Target (issue 6): one nnmrac-online flight >= 200,000 closed-loop steps/s.

Run: python benchmarks/flight_speed.py [--runs 7] [--profile] [--json]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import njit

import _bench
from quadmrac.model.plant import rk4_step_into, hover_state
from quadmrac.world.scenario import load_scenario
from quadmrac.sim.simulate import _prepare, simulate

TARGET = {"nnmrac-online": 200_000}


@njit(cache=False)
def _rk4_loop(x0, w, p, dt, n, force, torque):
    x = x0.copy()
    xn = np.empty_like(x)
    work = np.empty((5, x.size))
    for k in range(n):
        rk4_step_into(x, w, p, dt, force[k], torque[k], xn, work)
        x[:] = xn
    return x


def rk4_ns_per_step(sc, runs: int) -> float:
    """One RK4 plant step as the flight loop calls it (same parameters, forces as arrays)."""
    n = 200_000
    p = sc.params.to_array()
    x0 = hover_state((0.0, 0.0, 9.0))
    w = np.full(4, sc.params.hover_rotor_speed) * np.array([1.001, 0.999, 1.0, 1.0])
    zeros = np.zeros((n, 3))
    t = _bench.timed(lambda: _rk4_loop(x0, w, p, sc.dt, n, zeros, zeros), runs)
    return min(t) / n * 1e9  # best of runs: load on the machine only ever adds time


def measure(sc, names: list[str], weights, runs: int) -> list[dict]:
    """Round robin: run r flies every stack once, so that a burst of load on the shared
    machine hits all stacks alike rather than one."""
    for name in names:
        simulate(sc, name, weights=weights)  # warm-up: compile / load the cache
    loop = {n: [] for n in names}
    e2e = {n: [] for n in names}
    last = {}
    for _ in range(runs):
        for name in names:
            t0 = time.perf_counter()
            log = simulate(sc, name, weights=weights)
            e2e[name].append(time.perf_counter() - t0)
            loop[name].append(log.wall_s)
            last[name] = log
    rows = []
    for name in names:
        log = last[name]
        steps = round(sc.duration / sc.dt)
        if log.diverged:
            steps = int(round(log.diverged_time / sc.dt))
        rows.append({"stack": name, "steps": steps, "diverged": bool(log.diverged),
                     "loop_s": _bench.stats(loop[name]), "end_to_end_s": _bench.stats(e2e[name]),
                     "loop_steps_per_s": steps / statistics.median(loop[name]),
                     "end_to_end_steps_per_s": steps / statistics.median(e2e[name]),
                     "best_loop_steps_per_s": steps / min(loop[name])})
    return rows


def profile(sc, rows: list, weights, runs: int) -> dict:
    import controller_latency as cl

    rk4 = rk4_ns_per_step(sc, runs)
    out = {"rk4_ns_per_step": rk4, "stacks": {}}
    for r in rows:
        prep = _prepare(sc, r["stack"], None, weights)
        lat = cl.measure(r["stack"], weights, passes=5)
        k = lat["kernels_us"]
        pos_us = k["position"]["median"] + (k["conversion"]["median"] if k["conversion"] else 0)
        if k["attitude"] is None:  # no attitude law: allocation at the position rate
            ctrl_ns = (pos_us + k["allocation"]["median"]) * 1e3 / prep["pos_every"]
        else:
            ctrl_ns = (pos_us * 1e3 / prep["pos_every"]
                       + (k["attitude"]["median"] + k["allocation"]["median"]) * 1e3
                       / prep["att_every"])
        total = 1e9 / r["best_loop_steps_per_s"]  # best against best (see rk4_ns_per_step)
        out["stacks"][r["stack"]] = {
            "ns_per_step": total, "rk4_ns": rk4, "controller_ns": ctrl_ns,
            "rest_ns": total - rk4 - ctrl_ns, "pos_every": prep["pos_every"],
            "att_every": prep["att_every"], "log_every": prep["log_every"]}
    return out


def _text(r: dict) -> None:
    print(f"one flight, scenario {r['scenario']} ({r['duration_s']:.1f} s, dt {r['dt']} s, "
          f"{r['steps']:,} plant steps), median of {r['runs']} runs after a warm-up")
    print(f"  {_bench.machine_line(r['machine'])}")
    print(f"  {'stack':<24}{'closed loop':>16}{'(best)':>10}{'end to end':>16}"
          f"{'loop ms':>10}{'e2e ms':>9}")
    for s in r["stacks"]:
        print(f"  {s['stack']:<24}{s['loop_steps_per_s']:>12,.0f} /s{s['best_loop_steps_per_s']:>10,.0f}"
              f"{s['end_to_end_steps_per_s']:>14,.0f} /s{s['loop_s']['median'] * 1e3:>10.1f}"
              f"{s['end_to_end_s']['median'] * 1e3:>9.1f}" + ("  DIVERGED" if s["diverged"] else ""))
    for name, target in TARGET.items():
        for s in r["stacks"]:
            if s["stack"] == name:
                ok = s["loop_steps_per_s"] >= target
                print(f"  target {name} >= {target:,} closed-loop steps/s: "
                      f"{'met' if ok else 'MISSED'} ({s['loop_steps_per_s'] / target:.1f}x)")
    if "profile" in r:
        p = r["profile"]
        print(f"  where one plant step goes (ns, best runs; RK4 alone {p['rk4_ns_per_step']:.0f} ns):")
        for name, d in p["stacks"].items():
            print(f"    {name:<24} total {d['ns_per_step']:6.0f} = RK4 {d['rk4_ns']:5.0f}"
                  f" + controller {d['controller_ns']:5.0f} (pos every {d['pos_every']},"
                  f" att every {d['att_every']}) + rest of loop {d['rest_ns']:5.0f}"
                  f" (log every {d['log_every']})")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="timed flights per stack (median)")
    ap.add_argument("--scenario", default="main")
    ap.add_argument("--stacks", nargs="*", default=None)
    ap.add_argument("--weights", default=None, help="weights folder (default: shipped)")
    ap.add_argument("--profile", action="store_true", help="split one step into its parts")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    weights = _bench.load_weights_or_none(args.weights)
    rows = measure(sc, _bench.stacks_for(weights, args.stacks), weights, args.runs)
    result = {"machine": _bench.machine(), "scenario": sc.name, "duration_s": sc.duration,
              "dt": sc.dt, "steps": round(sc.duration / sc.dt), "runs": args.runs,
              "stacks": rows}
    if args.profile:
        result["profile"] = profile(sc, rows, weights, args.runs)
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
