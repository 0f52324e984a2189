"""Old vs new speed, side by side in one run: one flight and a batch of 1000 (issue 9).

The requirement: "Speed is not lost: ``benchmarks/`` figures for one flight and for a batch of
1000 within 10 % of today's, measured side by side (old commit and new) in one run."

Both revisions are checked out with ``git worktree add --detach`` into one temporary folder
(outside the repository; removed at the end with ``git worktree remove --force``), and every
measurement runs in its own subprocess, ``PYTHONPATH=<tree>/src python -c ...``, so that each
imports its own tree (and keeps its own Numba cache, in that tree's ``__pycache__``). The
child finds ``simulate`` / ``simulate_batch`` / ``load_scenario`` in either layout: before
the refactor ``quadmrac.simulate`` and ``quadmrac.scenario``, after it ``quadmrac.sim.simulate``
and ``quadmrac.world.scenario``; it checks that ``quadmrac`` came from the tree it was given.

Before any timing, one untimed child per tree compiles (or loads from its cache) every kernel
used below; every timed child then warms up again (a 1 s flight per stack, a batch of 2
vehicles of 1 s) before its timed calls, so compile and cache-load time are never counted.

Figures (``--rounds`` rounds; each round runs the old and the new tree once for each kind of
child, alternating which goes first, so that a burst of load on the shared machine hits both
alike):

- one flight: closed-loop steps/s of the ``main`` survey (123,828 plant steps) for each of
  ``--stacks`` (default lqr, mrac, nnmrac-online): plant steps / ``FlightLog.wall_s``, the
  time both versions' ``simulate()`` measures around the compiled loop call alone. A child
  flies each stack ``--flight-repeats`` times and keeps the median; the end-to-end figure
  (the whole ``simulate()`` call) is given too;
- batch: ``simulate_batch`` of ``--vehicles`` (1000) copies of the ``main`` scenario flown
  for ``--batch-duration`` (20 s = 20,000 steps) with ``--batch-stack`` (mrac). Kernel:
  vehicles x steps / (``wall_s`` x vehicles), since every FlightLog's ``wall_s`` is the time
  of the parallel ``_fly_batch`` call divided by the number of vehicles; end to end:
  vehicles x steps / the wall time of the whole ``simulate_batch`` call (preparation of every
  vehicle in Python, stacking, the kernel, the FlightLogs).
- "end to end CPU" (one flight and batch): the same steps over the process's CPU time
  (``time.process_time()``, all its threads) around the same call instead of the wall time:
  on a shared machine another job's load stretches the wall time but hardly the CPU time of a
  single-threaded (``NUMBA_NUM_THREADS=1``) flight, so this is the figure to compare when the
  machine is not quiet (cache sharing still costs a little).

Reported: per figure and version the median over the rounds (and the min-max), the ratio
new/old of the medians, and the median of the per-round ratios (each round's new over the
same round's old). A ratio below 0.9 means the new code is more than 10 % slower.

Run: python benchmarks/ab_speed.py [--old 5ff3f99] [--new HEAD] [--rounds 5] [--json FILE]
(``--new WORKTREE``: the repository's working tree as it is, uncommitted edits included,
instead of a checkout of a revision.)
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bench

ROOT = _bench.ROOT
PY = sys.executable

# The child: imports its own tree, warms up, times, prints one JSON line.
CHILD = r'''
import gc, json, statistics, sys, time
cfg = json.loads(sys.argv[1])
import quadmrac
if not quadmrac.__file__.startswith(cfg["tree"]):
    raise SystemExit(f"quadmrac came from {quadmrac.__file__}, not from {cfg['tree']}")
try:
    from quadmrac.sim.simulate import simulate, simulate_batch
    from quadmrac.world.scenario import load_scenario
    layout = "sim/ + world/"
except ImportError:
    from quadmrac.simulate import simulate, simulate_batch
    from quadmrac.scenario import load_scenario
    layout = "flat"
sc = load_scenario(cfg["scenario"])
res = {"layout": layout, "quadmrac": quadmrac.__file__}
if cfg["mode"] in ("flight", "warm"):
    for name in cfg["stacks"]:
        simulate(sc, name, duration=1.0)  # compile or load the cache, load the weights
if cfg["mode"] in ("batch", "warm"):
    simulate_batch([sc, sc], cfg["batch_stack"], duration=1.0)
if cfg["mode"] == "flight":
    steps = round(sc.duration / sc.dt)
    out = {}
    for name in cfg["stacks"]:
        simulate(sc, name)  # one full, untimed flight first
        loop, e2e, cpu = [], [], []
        for _ in range(cfg["repeats"]):
            t0, c0 = time.perf_counter(), time.process_time()
            log = simulate(sc, name)
            e2e.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            loop.append(log.wall_s)
            if log.diverged:
                raise SystemExit(f"{name} diverged: {log.diverged_reason}")
        out[name] = {"steps": steps, "loop_s": loop, "end_to_end_s": e2e,
                     "loop_steps_per_s": steps / statistics.median(loop),
                     "end_to_end_steps_per_s": steps / statistics.median(e2e),
                     "cpu_steps_per_s": steps / statistics.median(cpu)}
    res["flight"] = out
elif cfg["mode"] == "batch":
    n, dur = cfg["vehicles"], cfg["batch_duration"]
    scs = [sc] * n
    steps = round(dur / sc.dt)
    kern, e2e, cpu = [], [], []
    div = 0
    for _ in range(cfg["repeats"]):
        gc.collect()
        t0, c0 = time.perf_counter(), time.process_time()
        logs = simulate_batch(scs, cfg["batch_stack"], duration=dur)
        e2e.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        kern.append(logs[0].wall_s * n)
        div = sum(bool(lg.diverged) for lg in logs)
        del logs
    vs = n * steps
    res["batch"] = {"vehicles": n, "steps": steps, "diverged": div, "kernel_s": kern,
                    "end_to_end_s": e2e,
                    "kernel_vehicle_steps_per_s": vs / statistics.median(kern),
                    "end_to_end_vehicle_steps_per_s": vs / statistics.median(e2e),
                    "cpu_vehicle_steps_per_s": vs / statistics.median(cpu)}
import resource
res["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps(res))
'''


def git(*args, cwd=ROOT) -> str:
    return subprocess.run(["git", "-C", str(cwd), *args], capture_output=True, text=True,
                          check=True).stdout.strip()


def child(tree: Path, cfg: dict, workdir: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    cfg = dict(cfg, tree=str(tree / "src"))
    p = subprocess.run([PY, "-c", CHILD, json.dumps(cfg)], capture_output=True, text=True,
                       env=env, cwd=workdir, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"child in {tree} ({cfg['mode']}) failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def figures(r: dict) -> dict:
    """figure name -> value (higher is faster) of one child's result."""
    out = {}
    for name, d in r.get("flight", {}).items():
        out[f"one flight, closed loop, {name}"] = d["loop_steps_per_s"]
        out[f"one flight, end to end, {name}"] = d["end_to_end_steps_per_s"]
        if "cpu_steps_per_s" in d:
            out[f"one flight, end to end CPU, {name}"] = d["cpu_steps_per_s"]
    b = r.get("batch")
    if b:
        out[f"batch of {b['vehicles']}, kernel"] = b["kernel_vehicle_steps_per_s"]
        out[f"batch of {b['vehicles']}, end to end"] = b["end_to_end_vehicle_steps_per_s"]
        if "cpu_vehicle_steps_per_s" in b:
            out[f"batch of {b['vehicles']}, end to end CPU"] = b["cpu_vehicle_steps_per_s"]
    return out


