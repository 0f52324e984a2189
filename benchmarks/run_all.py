"""Run every issue-6 benchmark, keep their JSON, print the README's table of figures.

Each benchmark runs in its own process (``--json``), one after the other (never two at once:
they would slow each other down); the JSON of each is written to ``--out`` and a Markdown
summary table is printed at the end. ``--only`` picks some of them; ``--quick`` uses fewer
runs (for a check that everything works, not for figures).

Run: python benchmarks/run_all.py [--out /tmp/bench-json] [--only flight latency ...]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

BENCHES = {  # name: (script, args for figures, args for --quick)
    "flight": ("flight_speed.py", ["--runs", "9", "--profile"], ["--runs", "2"]),
    "latency": ("controller_latency.py", ["--passes", "20"], ["--passes", "2"]),
    "batch": ("batch_speed.py", ["--runs", "3"], ["--runs", "1", "--sizes", "1", "100"]),
    "memory": ("memory.py", ["--runs", "3"], ["--runs", "1", "--stacks", "lqr"]),
    "rotorpy": ("vs_rotorpy.py", ["--runs", "3"], ["--runs", "1", "--rates", "100"]),
    "reproduce": ("reproduce_time.py", ["--runs", "3", "--phases"], ["--runs", "1"]),
}


def run(name: str, quick: bool, weights: str | None, out: Path) -> dict | None:
    script, full, short = BENCHES[name]
    cmd = [sys.executable, str(HERE / script), "--json", *(short if quick else full)]
    if weights and name != "reproduce":
        cmd += ["--weights", weights]
    print(f"== {name}: {' '.join(cmd[1:])}", file=sys.stderr, flush=True)
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        print(f"   failed ({p.returncode}): {p.stderr.strip().splitlines()[-1:]}",
              file=sys.stderr)
        return None
    data = json.loads(p.stdout)
    (out / f"{name}.json").write_text(json.dumps(data, indent=2))
    return data


def table(res: dict) -> str:
    rows = ["| figure | stack | value | target | met |", "| --- | --- | --- | --- | --- |"]
    f = res.get("flight")
    if f:
        for s in f["stacks"]:
            tgt = ">= 200k" if s["stack"] == "nnmrac-online" else ""
            met = ("yes" if s["loop_steps_per_s"] >= 200_000 else "NO") if tgt else ""
            rows.append(f"| one flight, closed-loop steps/s (end to end) | {s['stack']} | "
                        f"{s['loop_steps_per_s']:,.0f} ({s['end_to_end_steps_per_s']:,.0f}) | "
                        f"{tgt} | {met} |")
    b = res.get("batch")
    if b:
        for s in b["stacks"]:
            for r in s["sizes"]:
                if "skipped" in r:
                    continue
                tgt = ">= 2M" if r["vehicles"] == 1000 else ""
                met = ""
                if tgt:
                    met = (f"kernel {'yes' if r['kernel_vehicle_steps_per_s'] >= 2e6 else 'NO'}, "
                           f"e2e {'yes' if r['end_to_end_vehicle_steps_per_s'] >= 2e6 else 'NO'}")
                rows.append(f"| batch of {r['vehicles']}, vehicle-steps/s kernel (end to end) | "
                            f"{s['stack']} | {r['kernel_vehicle_steps_per_s']:,.0f} "
                            f"({r['end_to_end_vehicle_steps_per_s']:,.0f}) | {tgt} | {met} |")
    lat = res.get("latency")
    if lat:
        for s in lat["stacks"]:
            u = s["update_us"]
            rows.append(f"| controller update, us median / p99 (block mean) | {s['stack']} | "
                        f"{u['median']:.2f} / {u['p99']:.2f} ({s['block_mean_us']['median']:.2f}) "
                        f"| <= 5 median | {'yes' if u['median'] <= 5 else 'NO'} |")
    m = res.get("memory")
    if m:
        for c in m["cases"]:
            rows.append(f"| 120 s flight, {c['log_rate_hz']:g} Hz log: tracemalloc peak / "
                        f"ru_maxrss MB | {c['stack']} | {c['tracemalloc_peak_mb']:.1f} / "
                        f"{c['ru_maxrss_mb']:.0f} | | |")
    r = res.get("rotorpy")
    if r and r.get("skipped"):
        rows.append(f"| 10 s circle vs RotorPy | | {r['skipped']} | | |")
    elif r:
        for s in r["results"]:
            rows.append(f"| 10 s circle, steps/s | {s['sim']} | {s['steps_per_s']:,.0f} | | |")
        for line in r["ratios"]:
            rows.append(f"| ratio | {line.split(':')[0]} | {line.split(': ', 1)[1]} | | |")
    rp = res.get("reproduce")
    if rp:
        if rp.get("skipped"):
            rows.append(f"| quadmrac reproduce (full) | | {rp['skipped']} | < 20 s | ? |")
        else:
            e = rp["elapsed_s"]["median"]
            rows.append(f"| quadmrac reproduce (full), s | | {e:.1f} (max RSS "
                        f"{rp['max_rss_mb']:.0f} MB) | < 20 s | {'yes' if e < 20 else 'NO'} |")
    return "\n".join(rows)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/bench-json")
    ap.add_argument("--only", nargs="*", choices=list(BENCHES), default=list(BENCHES))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--weights", default=None, help="weights folder for the neural stacks")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {}
    for name in args.only:
        data = run(name, args.quick, args.weights, out)
        if data is not None:
            res[name] = data
    any_m = next(iter(res.values()), {}).get("machine")
    if any_m:
        sys.path.insert(0, str(HERE))
        import _bench

        print(_bench.machine_line(any_m))
    print(table(res))


if __name__ == "__main__":
    main()
