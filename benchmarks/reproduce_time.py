"""Wall time of the full ``quadmrac reproduce`` (20 flights, figures, claims, report).

Runs ``/usr/bin/time -v quadmrac reproduce --out OUT`` ``--runs`` times (a fresh process each,
Numba's cache warm after the first) and reports the median elapsed time, CPU share and
maximum RSS that GNU time prints. ``--phases`` adds one in-process run with timers wrapped
around the phases of ``quadmrac.analysis.experiments.reproduce`` (the flights ``run_matrix``, the
figures ``make_figures``, the claims and the HTML report), to show what dominates.

When the shipped weights are missing or unreadable (they may be being retrained), reproduce
fails: this is reported as "skipped" with reproduce's own error line.

Target (issue 6, 2-core machine): full reproduce under 20 s.

Run: python benchmarks/reproduce_time.py [--runs 3] [--phases] [--out /tmp/bench-results]
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import _bench

TARGET_S = 20.0


def _elapsed(text: str) -> float:
    m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", text)
    parts = [float(p) for p in m.group(1).split(":")]
    s = 0.0
    for p in parts:
        s = s * 60 + p
    return s


def _field(text: str, label: str) -> str:
    m = re.search(re.escape(label) + r": (.+)", text)
    return m.group(1).strip() if m else "?"


def timed_run(out: str, extra: list[str]) -> dict:
    exe = shutil.which("quadmrac") or str(Path(sys.executable).with_name("quadmrac"))
    cmd = ["/usr/bin/time", "-v", exe, "reproduce", "--out", out, *extra]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("\t")]
        reason = next((ln for ln in lines if "rror" in ln or "eights" in ln),
                      lines[-1] if lines else f"exit {p.returncode}")
        return {"ok": False, "returncode": p.returncode, "error": reason.strip(),
                "weights_problem": "weight" in p.stderr.lower()}
    return {"ok": True, "elapsed_s": _elapsed(p.stderr),
            "user_s": float(_field(p.stderr, "User time (seconds)")),
            "sys_s": float(_field(p.stderr, "System time (seconds)")),
            "cpu": _field(p.stderr, "Percent of CPU this job got"),
            "max_rss_mb": int(_field(p.stderr, "Maximum resident set size (kbytes)")) / 1024.0,
            "reported_wall_s": float(re.search(r" in ([\d.]+) s", p.stdout).group(1))}


def phases(out: str) -> dict:
    """One in-process reproduce with timers around its phases."""
    from quadmrac.analysis import claims, experiments, report

    spent: dict[str, float] = {}

    def wrap(mod, name, label):
        orig = getattr(mod, name)

        def f(*a, **k):
            t0 = time.perf_counter()
            try:
                return orig(*a, **k)
            finally:
                spent[label] = spent.get(label, 0.0) + time.perf_counter() - t0
        setattr(mod, name, f)
        return orig

    saved = [(experiments, "warm_up", wrap(experiments, "warm_up", "compile/cache-load warm-up")),
             (experiments, "run_matrix", wrap(experiments, "run_matrix", "flights (run_matrix)")),
             (experiments, "make_figures", wrap(experiments, "make_figures", "figures")),
             (claims, "evaluate_claims", wrap(claims, "evaluate_claims", "claims")),
             (report, "build_report", wrap(report, "build_report", "HTML report"))]
    try:
        t0 = time.perf_counter()
        experiments.reproduce(out)
        total = time.perf_counter() - t0
    finally:
        for mod, name, orig in saved:
            setattr(mod, name, orig)
    spent["flights (run_matrix)"] -= spent.get("compile/cache-load warm-up", 0.0)
    spent["rest (imports, metrics, files)"] = total - sum(spent.values())
    return {"total_s": total, "phases_s": spent}


def _text(r: dict) -> None:
    print(f"quadmrac reproduce (full), {r['runs']} runs of /usr/bin/time -v")
    print(f"  {_bench.machine_line(r['machine'])}")
    if r.get("skipped"):
        print(f"  skipped: {r['skipped']}")
        return
    for i, run in enumerate(r["each"], 1):
        print(f"  run {i}: {run['elapsed_s']:6.2f} s elapsed (reproduce says {run['reported_wall_s']:.1f} s),"
              f" user {run['user_s']:.1f} s, sys {run['sys_s']:.1f} s, CPU {run['cpu']},"
              f" max RSS {run['max_rss_mb']:.0f} MB")
    e = r["elapsed_s"]
    print(f"  median {e['median']:.2f} s (min {e['min']:.2f}, max {e['max']:.2f}); target < "
          f"{TARGET_S:g} s: {'met' if e['median'] < TARGET_S else 'MISSED'}")
    if "phases" in r:
        p = r["phases"]
        print(f"  phases of one in-process run ({p['total_s']:.2f} s):")
        for k, v in sorted(p["phases_s"].items(), key=lambda kv: -kv[1]):
            print(f"    {k:<34}{v:7.2f} s  {100 * v / p['total_s']:5.1f} %")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", default="/tmp/bench-results")
    ap.add_argument("--jobs", type=int, default=None, help="passed to reproduce --jobs")
    ap.add_argument("--phases", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    extra = ["--jobs", str(args.jobs)] if args.jobs else []
    result = {"machine": _bench.machine(), "runs": args.runs, "target_s": TARGET_S}
    each = []
    for _ in range(args.runs):
        run = timed_run(args.out, extra)
        if not run["ok"]:
            what = "weights missing or unreadable: " if run["weights_problem"] else ""
            result["skipped"] = f"reproduce failed ({what}{run['error']})"
            break
        each.append(run)
    if each and "skipped" not in result:
        result["each"] = each
        result["elapsed_s"] = _bench.stats(r["elapsed_s"] for r in each)
        result["max_rss_mb"] = statistics.median(r["max_rss_mb"] for r in each)
        if args.phases:
            result["phases"] = phases(args.out)
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
