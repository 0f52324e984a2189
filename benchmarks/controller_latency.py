"""Controller update latency per stack: median and 99th percentile, in microseconds.

One controller update is what the flight loop (``quadmrac.sim.simulate._fly``) runs at a position
tick: the position law with the conversion block (``stack.position_tick``), the attitude law
(``stack.attitude_tick``) and the allocation
(``plant.rotor_speeds_from_controls``). A compiled (@njit) harness below calls exactly these
compiled functions, in the loop's order, on realistic inputs: the states, desired positions,
velocities and headings logged by a real flight of the ``main`` survey with the same stack
(6192 samples, replayed ``--passes`` times; the controller's own state, reference models,
adaptive parameters and, for nnmrac-online, the network weights evolve as in flight).

Two clocks, both given in the output:
- per call: ``clock_gettime(CLOCK_MONOTONIC)`` called from the compiled code through ctypes
  (a numba-compatible clock, ~10 ns a read); the median cost of one read pair is measured
  and subtracted from every sample. Gives the median and the 99th percentile of one update
  and of each kernel alone;
- per block: 1000 updates in one compiled call timed from Python with
  ``time.perf_counter_ns`` and divided by 1000 (no clock inside the loop; the mean of a
  block, so its p99 is the p99 of block means, not of single calls).

Target (issue 6): <= 5 us median for every stack.

Run: python benchmarks/controller_latency.py [--passes 20] [--json]
"""

from __future__ import annotations

import argparse
import ctypes
import time

import numpy as np
from numba import njit

import _bench
from quadmrac.control import stacks
from quadmrac.model.plant import rotor_speeds_from_controls
from quadmrac.world.scenario import load_scenario
from quadmrac.sim.simulate import _prepare, simulate

TARGET_US = 5.0
BLOCK = 1000

_libc = ctypes.CDLL(None, use_errno=True)
_clock_gettime = _libc.clock_gettime
_clock_gettime.argtypes = [ctypes.c_int, ctypes.c_void_p]
_clock_gettime.restype = ctypes.c_int
CLOCK_MONOTONIC = 1


@njit(cache=False)
def _now(ts):
    """Monotonic clock in ns, callable from compiled code (``ts``: int64 scratch of 2)."""
    _clock_gettime(CLOCK_MONOTONIC, ts.ctypes.data)
    return ts[0] * 1_000_000_000 + ts[1]


@njit(cache=False)
def _clock_pair_ns(n):
    ts = np.zeros(2, np.int64)
    out = np.empty(n, np.int64)
    for i in range(n):
        a = _now(ts)
        b = _now(ts)
        out[i] = b - a
    return out


# mode: 0 no clock (block timing from Python), 1 one clock pair around each kernel,
#       2 one clock pair around the whole update. Columns of ``out``: position law with
#       the conversion (stacks.position_tick), unused, attitude law,
#       allocation, whole update (mode 2).
@njit(cache=False)
def _updates(mode, j0, count, pos_law, att_law, online, p_nom, pos_cfg, pos_st, att_cfg,
             att_st, att_mem, pW1, pb1, pW2, pb2, pxmin, pxmax, pymin, pymax, lr,
             aW1, ab1, aW2, ab2, axmin, axmax, aymin, aymax, u_lim,
             states, pd, vd, yaw, out):
    n = states.shape[0]
    ts = np.zeros(2, np.int64)
    uv = np.zeros(3)
    q_d = np.zeros(4)
    q_d[0] = 1.0
    v = np.zeros(3)
    u = np.zeros(4)
    w = np.zeros(4)
    xin = np.zeros(pW1.shape[1])
    yout = np.zeros(pW2.shape[0])
    err = np.zeros(pW2.shape[0])
    acc = 0.0
    t0 = t1 = t2 = t3 = t4 = 0
    for c in range(count):
        j = (j0 + c) % n
        x = states[j]
        if mode == 1:
            t0 = _now(ts)
        elif mode == 2:
            t0 = _now(ts)
        u[0] = stacks.position_tick(pos_law, online, p_nom, pos_cfg, pos_st, pW1, pb1, pW2,
                                    pb2, pxmin, pxmax, pymin, pymax, lr, x, pd[j], vd[j],
                                    yaw[j], uv, q_d, xin, yout, err)
        if mode == 1:
            t1 = _now(ts)
            t2 = t1  # the conversion runs inside stacks.position_tick
        stacks.attitude_tick(att_law, p_nom, att_cfg, att_st, att_mem, aW1, ab1, aW2, ab2,
                             axmin, axmax, aymin, aymax, u_lim, x, q_d, v, u)
        if mode == 1:
            t3 = _now(ts)
        rotor_speeds_from_controls(u, p_nom, w)
        if mode == 1:
            t4 = _now(ts)
            out[c, 0] = t1 - t0
            out[c, 1] = t2 - t1
            out[c, 2] = t3 - t2
            out[c, 3] = t4 - t3
        elif mode == 2:
            t4 = _now(ts)
            out[c, 4] = t4 - t0
        acc += w[0] + w[1] + w[2] + w[3]  # keep the work observable
    return acc


