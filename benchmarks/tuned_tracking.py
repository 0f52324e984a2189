"""Settled position RMSE (t >= 5 s) of stacks on the five shipped scenarios, by profile.

Run: python benchmarks/tuned_tracking.py [--profile tuned] [--stacks lqr,mrac,se3]
"""

from __future__ import annotations

import argparse

import numpy as np

from quadmrac import load_scenario, simulate
from quadmrac.world.scenario import scenario_names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="tuned")
    ap.add_argument("--stacks", default="lqr,mrac,se3")
    args = ap.parse_args()
    print(f"{'scenario':22s} {'stack':8s} {'settled [cm]':>12s} {'max [cm]':>9s} {'sat':>6s}")
    for name in scenario_names():
        sc = load_scenario(name)
        for stack in args.stacks.split(","):
            log = simulate(sc, stack, profile=args.profile)
            s = log.t >= min(5.0, log.t[-1])
            e = np.linalg.norm(log.state[s, :3] - log.pos_des[s], axis=1)
            w = log.rotor_speeds
            sat = np.mean(np.any((w <= 1e-9) | (w >= sc.params.w_max * (1 - 1e-9)), axis=1))
            note = f"  DIVERGED: {log.diverged_reason}" if log.diverged else ""
            print(f"{name:22s} {stack:8s} {100 * np.sqrt(np.mean(e ** 2)):12.2f} "
                  f"{100 * e.max():9.2f} {sat:6.3f}{note}")


if __name__ == "__main__":
    main()
