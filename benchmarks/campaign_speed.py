"""Campaign throughput and the cost of Dask (issue 12, item 5).

N flights (default 1000; the issue's target is 10,000) of 20 s (1 kHz plant: 20,000 RK4 steps)
of the ``helical`` scenario with ``mrac`` (tuned profile), each with its own mass (uniform
0.42-0.52 kg) and inertia factor (uniform 1-1.5), seeded as a campaign seeds them. The same
flights are timed three ways, after an uncounted warm-up (kernel compilation or cache load):

- ``batch``: ``simulate_batch`` alone, in this process, in batches of ``--batch-size``, all
  cores as Numba threads: the compiled loop and the preparation of its arrays, nothing else;
- ``tasks``: the campaign's task body (``fly_batch``: simulate_batch, then ``flight_metrics``
  and the row of each flight) for every batch, one after the other in this process (Numba
  threads as above; the metrics run on one core);
- ``campaign``: ``quadmrac.campaign.run.run`` as ``quadmrac campaign`` calls it, on a new
  LocalCluster of ``--workers`` processes (one Dask thread, cores / workers Numba threads
  each): cluster start (``start_s``), the loops' loads, the tasks, the Parquet parts,
  campaign.json (all of it: ``fly_s``); the summary page is timed apart.

Wall time on a machine shared with others measures the others too, so CPU time is reported
beside it: this process (all its threads) plus its reaped children (the local workers), from
``getrusage``; the campaign's until the summary page starts. (Since the local workers are
forked from a forkserver, not this process, their CPU time is no longer in RUSAGE_CHILDREN:
the campaign's CPU figure counts this process only; docs/campaign.md.) The fixed cost of a campaign (start, imports in the workers) is measured by a
2-flight campaign and subtracted for the steady overhead. Dask overhead = campaign / batch - 1
(target < 15 %); the 10,000-flight estimate is start_s + 10,000 x (fly_s - start_s) / N
(target < 10 min).

Start-up (issue 17 item 4: under 3 s once compiled): ``--startup N`` runs, N times each,
``quadmrac campaign`` on a 2-flight, 0.5 s campaign (lqr) and ``quadmrac bench`` on a 1-flight
suite, each as a new process with ``--workers`` local workers, after one uncounted run (the
loops compiled, Numba's cache warm), and reports the median time from the command to its first
flight flown (the first part file in ``flights.parquet/``, polled every 10 ms) and to its end.
``--src DIR`` times another tree's commands (``PYTHONPATH=DIR``: a before/after on the same
machine load).

Run: python benchmarks/campaign_speed.py [--flights 1000] [--workers 2] [--batch-size 32]
[--rounds 3] [--json]; python benchmarks/campaign_speed.py --startup 7 [--src DIR]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bench
from quadmrac.campaign import run as crun
from quadmrac.campaign.engine import compile_loop
from quadmrac.campaign.spec import all_flights, apply_values, load_spec
from quadmrac.sim.simulate import simulate_batch

SPEC = """name = "bench"
scenario = "helical"
controllers = ["mrac"]
flights = {flights}
duration = 20.0
seed = 0
profile = "tuned"
[vary]
"plant.m" = [0.42, 0.52]
"uncertainty.inertia_factor" = [1.0, 1.5]
"""
TINY_SPEC = """name = "startup"
scenario = "helical"
controllers = ["lqr"]
flights = 2
duration = 0.5
profile = "tuned"
[vary]
"plant.m" = [0.42, 0.52]
"""
TINY_SUITE = """name = "startup"
profile = "tuned"
stacks = ["lqr"]
trajectories = ["helical"]
seeds = 1
[durations]
helical = 0.5
[conditions.ideal]
description = "calm"
metrics = {settle_s = 0.1}
"""
TARGET_STARTUP_S = 3.0
TARGET_OVERHEAD = 0.15
TARGET_10K_S = 600.0


def cpu() -> float:
    """CPU seconds of this process and of its reaped children."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def timed(fn):
    w0, c0 = time.perf_counter(), cpu()
    out = fn()
    return out, time.perf_counter() - w0, cpu() - c0