def _inputs(name: str, weights) -> tuple[list, tuple]:
    """The kernels' arrays (fresh copies, as a flight starts) and a flight's logged inputs."""
    sc = load_scenario("main")
    log = simulate(sc, name, weights=weights)
    prep = _prepare(sc, name, None, weights)
    a = {k: np.array(v, copy=True) for k, v in prep["arrays"].items()}
    info = prep["info"]
    args = [info.position_law, info.attitude_law, info.online, a["p_nom"], a["pos_cfg"],
            a["pos_st"], a["att_cfg"], a["att_st"], a["att_mem"],
            a["pW1"], a["pb1"], a["pW2"], a["pb2"], a["pxmin"], a["pxmax"], a["pymin"],
            a["pymax"], prep["lr"], a["aW1"], a["ab1"], a["aW2"], a["ab2"], a["axmin"],
            a["axmax"], a["aymin"], a["aymax"], prep["u_lim"]]
    flight = (np.ascontiguousarray(log.state), np.ascontiguousarray(log.pos_des),
              np.ascontiguousarray(log.vel_des), np.ascontiguousarray(log.yaw_des))
    return args, flight


def _pct(a, q) -> float:
    return float(np.percentile(a, q))


def measure(name: str, weights, passes: int = 20) -> dict:
    args, flight = _inputs(name, weights)
    n = flight[0].shape[0]
    total = passes * n
    out = np.zeros((total, 5), np.int64)
    _updates(1, 0, min(n, 2000), *args, *flight, out)  # compile and warm up
    overhead = float(np.median(_clock_pair_ns(100_000)))

    res = {"stack": name, "samples": total, "flight_samples": n,
           "clock_pair_overhead_ns": overhead}
    # whole update, one clock pair each
    _updates(2, 0, total, *args, *flight, out)
    whole = np.maximum(out[:, 4] - overhead, 0) / 1e3
    res["update_us"] = {"median": float(np.median(whole)), "p99": _pct(whole, 99),
                        "p99_9": _pct(whole, 99.9), "mean": float(whole.mean())}
    # each kernel alone
    _updates(1, 0, total, *args, *flight, out)
    kernels = {}
    for col, kname in enumerate(("position", "conversion", "attitude", "allocation")):
        if kname == "conversion":
            kernels[kname] = None  # inside stacks.position_tick, timed with the position law
            continue
        d = np.maximum(out[:, col] - overhead, 0) / 1e3
        kernels[kname] = {"median": float(np.median(d)), "p99": _pct(d, 99)}
    res["kernels_us"] = kernels
    # blocks of BLOCK updates timed from Python
    blocks = []
    j = 0
    for _ in range(max(1, total // BLOCK)):
        t0 = time.perf_counter_ns()
        _updates(0, j, BLOCK, *args, *flight, out)
        blocks.append((time.perf_counter_ns() - t0) / BLOCK / 1e3)
        j = (j + BLOCK) % n
    blocks = np.array(blocks)
    res["block_mean_us"] = {"median": float(np.median(blocks)), "p99": _pct(blocks, 99),
                            "blocks": int(blocks.size), "calls_per_block": BLOCK}
    res["meets_target"] = res["update_us"]["median"] <= TARGET_US
    return res


def _text(r: dict) -> None:
    print("controller update latency (position law + conversion + attitude law + allocation),")
    print(f"  {r['passes']} passes over a logged `main` flight per stack; "
          f"{_bench.machine_line(r['machine'])}")
    print(f"  per call: clock_gettime via ctypes in the compiled harness, clock-pair overhead "
          f"subtracted; per block: {BLOCK} calls timed by perf_counter_ns / {BLOCK}")
    hdr = (f"  {'stack':<24}{'median us':>10}{'p99 us':>9}{'p99.9 us':>10}"
           f"{'| position':>12}{'convert':>9}{'attitude':>10}{'alloc':>8}{'| block us':>11}"
           f"{'blk p99':>9}")
    print(hdr)
    for s in r["stacks"]:
        k = s["kernels_us"]

        def cell(x, w):
            return f"{'(in pos)' if x is None else format(x['median'], '.3f'):>{w}}"

        print(f"  {s['stack']:<24}{s['update_us']['median']:>10.3f}{s['update_us']['p99']:>9.3f}"
              f"{s['update_us']['p99_9']:>10.3f}  {cell(k['position'], 10)}"
              f"{cell(k['conversion'], 9)}{cell(k['attitude'], 10)}{cell(k['allocation'], 8)}"
              f"  {s['block_mean_us']['median']:>9.3f}{s['block_mean_us']['p99']:>9.3f}")
    ok = all(s["meets_target"] for s in r["stacks"])
    print(f"  target <= {TARGET_US} us median for every stack: {'met' if ok else 'MISSED'}"
          f"  (kernel columns: medians of each kernel alone; clock pair "
          f"{r['stacks'][0]['clock_pair_overhead_ns']:.0f} ns)")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", type=int, default=20,
                    help="replays of the logged flight (6192 updates each)")
    ap.add_argument("--stacks", nargs="*", default=None)
    ap.add_argument("--weights", default=None, help="weights folder (default: shipped)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    weights = _bench.load_weights_or_none(args.weights)
    result = {"machine": _bench.machine(), "passes": args.passes, "target_us": TARGET_US,
              "stacks": [measure(n, weights, args.passes)
                         for n in _bench.stacks_for(weights, args.stacks)]}
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
