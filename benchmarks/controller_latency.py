"""Controller update latency per stack: median and 99th percentile, in microseconds.

One controller update is what the flight loop (``quadmrac.sim.loop._fly``) runs when both
laws are due: the position law with its conversion block
(``position.tick(pos_law, x, ref_row, pcmd)``), the attitude law
(``attitude_tick(att_law, x, pcmd, acmd)``) and the allocation
(``plant.rotor_speeds_from_controls``), with the loop's hand-overs between them. A compiled
(@njit) harness below calls exactly these compiled functions, in the loop's order, on the
``Law`` values that ``quadmrac.sim.simulate._prepare`` builds for a flight, and on realistic
inputs: the states logged by a real flight of the ``main`` survey with the same stack and the
reference rows at the same times (``scenario.trajectory.sample(log.t).table()``: p, v, a,
jerk, yaw, yaw rate, yaw acceleration); 6192 samples, replayed ``--passes`` times. The laws'
own state (reference models, adaptive parameters, memories and, for nnmrac-online, the
network weights) evolves as in flight.

Two clocks, both given in the output:
- per call: ``clock_gettime(CLOCK_MONOTONIC)`` called from the compiled code through ctypes
  (a numba-compatible clock, ~10 ns a read); the median cost of one read pair is measured
  and subtracted from every sample. Gives the median and the 99th percentile of one update
  and of each kernel alone;
- per block: 1000 updates in one compiled call timed from Python with
  ``time.perf_counter_ns`` and divided by 1000 (no clock inside the loop; the mean of a
  block, so its p99 is the p99 of block means, not of single calls).

Target (issue 6): <= 5 us median for every stack (issue 11: also for the new laws,
``nnmrac-lyap`` (tuned only: ``--profile tuned``), ``l1`` and ``indi``, which are in the
stack table and so measured by default; ``--stacks se3 l1 indi`` for these alone). l1 and
indi run at their own 1 kHz tick in flight but are replayed here on the
50 Hz logged states like every other stack: their finite differences (INDI's accelerometer,
L1's predictor) then see 20 ms steps, which changes the values they compute, not the work.

The estimator (issue 18: ``--ekf``): one sensing step (``quadmrac.sensing.sense.sense``: the
IMU, position and heading sources and the estimator) per 1 kHz plant step on a moving true
state, for the presets mocap / rtk / vio and the estimators ekf (its default 200 Hz with an
output predictor at the IMU rate, and at the 1 kHz IMU rate) / complementary / truth (truth:
the sensors alone); per call (same clock) median, p99 and mean (the mean carries the replays of
delayed measurements). Target: <= 3 us median per IMU-rate EKF tick.

Run: python benchmarks/controller_latency.py [--passes 20] [--profile tuned]
     [--stacks nnmrac-lyap mrac] [--json]
     python benchmarks/controller_latency.py --ekf [--json]
(``--profile tuned`` times the tuned stacks, among them ``nnmrac-lyap``; the weights of a
neural tuned stack are the shipped tuned networks.)
"""

from __future__ import annotations

import argparse
import ctypes
import time

import numpy as np
from numba import njit

import _bench
from quadmrac.sim import loop
from quadmrac.control.law import CMD_QD, CMD_WIDTH, OUT_ATTITUDE, OUT_ROTORS
from quadmrac.model.plant import rotor_speeds_from_controls
from quadmrac.sensing.sense import sense
from quadmrac.world.scenario import load_scenario
from quadmrac.sim.simulate import _prepare, simulate
from quadmrac.sim.step import _noop_tick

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
#       the conversion (the law's tick), unused (the conversion runs inside the
#       position law), attitude law (its tick), allocation, whole update (mode 2).
# Compiled per stack with its laws' ticks bound in (by name: the ticks alone, timed).
def _updates_py(mode, j0, count, pos_law, att_law, has_att, p_nom, states, refs, out):
    n = states.shape[0]
    ts = np.zeros(2, np.int64)
    pcmd = np.zeros(CMD_WIDTH)
    pcmd[CMD_QD] = 1.0
    acmd = np.zeros(4)
    u = np.zeros(4)
    w = np.zeros(4)
    final = att_law.output if has_att else pos_law.output
    acc = 0.0
    t0 = t1 = t2 = t3 = t4 = 0
    for c in range(count):
        j = (j0 + c) % n
        x = states[j]
        if mode != 0:
            t0 = _now(ts)
        # the loop's order and hand-overs (quadmrac.sim.loop._fly)
        position_tick(pos_law, x, refs[j], pcmd)
        if pos_law.output == OUT_ATTITUDE:
            u[0] = pcmd[0]
        else:
            for i in range(4):
                u[i] = pcmd[i]
        if mode == 1:
            t1 = _now(ts)
            t2 = t1  # the conversion runs inside the position law's tick
        if has_att:
            attitude_tick(att_law, x, pcmd, acmd)
            if att_law.output == OUT_ROTORS:
                for i in range(4):
                    u[i] = acmd[i]
            else:
                for i in range(1, 4):
                    u[i] = acmd[i]
        if mode == 1:
            t3 = _now(ts)
        if final == OUT_ROTORS:
            for i in range(4):
                w[i] = u[i]
        else:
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