def campaign(tmp: Path, name: str, flights: int, workers: int, batch: int):
    """run() as the command calls it; (its result, CPU seconds until the summary starts: the
    local workers are reaped by then, so their CPU time is in RUSAGE_CHILDREN)."""
    import quadmrac.campaign.summary as summary

    spec_path = tmp / f"{name}.toml"
    spec_path.write_text(SPEC.format(flights=flights), encoding="utf-8")
    build, mark = summary.build_summary, []

    def marked(*a, **k):
        mark.append(cpu())
        return build(*a, **k)

    summary.build_summary = marked
    try:
        c0 = cpu()
        res = crun.run(spec_path, tmp / name, workers=workers, batch_size=batch,
                       progress=False)
    finally:
        summary.build_summary = build
    assert res["done"] == flights
    return res, mark[0] - c0


def first_flight(cmd: list[str], out: Path, env: dict) -> tuple[float, float]:
    """(seconds to the first part file in ``out/flights.parquet/``, seconds to the end) of the
    command ``cmd``, run as a new process."""
    parts = out / "flights.parquet"
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    first = None
    while proc.poll() is None:
        if first is None and parts.is_dir() and any(parts.glob("part-*.parquet")):
            first = time.perf_counter() - t0
        time.sleep(0.01)
    end = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {proc.stderr.read().decode()}")
    return (end if first is None else first), end


def startup(n: int, workers: int, src: str | None) -> dict:
    """Median start-up of ``quadmrac campaign`` and ``quadmrac bench`` (see the docstring)."""
    env = dict(os.environ)
    if src:
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    res = {"machine": _bench.machine(), "workers": workers, "runs": n, "src": src}
    with tempfile.TemporaryDirectory(prefix="campaign-startup-") as tmp:
        tmp = Path(tmp)
        (tmp / "spec.toml").write_text(TINY_SPEC, encoding="utf-8")
        (tmp / "suite.toml").write_text(TINY_SUITE, encoding="utf-8")
        for what, file in (("campaign", "spec.toml"), ("bench", "suite.toml")):
            times = []
            for i in range(n + 1):  # the first run (compiles, or loads) is not counted
                out = tmp / f"{what}{i}"
                cmd = [sys.executable, "-m", "quadmrac.cli", what, str(tmp / file), "--out",
                       str(out), "--workers", str(workers)]
                times.append(first_flight(cmd, out, env))
            firsts, ends = [t[0] for t in times[1:]], [t[1] for t in times[1:]]
            res[what] = {"first_s": _bench.stats(firsts)["median"], "end_s":
                         _bench.stats(ends)["median"], "first_runs": firsts, "end_runs": ends}
    res["loadavg_end"] = os.getloadavg()
    return res


