"""Speed of the RK4 plant step.

Three figures, each the median of several timed runs after a warm-up (compilation excluded):
- one vehicle, a Python loop calling ``Quadrotor.step`` (the path a Python controller uses);
- one vehicle, a loop compiled with Numba calling ``plant._rk4_step`` (the floor: no Python);
- 1000 vehicles, ``Quadrotor.step_batch`` called from a Python loop (vehicle-steps per second).

Targets (issue 2): >= 100k steps/s for one vehicle, >= 1M vehicle-steps/s for the batch.

Run: python benchmarks/plant_step.py [--runs 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np
from numba import njit

from quadmrac.model import plant as plant_mod
from quadmrac.model.plant import Quadrotor, hover_state

DT = 1e-3


@njit(cache=True)
def _compiled_loop(x, w, p, dt, n, force, torque):
    a = x.copy()
    b = np.empty_like(x)
    for _ in range(n):
        plant_mod._rk4_step(a, w, p, dt, force, torque, b)
        a, b = b, a
    return a


def python_loop(quad, x, w, n):
    for _ in range(n):
        x = quad.step(x, w, DT)
    return x


def batch_loop(quad, x, w, n):
    for _ in range(n):
        x = quad.step_batch(x, w, DT)
    return x


def timed(fn, runs):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7, help="timed runs per figure (median, >= 5)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of text")
    args = ap.parse_args(argv)
    runs = max(5, args.runs)

    quad = Quadrotor(model="rigid_body")  # the more expensive of the two models
    w_hover = quad.params.hover_rotor_speed
    x0 = hover_state((0.0, 0.0, 50.0))
    w = np.array([1.01, 0.99, 1.0, 1.0]) * w_hover
    zero3 = np.zeros(3)

    n_py, n_jit, n_batch, vehicles = 50_000, 1_000_000, 100, 1000
    rng = np.random.default_rng(0)
    xb = np.tile(x0, (vehicles, 1))
    wb = w_hover * (1 + rng.uniform(-0.02, 0.02, (vehicles, 4)))

    # warm-up: compile (or load the cache) and touch every path once
    python_loop(quad, x0, w, 100)
    _compiled_loop(x0, w, quad.p, DT, 100, zero3, zero3)
    batch_loop(quad, xb, wb, 2)

    t_py = timed(lambda: python_loop(quad, x0, w, n_py), runs)
    t_jit = timed(lambda: _compiled_loop(x0, w, quad.p, DT, n_jit, zero3, zero3), runs)
    t_batch = timed(lambda: batch_loop(quad, xb, wb, n_batch), runs)

    result = {
        "python_loop_steps_per_s": n_py / t_py,
        "compiled_loop_steps_per_s": n_jit / t_jit,
        "batch_vehicles": vehicles,
        "batch_vehicle_steps_per_s": n_batch * vehicles / t_batch,
        "runs": runs,
        "model": quad.params.model,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
                   f"Python {platform.python_version()}",
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"RK4 plant step ({result['model']} model), median of {runs} runs, {result['machine']}")
        rows = [
            ("one vehicle, Python loop -> Quadrotor.step", result["python_loop_steps_per_s"], "steps/s"),
            ("one vehicle, compiled loop -> _rk4_step", result["compiled_loop_steps_per_s"], "steps/s"),
            (f"{vehicles} vehicles, Python loop -> step_batch", result["batch_vehicle_steps_per_s"],
             "vehicle-steps/s"),
        ]
        for label, value, unit in rows:
            print(f"  {label:<44} {value:>12,.0f} {unit}")
        print("  targets: >= 100,000 steps/s one vehicle, >= 1,000,000 vehicle-steps/s batch")
    return result


if __name__ == "__main__":
    main()