position_tick = attitude_tick = _noop_tick  # bound per stack (_inputs)


def _fresh(law):
    """A copy of a Law's arrays (the harness changes the state as a flight does)."""
    return law._replace(cfg=law.cfg.copy(), icfg=law.icfg.copy(), state=law.state.copy(),
                        work=law.work.copy())


def _inputs(name: str, weights, profile: str = "paper") -> tuple[list, tuple]:
    """The laws as a flight starts (fresh copies) and a real flight's states and reference
    rows at its log ticks."""
    sc = load_scenario("main")
    log = simulate(sc, name, weights=weights, profile=profile)
    prep = _prepare(sc, name, None, weights, profile)
    args = [_fresh(prep["pos_law"]), _fresh(prep["att_law"]),
            prep["stack"].attitude is not None, prep["arrays"]["p_nom"].copy()]
    refs = np.ascontiguousarray(sc.trajectory.sample(log.t).table())
    flight = (np.ascontiguousarray(log.state), refs)
    fns = loop.law_functions(prep["stack"].position, prep["stack"].attitude)
    updates = njit(cache=False)(loop._rebind(_updates_py, "_updates", **fns))
    return updates, args, flight


def _pct(a, q) -> float:
    return float(np.percentile(a, q))


def measure(name: str, weights, passes: int = 20, profile: str = "paper") -> dict:
    _updates, args, flight = _inputs(name, weights, profile)
    n = flight[0].shape[0]
    total = passes * n
    out = np.zeros((total, 5), np.int64)
    _updates(1, 0, min(n, 2000), *args, *flight, out)  # compile and warm up
    overhead = float(np.median(_clock_pair_ns(100_000)))

    has_att = bool(args[2])
    res = {"stack": name, "profile": profile, "samples": total, "flight_samples": n,
           "clock_pair_overhead_ns": overhead, "has_attitude_law": has_att}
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
            kernels[kname] = None  # inside the position law's tick, timed with it
            continue
        if kname == "attitude" and not has_att:
            kernels[kname] = None  # the position law outputs moments or rotor speeds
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
    print(f"  {r['passes']} passes over a logged `main` flight per stack, profile "
          f"{r.get('profile', 'paper')}; "
          f"{_bench.machine_line(r['machine'])}")
    print(f"  per call: clock_gettime via ctypes in the compiled harness, clock-pair overhead "
          f"subtracted; per block: {BLOCK} calls timed by perf_counter_ns / {BLOCK}")
    hdr = (f"  {'stack':<24}{'median us':>10}{'p99 us':>9}{'p99.9 us':>10}"
           f"{'| position':>12}{'convert':>9}{'attitude':>10}{'alloc':>8}{'| block us':>11}"
           f"{'blk p99':>9}")
    print(hdr)
    for s in r["stacks"]:
        k = s["kernels_us"]

        def cell(x, w, none="(in pos)"):
            return f"{none if x is None else format(x['median'], '.3f'):>{w}}"

        print(f"  {s['stack']:<24}{s['update_us']['median']:>10.3f}{s['update_us']['p99']:>9.3f}"
              f"{s['update_us']['p99_9']:>10.3f}  {cell(k['position'], 10)}"
              f"{cell(k['conversion'], 9)}{cell(k['attitude'], 10, '(none)')}{cell(k['allocation'], 8)}"
              f"  {s['block_mean_us']['median']:>9.3f}{s['block_mean_us']['p99']:>9.3f}")
    ok = all(s["meets_target"] for s in r["stacks"])
    print(f"  target <= {TARGET_US} us median for every stack: {'met' if ok else 'MISSED'}"
          f"  (kernel columns: medians of each kernel alone; clock pair "
          f"{r['stacks'][0]['clock_pair_overhead_ns']:.0f} ns)")