def startup_text(r: dict) -> None:
    print(_bench.machine_line(r["machine"]))
    print(f"start-up, {r['workers']} local workers, medians of {r['runs']} runs (warm cache"
          f"{'; PYTHONPATH=' + r['src'] if r['src'] else ''}); load average at the end "
          f"{r['loadavg_end'][0]:.2f}")
    for what in ("campaign", "bench"):
        x = r[what]
        print(f"  quadmrac {what:8}: first flight flown {x['first_s']:.2f} s (target < "
              f"{TARGET_STARTUP_S:.0f} s; runs {', '.join(f'{v:.2f}' for v in x['first_runs'])}"
              f"), command ends {x['end_s']:.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--batch-size", type=int, default=crun.DEFAULT_BATCH)
    ap.add_argument("--rounds", type=int, default=1,
                    help="repeat the four timings round robin; medians are reported")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--startup", type=int, default=0, metavar="N",
                    help="only the start-up: N runs of each command (medians)")
    ap.add_argument("--src", help="with --startup: time this tree (its src/ folder)")
    args = ap.parse_args()
    if args.startup:
        _bench.emit(startup(args.startup, args.workers, args.src), args.json, startup_text)
        return
    n = args.flights
    m0 = _bench.machine()
    with tempfile.TemporaryDirectory(prefix="campaign-bench-") as tmp:
        tmp = Path(tmp)
        spec_path = tmp / "bench.toml"
        spec_path.write_text(SPEC.format(flights=n), encoding="utf-8")
        spec = load_spec(spec_path)
        batches = crun.batches(spec, all_flights(spec), args.batch_size)
        compile_loop(spec.base, "mrac", spec.profile)
        simulate_batch([spec.base] * 2, "mrac", duration=1.0, profile=spec.profile)

        def batch_only():
            for b in batches:
                simulate_batch([apply_values(spec.base, f.values, f.seed) for f in b], "mrac",
                               profile=spec.profile)

        def tasks():
            for b in batches:
                crun.fly_batch(spec.base, "mrac", spec.profile, b)

        runs = {k: [] for k in ("batch_w", "batch_c", "tasks_w", "tasks_c", "fixed_w", "fixed_c",
                                "fly_s", "start_s", "summary_s", "camp_c")}
        for r in range(args.rounds):  # round robin: a burst of load hits all four alike
            for k, v in zip(("batch_w", "batch_c"), timed(batch_only)[1:]):
                runs[k].append(v)
            for k, v in zip(("tasks_w", "tasks_c"), timed(tasks)[1:]):
                runs[k].append(v)
            fixed, c = campaign(tmp, f"fixed{r}", 2, args.workers, args.batch_size)
            runs["fixed_w"].append(fixed["fly_s"])
            runs["fixed_c"].append(c)
            res, c = campaign(tmp, f"full{r}", n, args.workers, args.batch_size)
            for k in ("fly_s", "start_s", "summary_s"):
                runs[k].append(res[k])
            runs["camp_c"].append(c)
    med = {k: _bench.stats(v)["median"] for k, v in runs.items()}
    batch_w, batch_c, tasks_w, tasks_c = (med[k] for k in ("batch_w", "batch_c", "tasks_w",
                                                           "tasks_c"))
    fixed_c, camp_c = med["fixed_c"], med["camp_c"]
    res = {k: med[k] for k in ("fly_s", "start_s", "summary_s")}
    fixed = {"fly_s": med["fixed_w"]}
    rate = n / res["fly_s"]
    out = {
        "machine": m0, "loadavg_end": os.getloadavg(), "flights": n, "duration_s": 20.0,
        "workers": args.workers, "batch_size": args.batch_size,
        "batch_s": batch_w, "batch_cpu_s": batch_c, "tasks_s": tasks_w, "tasks_cpu_s": tasks_c,
        "campaign_fly_s": res["fly_s"], "campaign_start_s": res["start_s"],
        "campaign_cpu_s": camp_c, "summary_s": res["summary_s"],
        "fixed_campaign_fly_s": fixed["fly_s"], "fixed_campaign_cpu_s": fixed_c,
        "flights_per_s": rate,
        "overhead_wall": res["fly_s"] / batch_w - 1.0,
        "overhead_wall_steady": (res["fly_s"] - res["start_s"]) / batch_w - 1.0,
        "overhead_cpu": camp_c / batch_c - 1.0,
        "overhead_cpu_steady": (camp_c - fixed_c) / batch_c - 1.0,
        "overhead_cpu_steady_vs_tasks": (camp_c - fixed_c) / tasks_c - 1.0,
        "estimate_10k_s": res["start_s"] + 10_000 * (res["fly_s"] - res["start_s"]) / n,
        "rounds": args.rounds, "runs": runs,
    }

    def text(r):
        print(_bench.machine_line(r["machine"]))
        print(f"{n} flights x 20 s, mrac, batch {r['batch_size']}, {r['workers']} workers; "
              f"medians of {r['rounds']} round(s); load average at the end "
              f"{r['loadavg_end'][0]:.2f}")
        print(f"  {'':28} {'wall [s]':>9} {'CPU [s]':>9} {'flights/s':>10}")
        for name, w, c in (("simulate_batch alone", r["batch_s"], r["batch_cpu_s"]),
                           ("tasks in-process (+metrics)", r["tasks_s"], r["tasks_cpu_s"]),
                           ("campaign on Dask", r["campaign_fly_s"], r["campaign_cpu_s"])):
            print(f"  {name:28} {w:9.1f} {c:9.1f} {n / w:10.1f}")
        print(f"  campaign start {r['campaign_start_s']:.1f} s wall; a 2-flight campaign "
              f"{r['fixed_campaign_fly_s']:.1f} s wall, {r['fixed_campaign_cpu_s']:.1f} s CPU; "
              f"summary.html {r['summary_s']:.1f} s")
        print(f"  Dask overhead vs simulate_batch alone (target < {100 * TARGET_OVERHEAD:.0f} %): "
              f"wall {100 * r['overhead_wall']:+.1f} % ({100 * r['overhead_wall_steady']:+.1f} % "
              f"without the start), CPU {100 * r['overhead_cpu']:+.1f} % "
              f"({100 * r['overhead_cpu_steady']:+.1f} % without the fixed cost; "
              f"{100 * r['overhead_cpu_steady_vs_tasks']:+.1f} % vs the tasks in-process)")
        print(f"  10,000 flights (start + 10,000 x the steady wall time per flight): "
              f"{r['estimate_10k_s'] / 60:.1f} min (target < {TARGET_10K_S / 60:.0f} min)")

    _bench.emit(out, args.json, text)


if __name__ == "__main__":
    main()
