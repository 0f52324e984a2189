"""Vehicle-steps per second of ``simulate_batch`` for 1, 100 and 1000 vehicles (issue 6, item 2).

Each vehicle flies the first ``--duration`` seconds (default 10 s: 10,000 plant steps) of the
``main-unmatched-fast`` scenario with its own mass (uniform within +-20 % of nominal) and its
own disturbance (a world-frame force A sin(3 t + phi) on x, y, z, A uniform in [0.5, 1.5] N,
phi uniform in [0, 2 pi)), all with the same controller stack; seed 0, so the fleet is the same
on every run. After a warm-up batch of 2 vehicles (compilation or cache load), each batch size
is timed ``--runs`` times. Two figures, medians over the runs:

- kernel: vehicles x steps / the time of the compiled, parallel ``_fly_batch`` call alone
  (``simulate_batch`` records it: every FlightLog's ``wall_s`` is that time / vehicles);
- end to end: vehicles x steps / the wall time of the whole ``simulate_batch`` call, which
  also prepares every vehicle's arrays in Python (trajectory, disturbance, controller gains)
  and assembles the FlightLogs.

Memory: the batch holds, per vehicle, the reference rows at the position rate (15 floats
each), the laws' arrays, the world's table and the logs at the log rate, once in the
per-vehicle preparation and once stacked. The estimate (from the arrays ``_prepare`` makes
for one vehicle) is printed, a batch above ``--max-gb`` is refused, and the peak RSS is
reported.

Target (issue 6, 2-core machine): a batch of 1000 >= 2,000,000 vehicle-steps/s.

Run: python benchmarks/batch_speed.py [--runs 3] [--sizes 1 100 1000] [--stacks lqr ...]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import numpy as np

import _bench
from quadmrac.world.disturbances import AXES, Disturbance, Sine
from quadmrac.world.scenario import load_scenario
from quadmrac.sim.simulate import _prepare, simulate_batch

TARGET = 2_000_000
TARGET_SIZE = 1000


def fleet(n: int, duration: float, seed: int = 0) -> list:
    base = load_scenario("main-unmatched-fast")
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        m = base.params.m * rng.uniform(0.8, 1.2)
        amp = rng.uniform(0.5, 1.5)
        phase = rng.uniform(0.0, 2.0 * np.pi)
        dist = Disturbance([Sine(amp, 3.0, phase, "force", AXES)])
        out.append(base.with_(name=f"{base.name}-{i}", params=base.params.with_(m=m),
                              disturbance=dist, duration=duration))
    return out


def _nbytes(obj) -> int:
    """Bytes of the NumPy arrays in a prepared flight (dicts, Law / World tuples, arrays)."""
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, dict):
        return sum(_nbytes(v) for v in obj.values())
    if isinstance(obj, tuple):
        return sum(_nbytes(v) for v in obj)
    return 0


def bytes_per_vehicle(sc, name: str, duration: float, weights) -> int:
    """Estimated bytes per vehicle: the arrays ``_prepare`` makes for one vehicle (reference
    rows at the position rate, the laws' arrays, the world, the log buffers), once prepared
    and once stacked for the batch kernel, plus the FlightLog's columns that are new arrays
    (time, desired position / velocity / yaw, the adaptive columns: about 11 + the log width
    floats per log sample)."""
    prep = _prepare(sc, name, duration, weights)
    keys = ("arrays", "pos_law", "att_law", "world")
    per_prep = sum(_nbytes(prep[k]) for k in keys)
    n_log = prep["arrays"]["log_x"].shape[0]
    width = prep["arrays"]["log_pos"].shape[1] + prep["arrays"]["log_att"].shape[1]
    return 2 * per_prep + 8 * n_log * (1 + 3 + 3 + 1 + width)


def max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(name: str, sizes, weights, runs: int, duration: float, max_gb: float) -> dict:
    simulate_batch(fleet(2, 1.0), name, weights=weights)  # warm-up
    rows = []
    for n in sizes:
        scs = fleet(n, duration)
        est = bytes_per_vehicle(scs[0], name, duration, weights) * n
        if est > max_gb * 2 ** 30:
            rows.append({"vehicles": n, "skipped": f"estimated {est / 2 ** 30:.1f} GB > "
                                                   f"--max-gb {max_gb}"})
            continue
        kern, e2e = [], []
        diverged = 0
        for _ in range(runs):
            t0 = time.perf_counter()
            logs = simulate_batch(scs, name, weights=weights)
            e2e.append(time.perf_counter() - t0)
            kern.append(logs[0].wall_s * n)
            diverged = sum(lg.diverged for lg in logs)
            del logs
        steps = round(duration / scs[0].dt) * n
        rows.append({"vehicles": n, "vehicle_steps": steps, "diverged": diverged,
                     "kernel_s": _bench.stats(kern), "end_to_end_s": _bench.stats(e2e),
                     "kernel_vehicle_steps_per_s": steps / statistics.median(kern),
                     "end_to_end_vehicle_steps_per_s": steps / statistics.median(e2e),
                     "prepare_finish_ms_per_vehicle":
                         (statistics.median(e2e) - statistics.median(kern)) / n * 1e3,
                     "estimated_mb": est / 2 ** 20, "max_rss_mb": max_rss_mb()})
    return {"stack": name, "sizes": rows}


def _text(r: dict) -> None:
    print(f"simulate_batch, {r['duration_s']:g} s of main-unmatched-fast per vehicle (varied mass "
          f"and disturbance), median of {r['runs']} runs after a warm-up")
    print(f"  {_bench.machine_line(r['machine'])}")
    print(f"  {'stack':<24}{'vehicles':>9}{'kernel veh-steps/s':>20}{'end to end':>14}"
          f"{'kernel s':>10}{'e2e s':>8}{'prep ms/veh':>12}{'est MB':>8}{'maxRSS MB':>10}")
    for s in r["stacks"]:
        for row in s["sizes"]:
            if "skipped" in row:
                print(f"  {s['stack']:<24}{row['vehicles']:>9}  skipped: {row['skipped']}")
                continue
            print(f"  {s['stack']:<24}{row['vehicles']:>9}{row['kernel_vehicle_steps_per_s']:>20,.0f}"
                  f"{row['end_to_end_vehicle_steps_per_s']:>14,.0f}"
                  f"{row['kernel_s']['median']:>10.3f}{row['end_to_end_s']['median']:>8.2f}"
                  f"{row['prepare_finish_ms_per_vehicle']:>12.2f}{row['estimated_mb']:>8.0f}"
                  f"{row['max_rss_mb']:>10.0f}"
                  + (f"  ({row['diverged']} diverged)" if row["diverged"] else ""))
    for s in r["stacks"]:
        for row in s["sizes"]:
            if row["vehicles"] == TARGET_SIZE and "skipped" not in row:
                k, e = row["kernel_vehicle_steps_per_s"], row["end_to_end_vehicle_steps_per_s"]
                print(f"  target {TARGET_SIZE} vehicles >= {TARGET:,} vehicle-steps/s, "
                      f"{s['stack']}: kernel {'met' if k >= TARGET else 'MISSED'} "
                      f"({k / TARGET:.2f}x), end to end {'met' if e >= TARGET else 'MISSED'} "
                      f"({e / TARGET:.2f}x)")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[1, 100, 1000])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--stacks", nargs="*", default=None)
    ap.add_argument("--weights", default=None, help="weights folder (default: shipped)")
    ap.add_argument("--max-gb", type=float, default=4.0, help="refuse larger batches")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    weights = _bench.load_weights_or_none(args.weights)
    stacks = [measure(n, args.sizes, weights, args.runs, args.duration, args.max_gb)
              for n in _bench.stacks_for(weights, args.stacks)]
    result = {"machine": _bench.machine(), "duration_s": args.duration, "runs": args.runs,
              "target": TARGET, "stacks": stacks}
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