def summarise(rounds: list[dict]) -> list[dict]:
    names = list(dict.fromkeys(k for r in rounds for k in r["old"]))
    rows = []
    for k in names:
        old = [r["old"][k] for r in rounds if k in r["old"]]
        new = [r["new"][k] for r in rounds if k in r["new"]]
        paired = [r["new"][k] / r["old"][k] for r in rounds if k in r["old"] and k in r["new"]]
        mo, mn = statistics.median(old), statistics.median(new)
        rows.append({"figure": k, "old": _bench.stats(old), "new": _bench.stats(new),
                     "ratio_of_medians": mn / mo, "median_paired_ratio": statistics.median(paired),
                     "paired_ratios": paired, "within_10pct": mn / mo >= 0.9})
    return rows


def _text(res: dict) -> None:
    print(f"old vs new, {res['rounds']} rounds, alternating, each figure in its own subprocess")
    print(f"  {_bench.machine_line(res['machine'])}")
    print(f"  old: {res['old']['rev']} = {res['old']['commit']} ({res['old']['layout']})")
    print(f"  new: {res['new']['rev']} = {res['new']['commit']} ({res['new']['layout']})")
    print(f"  {'figure':<40}{'old median':>14}{'new median':>14}{'new/old':>9}{'paired':>8}"
          f"{'old min-max':>22}{'new min-max':>22}")
    for r in res["summary"]:
        unit = "veh-steps/s" if r["figure"].startswith("batch") else "steps/s"
        o, n = r["old"], r["new"]
        print(f"  {r['figure']:<40}{o['median']:>14,.0f}{n['median']:>14,.0f}"
              f"{r['ratio_of_medians']:>9.3f}{r['median_paired_ratio']:>8.3f}"
              f"{_bench.fmt_rate(o['min']) + '-' + _bench.fmt_rate(o['max']):>22}"
              f"{_bench.fmt_rate(n['min']) + '-' + _bench.fmt_rate(n['max']):>22}  {unit}"
              + ("" if r["within_10pct"] else "  MORE THAN 10 % SLOWER"))
    print(f"  load average (1 min) per round: {', '.join(str(x) for x in res['loadavg'])}")
    print(f"  wall time of the whole comparison: {res['elapsed_s']:.0f} s")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", default="5ff3f99", help="revision before the refactor")
    ap.add_argument("--new", default="HEAD",
                    help="revision after it, or WORKTREE for the working tree as it is")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--stacks", nargs="*", default=["lqr", "mrac", "nnmrac-online"])
    ap.add_argument("--scenario", default="main")
    ap.add_argument("--flight-repeats", type=int, default=3,
                    help="flights per stack in one child (its median)")
    ap.add_argument("--vehicles", type=int, default=1000)
    ap.add_argument("--batch-duration", type=float, default=20.0)
    ap.add_argument("--batch-stack", default="mrac")
    ap.add_argument("--batch-repeats", type=int, default=1, help="batches in one child")
    ap.add_argument("--no-batch", action="store_true")
    ap.add_argument("--tmp", default=None, help="folder for the worktrees (default: a new one "
                                                "under the system's temporary folder)")
    ap.add_argument("--keep", action="store_true", help="keep the worktrees")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the result here")
    args = ap.parse_args(argv)

    t_start = time.perf_counter()
    base = Path(args.tmp or tempfile.mkdtemp(prefix="quadmrac-ab-"))
    base.mkdir(parents=True, exist_ok=True)
    work = base / "cwd"
    work.mkdir(exist_ok=True)
    trees, added = {}, []
    info = {}
    try:
        for side, rev in (("old", args.old), ("new", args.new)):
            if side == "new" and rev == "WORKTREE":
                trees[side] = ROOT
                info[side] = {"rev": "working tree", "commit": _bench.git_commit()}
                continue
            commit = git("rev-parse", "--verify", f"{rev}^{{commit}}")
            path = base / side
            git("worktree", "add", "--detach", str(path), commit)
            added.append(path)
            trees[side] = path
            info[side] = {"rev": rev, "commit": commit[:10]}
        common = {"scenario": args.scenario, "stacks": args.stacks,
                  "batch_stack": args.batch_stack, "vehicles": args.vehicles,
                  "batch_duration": args.batch_duration}
        for side in ("old", "new"):  # compile every kernel into each tree's own cache
            t0 = time.perf_counter()
            w = child(trees[side], dict(common, mode="warm"), work)
            info[side]["layout"] = w["layout"]
            info[side]["warm_up_s"] = time.perf_counter() - t0
            print(f"warm-up {side} ({info[side]['commit']}, {w['layout']}): "
                  f"{info[side]['warm_up_s']:.0f} s", file=sys.stderr, flush=True)
        modes = ["flight"] + ([] if args.no_batch else ["batch"])
        rounds, raw, loads = [], [], []
        for r in range(args.rounds):
            order = ("old", "new") if r % 2 == 0 else ("new", "old")
            fig = {"old": {}, "new": {}}
            loads.append(round(os.getloadavg()[0], 2))
            for mode in modes:
                reps = args.flight_repeats if mode == "flight" else args.batch_repeats
                for side in order:
                    res = child(trees[side], dict(common, mode=mode, repeats=reps), work)
                    raw.append({"round": r, "side": side, "mode": mode, **res})
                    fig[side].update(figures(res))
            rounds.append(fig)
            print(f"round {r + 1}/{args.rounds} done (load {loads[-1]})", file=sys.stderr,
                  flush=True)
    finally:
        if not args.keep:
            for path in added:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(path)], capture_output=True, text=True, check=False)
            subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True,
                           check=False)
            if args.tmp is None:
                shutil.rmtree(base, ignore_errors=True)
    result = {"machine": _bench.machine(), "rounds": args.rounds, "old": info["old"],
              "new": info["new"], "settings": {**vars(args)}, "loadavg": loads,
              "summary": summarise(rounds), "per_round": rounds, "raw": raw,
              "elapsed_s": time.perf_counter() - t_start,
              "command": "python benchmarks/ab_speed.py " + " ".join(argv or sys.argv[1:])}
    _text(result)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2, default=float))
    return result


if __name__ == "__main__":
    main()
