"""Env steps per second of quadmrac.gym (issue 13 item 2): one QuadmracTrackEnv, and the
vectorised env with 256 vehicles.

Both fly the ``helical`` scenario (20 s, dt 1 ms, env step 10 ms = 10 plant steps) with the
default action (thrust + body rates through the compiled P rate loop), seeded resets (the
random initial offset), and a fixed action table of small random rates around hover thrust,
so the vehicles lift off and fly (not resting on the ground). Resets are counted in: the
single env is reset when its episode ends, the vector env autoresets.

- single: ``env.step`` calls per second of the raw env (no gymnasium.make wrappers), Python
  included;
- vector: ``num_envs`` x ``envs.step`` calls per second (env-steps/s), Python included; and
  the same steps over the time spent in the compiled parallel kernel alone (``Fleet.run``);
  The vector env's default is ``threads=1`` (one Numba thread runs the parallel kernel);
- vector, all threads: the same with ``threads=None`` (all of NUMBA_NUM_THREADS), which is
  slower when the other cores are busy: each parallel step waits for every thread to be
  scheduled.

Each figure is the median of ``--runs`` timed runs of ``--seconds`` each, after a warm-up
(compilation or Numba cache load). The machine line gives the load average: the machine is
shared, and the figures move with the load.

With ``--sensors PRESET`` (issue 18: ``mocap``, ``rtk``, ``vio`` or ``ideal``), the single and
the vector env (threads=1) again with the scenario's sensors and estimator (``[sensors]
preset``, the EKF unless ideal) flown every plant step, in the same round robin: the cost of
the sensing in the gym.

Targets (issue 13): single >= 20,000 steps/s; 256 vehicles >= 200,000 env-steps/s.

Run: python benchmarks/gym_speed.py [--runs 5] [--seconds 2] [--vehicles 256]
[--sensors mocap] [--json]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import _bench
from quadmrac import load_scenario
from quadmrac.gym import QuadmracTrackEnv, QuadmracTrackVectorEnv

TARGET_SINGLE, TARGET_VECTOR = 20_000, 200_000


def _actions(n_a: int, hover0: float, rows: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-0.05, 0.05, (rows, n_a))
    a[:, 0] += hover0 + 0.02  # a little above hover thrust: it climbs off the ground
    return a


def scenario(sensors: str | None):
    """``helical``, or ``helical`` with the sensors of a preset (issue 18)."""
    if sensors is None:
        return "helical"
    from quadmrac.sensor_settings import parse

    return load_scenario("helical").with_(sensing=parse({"preset": sensors}, None))


def single(seconds: float, sc="helical") -> float:
    env = QuadmracTrackEnv(sc)
    env.reset(seed=0)
    acts = _actions(4, env.hover_action()[0], 1000)
    for a in acts[:100]:  # warm-up
        env.step(a)
    env.reset(seed=1)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            n += 1
            if term or trunc:
                env.reset()
    return n / (time.perf_counter() - t0)


def vector(seconds: float, n_env: int, threads=1, sc="helical") -> tuple[float, float]:
    """(env-steps/s of envs.step, env-steps/s of the time spent in the compiled kernel)."""
    envs = QuadmracTrackVectorEnv(n_env, sc, threads=threads)
    envs.reset(seed=0)
    h = envs.hover_actions()[0, 0]
    acts = [_actions(4, h, n_env, seed=s) for s in range(50)]
    for a in acts:  # warm-up
        envs.step(a)
    envs.reset(seed=1)
    f = envs.fleet
    run, in_kernel = f.run, [0.0]

    def timed_run(active, threads):
        t = time.perf_counter()
        run(active, threads)
        in_kernel[0] += time.perf_counter() - t

    f.run = timed_run
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for a in acts:
            envs.step(a)
            n += 1
    return n * n_env / (time.perf_counter() - t0), n * n_env / in_kernel[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--vehicles", type=int, default=256)
    ap.add_argument("--sensors", choices=("ideal", "mocap", "rtk", "vio"), default=None,
                    help="also measure with this [sensors] preset (issue 18)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    m = _bench.machine()
    s, v, k, vs, loads, ss, vv = [], [], [], [], [], [], []
    sens = scenario(args.sensors) if args.sensors else None
    for _ in range(args.runs):  # round robin: a burst of load hits all figures alike
        s.append(single(args.seconds))
        full, kern = vector(args.seconds, args.vehicles)
        v.append(full)
        k.append(kern)
        vs.append(vector(args.seconds, args.vehicles, threads=None)[0])
        if sens is not None:
            ss.append(single(args.seconds, sens))
            vv.append(vector(args.seconds, args.vehicles, sc=sens)[0])
        loads.append(os.getloadavg()[0])
    res = {"machine": m, "single": _bench.stats(s), "vector": _bench.stats(v),
           "vector_kernel": _bench.stats(k), "vector_all_threads": _bench.stats(vs),
           "vehicles": args.vehicles, "loadavg_1m_during": loads,
           "runs": {"single": s, "vector": v, "kernel": k, "vector_all_threads": vs}}
    if sens is not None:
        res.update(sensors=args.sensors, single_sensors=_bench.stats(ss),
                   vector_sensors=_bench.stats(vv))
        res["runs"].update(single_sensors=ss, vector_sensors=vv)

    def text(r):
        print(_bench.machine_line(r["machine"]))
        print(f"load average (1 min) during the runs: "
              f"{', '.join(f'{x:.2f}' for x in r['loadavg_1m_during'])}")
        sm, vm, km = r["single"]["median"], r["vector"]["median"], r["vector_kernel"]["median"]
        print(f"single env: {sm:,.0f} steps/s (min {r['single']['min']:,.0f}, max "
              f"{r['single']['max']:,.0f}); target {TARGET_SINGLE:,}: "
              f"{'met' if sm >= TARGET_SINGLE else 'missed'} ({sm / TARGET_SINGLE:.2f}x)")
        print(f"vector env, {r['vehicles']} vehicles: {vm:,.0f} env-steps/s (min "
              f"{r['vector']['min']:,.0f}, max {r['vector']['max']:,.0f}); target "
              f"{TARGET_VECTOR:,}: {'met' if vm >= TARGET_VECTOR else 'missed'} "
              f"({vm / TARGET_VECTOR:.2f}x); kernel alone {km:,.0f}")
        vsm = r["vector_all_threads"]
        print(f"vector env, threads=None ({r['machine']['numba_threads']} threads): "
              f"{vsm['median']:,.0f} env-steps/s (min "
              f"{vsm['min']:,.0f}, max {vsm['max']:,.0f})")
        if "sensors" in r:
            a, b = r["single_sensors"]["median"], r["vector_sensors"]["median"]
            print(f"with sensors '{r['sensors']}' (EKF unless ideal): single {a:,.0f} steps/s "
                  f"({a / sm:.2f}x without), vector {b:,.0f} env-steps/s ({b / vm:.2f}x)")

    _bench.emit(res, args.json, text)


if __name__ == "__main__":
    main()
