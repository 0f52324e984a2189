"""Closed-loop speed: a full survey flight (`main`, ~124 s at 1 kHz) per controller stack.

Run by hand: ``python benchmarks/closed_loop.py [--runs 7]``. Prints the median wall time of
the compiled loop (simulate() around it included: trajectory sampling, log assembly) and the
closed-loop plant steps per second. The first, compiling run is not counted.
"""

from __future__ import annotations

import argparse
import statistics
import time

from quadmrac.control.stacks import STACKS
from quadmrac.world.scenario import load_scenario
from quadmrac.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--scenario", default="main")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    steps = round(sc.duration / sc.dt)
    print(f"scenario {sc.name}: {sc.duration:.1f} s, dt {sc.dt} s, {steps} plant steps")
    for name in STACKS:
        simulate(sc, name)  # compile / warm up
        walls = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            simulate(sc, name)
            walls.append(time.perf_counter() - t0)
        med = statistics.median(walls)
        print(f"  {name:<16} median {med * 1e3:8.1f} ms over {args.runs} runs"
              f"  ({steps / med / 1e3:8.0f} k steps/s, {sc.duration / med:6.0f}x real time)")


if __name__ == "__main__":
    main()
