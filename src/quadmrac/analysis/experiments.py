"""Flying the paper's experiment matrix (section IV, :mod:`.matrix`) and `quadmrac reproduce`.

Every scenario (helical, main, main-matched, main-unmatched-fast, main-unmatched-slow) is
flown with every controller stack (lqr, mrac, nnmrac-offline, nnmrac-online): 20 flights,
spread over worker processes. The compiled kernels are built (or loaded from Numba's cache)
in the parent before the workers start, so the workers do not compile again.

Outputs (folder ``results`` by default), written into a temporary sibling folder and renamed
into place at the end:
    metrics.csv        one row per flight, the keys of metrics.json (lists spread into _x/_y/_z
                       or _1.._4 columns)
    metrics.json       the same rows as JSON
    figures/           fig13..fig26 (the paper's figures, flown with nnmrac-online, the
                       paper's proposed controller) and cmp_* comparison figures (all four
                       controllers on one plot per scenario)
    claims.md          each claim of the paper with a verdict computed from the metrics
    report.html        one self-contained page with all of the above
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import shutil
import sys
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..io import atomic_write_text, check_output_dir, new_output_dir, publish_output_dir
from .matrix import CONTROLLERS, PAPER_FIGURES, PROPOSED, SCENARIOS
from .metrics import flight_metrics, metrics_to_json

QUICK_DURATION = 8.0  # s, for --quick


@dataclass(frozen=True)
class Flight:
    scenario: str
    controller: str
    duration: float | None
    weights: str | None


def _fly_one(job: Flight):
    from ..world.scenario import load_scenario
    from ..sim.simulate import simulate

    sc = load_scenario(job.scenario)
    log = simulate(sc, job.controller, duration=job.duration, weights=job.weights)
    return flight_metrics(log, sc.params.w_max), log


def warm_up(weights=None) -> None:
    """Compile (or load from cache) every kernel once, in this process."""
    from ..world.scenario import load_scenario
    from ..sim.simulate import simulate

    sc = load_scenario("helical")
    for c in ("lqr", "mrac", PROPOSED):
        simulate(sc, c, duration=0.1, weights=weights)


def run_matrix(scenarios=SCENARIOS, controllers=CONTROLLERS, duration=None, weights=None,
               jobs: int | None = None, progress=None):
    """Fly every (scenario, controller); returns (rows, logs) in matrix order."""
    jobs = jobs or os.cpu_count() or 1
    todo = [Flight(s, c, duration, weights) for s in scenarios for c in controllers]
    warm_up(weights)
    results = []
    if jobs == 1:
        for job in todo:
            results.append(_fly_one(job))
            if progress:
                progress(1)
    else:
        import multiprocessing as mp

        ctx = mp.get_context("fork") if sys.platform != "win32" else None
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futures = [pool.submit(_fly_one, job) for job in todo]
            for f in futures:
                results.append(f.result())
                if progress:
                    progress(1)
    rows = [r[0] for r in results]
    logs = {(j.scenario, j.controller): r[1] for j, r in zip(todo, results)}
    return rows, logs


def _flatten(row: dict) -> dict:
    out = {}
    for k, v in row.items():
        if isinstance(v, (list, tuple)):
            names = "xyz" if len(v) == 3 else [str(i + 1) for i in range(len(v))]
            for n, x in zip(names, v):
                out[f"{k}_{n}"] = x
        else:
            out[k] = v
    return out


def metrics_csv(rows: list[dict]) -> str:
    flat = [_flatten(r) for r in rows]
    cols = list(flat[0])
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in flat:
        w.writerow({k: ("" if v is None else (repr(v) if isinstance(v, float) else v))
                    for k, v in r.items()})
    return buf.getvalue()


def make_figures(logs: dict, outdir: Path) -> list[tuple[str, str]]:
    from . import plots

    outdir.mkdir(parents=True, exist_ok=True)
    kinds = {"path": plots.plot_path_3d, "position": plots.plot_position_tracking,
             "quaternion": plots.plot_quaternion_tracking, "control": plots.plot_control_effort,
             "error": plots.plot_position_error}
    scenarios = sorted({s for s, _ in logs}, key=SCENARIOS.index)
    controllers = sorted({c for _, c in logs}, key=CONTROLLERS.index)
    figs = []
    for num, scen, kind, caption in PAPER_FIGURES:
        if scen not in scenarios:
            continue
        if kind == "error":
            sel = [logs[(scen, c)] for c in controllers]
            who = "all controllers"
        else:
            ctrl = PROPOSED if PROPOSED in controllers else controllers[-1]
            sel = [logs[(scen, ctrl)]]
            who = ctrl
        fig = kinds[kind](sel, title=textwrap.fill(f"Fig. {num} ({scen}, {who}): {caption}", 80))
        path = plots.save_figure(fig, outdir / f"fig{num:02d}_{scen}_{kind}.png")
        figs.append((str(path), f"Figure {num} of the paper, reproduced: {caption} "
                                f"[scenario {scen}, {who}]."))
    for scen in scenarios:
        sel = [logs[(scen, c)] for c in controllers]
        for kind in ("position", "error", "control"):
            fig = kinds[kind](sel, title=f"Comparison on {scen}: {kind}, all controllers")
            path = plots.save_figure(fig, outdir / f"cmp_{scen}_{kind}.png")
            figs.append((str(path), f"Comparison figure (no paper counterpart): {kind} on "
                                    f"{scen}, {', '.join(controllers)}."))
    return figs


def check_inputs(out, weights=None) -> Path:
    """Fail early, before any output or progress bar: the weights and the output folder."""
    from ..learning.loader import load_weights

    load_weights(weights)
    return check_output_dir(out, "report.html")


def reproduce(out="results", quick: bool = False, jobs: int | None = None, weights=None,
              progress=None, command: str = "quadmrac reproduce") -> dict:
    """Run the experiment matrix and write every output; returns a summary dict."""
    from .claims import evaluate_claims, save_claims
    from .report import build_report
    from ..world.scenario import load_scenario
    from ..learning.loader import load_weights
    out = check_inputs(out, weights)
    t0 = time.perf_counter()
    duration = QUICK_DURATION if quick else None
    rows, logs = run_matrix(duration=duration, weights=weights, jobs=jobs, progress=progress)
    tmp = new_output_dir(out)
    try:
        atomic_write_text(tmp / "metrics.csv", metrics_csv(rows))
        atomic_write_text(tmp / "metrics.json", metrics_to_json(rows))
        figures = make_figures(logs, tmp / "figures")
        claims = evaluate_claims(rows)
        save_claims(tmp / "claims.md", claims)
        wall = time.perf_counter() - t0
        nets = load_weights(weights)
        meta = {"version": __version__, "command": command,
                "seed": {"scenarios": {s: load_scenario(s).seed for s in SCENARIOS},
                         "networks": nets["position_meta"].get("seed")},
                "quick": quick,
                "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "wall_s": wall,
                "machine": f"{platform.platform()}, {os.cpu_count()} cores, Python {platform.python_version()}",
                "weights": str(weights or "shipped")}
        scen = [load_scenario(s).describe() for s in SCENARIOS]
        figures = [(str(tmp / "figures" / Path(p).name), c) for p, c in figures]
        build_report(tmp, rows, claims, figures, scen, meta)
        atomic_write_text(tmp / "run.json", json.dumps(meta, indent=2))
        publish_output_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"rows": rows, "claims": claims, "wall_s": wall, "out": str(out)}