EKF_TARGET_US = 3.0


@njit(cache=False)
def _sense_ticks(s, n, out):
    ts = np.zeros(2, np.int64)
    x = np.zeros(13)
    xh = np.zeros(13)
    for k in range(n):
        t = k * 0.001  # a slow circle at 5 m, yawing
        x[0], x[1], x[2] = np.cos(0.5 * t), np.sin(0.5 * t), 5.0
        x[3], x[4] = -0.5 * np.sin(0.5 * t), 0.5 * np.cos(0.5 * t)
        x[6], x[9] = np.cos(0.05 * t), np.sin(0.05 * t)
        x[12] = 0.1
        a = _now(ts)
        sense(s, k, x, xh)
        out[k] = _now(ts) - a


def measure_ekf(runs: int = 5, n: int = 60_000) -> list:
    from quadmrac.sensing import config as sc
    from quadmrac.sensing.sense import build

    overhead = float(np.median(_clock_pair_ns(100_000)))
    x0 = np.zeros(13)
    x0[0], x0[2], x0[6] = 1.0, 5.0, 1.0
    rows = []
    for preset in ("mocap", "rtk", "vio"):
        for label, est in (("ekf", {"kind": "ekf"}),
                           ("ekf 1 kHz", {"kind": "ekf", "rate_hz": 1000.0}),
                           ("complementary", {"kind": "complementary"}),
                           ("truth", {"kind": "truth"})):
            meds, p99s, means = [], [], []
            for r in range(runs + 1):  # the first run compiles and warms up
                s = build(sc.parse({"preset": preset}, est), 0.001, r, x0)
                out = np.zeros(n, np.int64)
                _sense_ticks(s, n, out)
                d = np.maximum(out - overhead, 0) / 1e3
                if r:
                    meds.append(np.median(d))
                    p99s.append(_pct(d, 99))
                    means.append(d.mean())
            rows.append({"preset": preset, "estimator": label, "runs": runs, "ticks": n,
                         "median_us": float(np.median(meds)), "p99_us": float(np.median(p99s)),
                         "mean_us": float(np.median(means)), "clock_pair_overhead_ns": overhead})
    return rows


def _ekf_text(r: dict) -> None:
    print("sensing step (sensors + estimator) per 1 kHz IMU tick, median of "
          f"{r['ekf'][0]['runs']} runs of {r['ekf'][0]['ticks']} ticks; "
          f"{_bench.machine_line(r['machine'])}")
    print(f"  {'preset':<8}{'estimator':<15}{'median us':>10}{'p99 us':>9}{'mean us':>9}")
    for x in r["ekf"]:
        print(f"  {x['preset']:<8}{x['estimator']:<15}{x['median_us']:>10.3f}"
              f"{x['p99_us']:>9.3f}{x['mean_us']:>9.3f}")
    ok = all(x["median_us"] <= EKF_TARGET_US for x in r["ekf"] if x["estimator"] == "ekf 1 kHz")
    print(f"  target <= {EKF_TARGET_US} us median per IMU-rate EKF tick (ekf 1 kHz): "
          f"{'met' if ok else 'MISSED'}; mean: the cost per plant step, fusion and replays in")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--passes", type=int, default=20,
                    help="replays of the logged flight (6192 updates each)")
    ap.add_argument("--stacks", nargs="*", default=None)
    ap.add_argument("--weights", default=None, help="weights folder (default: shipped)")
    ap.add_argument("--profile", default="paper", choices=("paper", "tuned"))
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--ekf", action="store_true", help="time the sensing step (issue 18)")
    args = ap.parse_args(argv)
    if args.ekf:
        result = {"machine": _bench.machine(), "ekf": measure_ekf(), "target_us": EKF_TARGET_US}
        _bench.emit(result, args.json, _ekf_text)
        return result
    if args.profile == "tuned":  # the tuned neural stacks fly the tuned networks
        from quadmrac.control.weights import load_weights

        try:
            weights = load_weights(args.weights, "tuned")
        except Exception as e:  # noqa: BLE001 - missing networks: time the others
            print(f"note: tuned weights not loadable ({e}); the neural stacks are skipped")
            weights = None
    else:
        weights = _bench.load_weights_or_none(args.weights)
    result = {"machine": _bench.machine(), "passes": args.passes, "target_us": TARGET_US,
              "profile": args.profile,
              "stacks": [measure(n, weights, args.passes, args.profile)
                         for n in _bench.stacks_for(weights, args.stacks, args.profile)]}
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
