"""Flying the paper's experiment matrix (section IV, :mod:`.experiment_matrix`) and `quadmrac reproduce`.

Every scenario (helical, main, main-matched, main-unmatched-fast, main-unmatched-slow) is
flown with the paper's four stacks (lqr, mrac, nnmrac-offline, nnmrac-online) in each profile
(:data:`.experiment_matrix.PROFILES`: ``paper`` and ``tuned``; a profile flies those of the four it has
at run time, :func:`.experiment_matrix.controllers_for`), plus the reference stack ``se3`` once per
scenario (:data:`.experiment_matrix.REFERENCE`, the same law in both profiles): today 5 x (4 + 4 + 1) = 45
flights, spread over worker processes. The compiled kernels are built (or loaded from
Numba's cache) in the parent, for every (stack, profile) flown, before the workers start, so
the workers do not compile again. The figures are drawn in worker processes too.

Outputs (folder ``results`` by default), written into a temporary sibling folder and renamed
into place at the end:
    metrics.csv        one row per flight, the keys of metrics.json (lists spread into _x/_y/_z
                       or _1.._4 columns), ``profile`` among them; the paper block, the tuned
                       block, then the se3 reference rows
    metrics.json       the same rows as JSON
    figures/           fig13..fig26 (the paper's figures in the paper profile, flown with
                       nnmrac-online, the paper's proposed controller) and tuned_fig13..
                       tuned_fig26 (the same in the tuned profile, flown with its
                       nnmrac-online if it has one, else its mrac); cmp_* and tuned_cmp_*
                       comparison figures (a profile's stacks and se3 on one plot per scenario)
    claims.md          each claim of the paper with a verdict computed from the metrics, one
                       table per profile
    online_att.md/.csv frozen against online attitude networks (:mod:`.online_att`; its 10
                       frozen-attitude flights are flown beside the matrix, not in metrics.*)
    report.html        one self-contained page with all of the above
"""

from __future__ import annotations

import csv
import io
import contextlib
import json
import os
import platform
import shutil
import sys
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .. import __version__
from ..io import atomic_write_text, check_output_dir, new_output_dir, publish_output_dir
from .experiment_matrix import (CONTROLLERS, PAPER_FIGURES, PROFILES, PROPOSED, REFERENCE, SCENARIOS,
                     controllers_for, figure_controller, matrix_jobs, missing_for)
from .zoo import (beyond_section, drift_figures, drift_markdown, drift_results,
                     zoo_figures, zoo_jobs, zoo_markdown)
from .metrics import flight_metrics, metrics_to_json

QUICK_DURATION = 8.0  # s, for --quick


@dataclass(frozen=True)
class Flight:
    scenario: str
    controller: str
    duration: float | None
    weights: str | None
    profile: str = "paper"
    robust: tuple = ()  # [robust] entries over the scenario's (reproduce --robust)


def _fly_one(job: Flight):
    from ..world.scenario import load_scenario
    from ..sim.simulate import simulate

    sc = load_scenario(job.scenario)
    if job.robust:
        sc = sc.with_(robust={**sc.robust, **dict(job.robust)})
    log = simulate(sc, job.controller, duration=job.duration, weights=job.weights,
                   profile=job.profile)
    return flight_metrics(log, sc.params.w_max), log


def weights_for(profile: str, weights):
    """The ``--weights`` folder for ``profile``'s stacks: the folder if it was trained for that
    profile (a folder that records no profile holds paper networks), else None (that
    profile's shipped networks)."""
    if weights is None or isinstance(weights, dict):
        return weights
    from ..control.weights import _declared_profile

    return weights if (_declared_profile(Path(weights)) or "paper") == profile else None


def warm_up(weights=None, stacks=None) -> None:
    """Compile (or load from cache) every kernel once, in this process.

    ``stacks``: the (controller, profile) pairs to fly for 0.1 s; default: every pair of the
    matrix (:func:`.experiment_matrix.matrix_jobs`), the tuned laws and se3 included.
    """
    from ..world.scenario import load_scenario
    from ..sim.simulate import simulate

    if stacks is None:
        stacks = [(c, p) for _, c, p in matrix_jobs(scenarios=SCENARIOS[:1])]
    sc = load_scenario("helical")
    for c, p in dict.fromkeys(stacks):
        simulate(sc, c, duration=0.1, weights=weights_for(p, weights), profile=p)


def compile_parts(stack: tuple, laws: bool) -> None:
    """Compile (or load) a (controller, profile) pair's laws (``laws``), or the flight loop
    every stack flies (:func:`quadmrac.sim.simulate.compile_parts`), in this process."""
    from ..sim.simulate import compile_parts as parts

    parts("helical", stack[0], stack[1], laws=laws, shared=not laws)


def compile_order(stacks) -> list:
    """One (controller, profile) pair per distinct pair of compiled laws of ``stacks`` (pairs
    whose laws have the same tick and log functions, such as a law in both profiles, compile
    them once), those that take longest to compile first (the neural stacks: docs/benchmarks.md, "Compile
    time per stack"), so that a pool of workers compiling one each ends together."""
    from ..control.stacks import get_stack
    from ..sim.loop import law_functions

    by_loop = {}
    for c, p in stacks:
        st = get_stack(c, p)
        fns = law_functions(st.position, st.attitude)
        by_loop.setdefault(tuple(fns[k] for k in sorted(fns)), (c, p))
    return sorted(by_loop.values(), key=lambda s: not s[0].startswith("nnmrac"))


def _worker_init() -> None:
    """In each worker: Ctrl-C (SIGINT, sent to the whole terminal's process group) ignored and
    SIGTERM back to its default (end at once), so that only the parent handles an interrupt
    and ends the workers (:func:`_pool`), with no traceback from each worker."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def end_pool(pool: ProcessPoolExecutor, timeout: float = 5.0) -> None:
    """End a pool's worker processes now (SIGTERM, then SIGKILL after ``timeout`` s) and drop
    its queued work: what an interrupted run does, so that no worker outlives it."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    results = getattr(pool, "_result_queue", None)  # shutdown() forgets it
    for p in procs:
        if p.is_alive():
            p.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(timeout)
        if p.is_alive():
            p.kill()
            p.join(timeout)
    # the pool's thread may be reading a result a worker was writing when it ended: close
    # our end of the result pipe's writer (the dead workers held the others) so that the
    # read ends (EOF) instead of blocking the interpreter's exit (it joins that thread)
    writer = getattr(results, "_writer", None)
    if writer is not None:
        try:
            writer.close()
        except OSError:
            pass


@contextmanager
def _pool(jobs: int):
    """A pool of ``jobs`` forked worker processes; on any exception or interrupt (SIGINT,
    SIGTERM: a KeyboardInterrupt in ``quadmrac``) its workers are ended before it propagates."""
    import multiprocessing as mp

    ctx = mp.get_context("fork") if sys.platform != "win32" else None
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init)
    try:
        yield pool
    except BaseException:
        end_pool(pool)
        raise
    pool.shutdown(wait=True)


def run_matrix(scenarios=SCENARIOS, controllers=CONTROLLERS, duration=None, weights=None,
               jobs: int | None = None, progress=None, profiles=PROFILES,
               reference: bool = True, extra=(), robust=None):
    """Fly every (scenario, controller, profile) of :func:`.experiment_matrix.matrix_jobs`, then those of
    ``extra`` (same triples; e.g. :func:`.zoo.zoo_jobs`, :func:`.online_att.jobs`) in the
    same pool. ``robust``: a validated [robust] table applied to every flight over its
    scenario's (:func:`quadmrac.control.robust.parse_cli`).

    Returns (rows, logs): the metrics dicts in matrix order (the extra flights last) and the
    flight logs keyed by (scenario, controller, profile).
    """
    jobs = jobs or os.cpu_count() or 1
    rob = tuple(sorted((robust or {}).items()))
    todo = [Flight(s, c, duration, weights_for(p, weights), p, rob)
            for s, c, p in list(matrix_jobs(scenarios, controllers, profiles, reference))
            + list(extra)]
    stacks = list(dict.fromkeys((j.controller, j.profile) for j in todo))
    results = []
    if jobs == 1:
        warm_up(weights, stacks)
        for job in todo:
            results.append(_fly_one(job))
            if progress:
                progress(1)
    else:
        with _pool(jobs) as pool:
            # the flight loop (one for every stack) compiled once, on one worker, while the
            # others compile the stacks' laws, the slowest first (each once: the flights load
            # them from Numba's disk cache)
            order = compile_order(stacks)
            parts = [pool.submit(compile_parts, order[0], False)]
            parts += [pool.submit(compile_parts, s, True) for s in order]
            for f in parts:
                f.result()
            futures = [pool.submit(_fly_one, job) for job in todo]
            for f in futures:
                results.append(f.result())
                if progress:
                    progress(1)
    rows = [r[0] for r in results]
    logs = {(j.scenario, j.controller, j.profile): r[1] for j, r in zip(todo, results)}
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


_KINDS = ("path", "position", "quaternion", "control", "error")
_FIGURE_LOGS: dict = {}  # the logs of make_figures, inherited by its forked workers


def _draw(spec) -> str:
    from . import plots

    keys, kind, title, path = spec
    draw = {"path": plots.plot_path_3d, "position": plots.plot_position_tracking,
            "quaternion": plots.plot_quaternion_tracking, "control": plots.plot_control_effort,
            "error": plots.plot_position_error}[kind]
    fig = draw([_FIGURE_LOGS[k] for k in keys], title=title)
    return str(plots.save_figure(fig, path))


def figure_specs(logs: dict, outdir: Path) -> list[tuple]:
    """What :func:`make_figures` draws: (log keys, kind, title, path, caption) per figure."""
    outdir = Path(outdir)
    keys = list(logs)
    scenarios = sorted({k[0] for k in keys}, key=SCENARIOS.index)
    profiles = [p for p in PROFILES if any(k[2] == p and k[1] in CONTROLLERS for k in keys)]
    specs = []
    for prof in profiles:
        prefix = "" if prof == "paper" else f"{prof}_"
        have = [c for c in CONTROLLERS if any(k[1:] == (c, prof) for k in keys)]
        fig_ctrl = figure_controller(prof, have)
        missing = [c for c in missing_for(prof)] if prof != "paper" else []
        note = ""
        if fig_ctrl != PROPOSED:
            note = (f"; flown with {prof} {fig_ctrl}, since the {prof} profile has no "
                    f"{PROPOSED} yet (the paper's figure shows {PROPOSED})")
        for num, scen, kind, caption in PAPER_FIGURES:
            if scen not in scenarios:
                continue
            if kind == "error":
                sel = [(scen, c, prof) for c in have if (scen, c, prof) in logs]
                who = f"all {prof} controllers" if prof != "paper" else "all controllers"
                extra = (f"; the {prof} profile has no {', '.join(missing)} yet"
                         if missing else "")
            else:
                sel = [(scen, fig_ctrl, prof)]
                who = fig_ctrl if prof == "paper" else f"{prof} {fig_ctrl}"
                extra = note
            if not all(k in logs for k in sel) or not sel:
                continue
            title = textwrap.fill(f"Fig. {num} ({scen}, {who}): {caption}", 80)
            how = "reproduced" if prof == "paper" else f"flown in the {prof} profile"
            specs.append((sel, kind, title, outdir / f"{prefix}fig{num:02d}_{scen}_{kind}.png",
                          f"Figure {num} of the paper, {how}: {caption} "
                          f"[scenario {scen}, {who}{extra}]."))
        for scen in scenarios:
            sel = [(scen, c, prof) for c in have if (scen, c, prof) in logs]
            sel += [k for k in keys if k[0] == scen and k[1] == REFERENCE]
            names = [f"{c} (reference)" if c == REFERENCE else c for _, c, _ in sel]
            for kind in ("position", "error", "control"):
                specs.append((sel, kind,
                              f"Comparison on {scen} ({prof} profile): {kind}, all controllers",
                              outdir / f"{prefix}cmp_{scen}_{kind}.png",
                              f"Comparison figure (no paper counterpart), {prof} profile: "
                              f"{kind} on {scen}, {', '.join(names)}."))
    return specs


def make_figures(logs: dict, outdir: Path, jobs: int | None = 1) -> list[tuple[str, str]]:
    """Draw the figures of :func:`figure_specs` (in ``jobs`` forked processes); returns
    (path, caption) pairs. ``logs`` is keyed by (scenario, controller, profile)."""
    from . import plots  # noqa: F401  (imported once here, inherited by the forked workers)

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    specs = figure_specs(logs, outdir)
    draws = [(sel, kind, title, path) for sel, kind, title, path, _ in specs]
    jobs = jobs or os.cpu_count() or 1
    _FIGURE_LOGS.clear()
    _FIGURE_LOGS.update(logs)
    try:
        if jobs == 1 or sys.platform == "win32":
            paths = [_draw(d) for d in draws]
        else:
            with _pool(jobs) as pool:
                paths = list(pool.map(_draw, draws, chunksize=2))
    finally:
        _FIGURE_LOGS.clear()
    return [(p, spec[4]) for p, spec in zip(paths, specs)]


def check_inputs(out, weights=None) -> Path:
    """Fail early, before any output or progress bar: the weights (the paper's, and those of
    every other profile's neural stacks in the matrix) and the output folder."""
    from ..control.stacks import get_stack
    from ..control.weights import load_weights
    from ..sim.prepare import networks as _networks  # the stack's profile's networks

    load_weights(weights)
    for p in PROFILES:
        neural = [c for c in controllers_for(p) if get_stack(c, p).neural]
        if neural:
            _networks(get_stack(neural[0], p), weights_for(p, weights))
    return check_output_dir(out, "report.html")


def _other_network_seeds(weights) -> dict:
    """{"networks_<profile>": training seed} of the other profiles' neural stacks flown."""
    from ..control.stacks import get_stack
    from ..sim.prepare import networks as _networks

    out = {}
    for p in PROFILES:
        neural = [c for c in controllers_for(p) if get_stack(c, p).neural]
        if p != "paper" and neural:
            nets = _networks(get_stack(neural[0], p), weights_for(p, weights))
            out[f"networks_{p}"] = nets["position_meta"].get("seed")
    return out


def reproduce(out="results", quick: bool = False, jobs: int | None = None, weights=None,
              progress=None, command: str = "quadmrac reproduce", robust=None,
              more_sections=()) -> dict:
    """Run the experiment matrix and write every output; returns a summary dict. ``robust``:
    a validated [robust] table flown by every flight instead of the profiles' defaults (the
    drift test keeps its own); recorded in run.json. ``more_sections``: functions of the
    output folder (while it is staged) that write their files there and return an HTML
    section of the report (the CLI passes the quick bench suite's: campaign/ stands above
    analysis/, so it is handed in, not imported)."""
    from . import online_att
    from .claims import evaluate_claims
    from .markdown import save_claims, save_headline
    from .report import build_report
    from ..world.scenario import load_scenario
    from ..control.weights import load_weights
    out = check_inputs(out, weights)
    t0 = time.perf_counter()
    duration = QUICK_DURATION if quick else None
    zoo = zoo_jobs()  # beyond the paper (issue 11): the extra stacks of the zoo
    frozen = online_att.jobs()  # the frozen-attitude stack, for the comparison (item 6)
    flown, logs = run_matrix(duration=duration, weights=weights, jobs=jobs, progress=progress,
                             extra=zoo + frozen, robust=robust)
    paper_rows = flown[:len(flown) - len(zoo) - len(frozen)]  # what the claims judge
    rows = flown[:len(flown) - len(frozen)]  # metrics.csv: the matrix, then the zoo
    att = online_att.compare(flown, logs)
    missing = {p: list(missing_for(p)) for p in PROFILES}
    tmp = new_output_dir(out)
    try:
        atomic_write_text(tmp / "metrics.csv", metrics_csv(rows))
        atomic_write_text(tmp / "metrics.json", metrics_to_json(rows))
        atomic_write_text(tmp / "online_att.md", online_att.markdown(att))
        atomic_write_text(tmp / "online_att.csv", online_att.csv_text(att))
        figures = make_figures({k: v for k, v in logs.items() if k[1] != online_att.FROZEN},
                               tmp / "figures", jobs=jobs)
        claims = {p: evaluate_claims(paper_rows, profile=p) for p in PROFILES}
        drift = drift_results(60.0 if quick else None)
        atomic_write_text(tmp / "zoo.md", zoo_markdown(rows) + "\nDrift test (docs/robust.md)"
                          ":\n\n" + drift_markdown(drift))
        zoo_figs = zoo_figures(rows, tmp / "figures") + drift_figures(drift, tmp / "figures")
        save_claims(tmp / "claims.md", claims)
        wall = time.perf_counter() - t0
        nets = load_weights(weights_for("paper", weights))
        meta = {"version": __version__, "command": command,
                "seed": {"scenarios": {s: load_scenario(s).seed for s in SCENARIOS},
                         "networks": nets["position_meta"].get("seed"),
                         **_other_network_seeds(weights)},
                "quick": quick,
                "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "wall_s": wall,
                "machine": f"{platform.platform()}, {os.cpu_count()} cores, Python {platform.python_version()}",
                "weights": str(weights or "shipped"),
                "profiles": {p: list(controllers_for(p)) for p in PROFILES},
                "not_in_profile": missing, "reference": REFERENCE,
                "robust": dict(robust) if robust else "the profiles' defaults"}
        scen = [load_scenario(s).describe() for s in SCENARIOS]
        figures = [(str(tmp / "figures" / Path(p).name), c) for p, c in figures]
        zoo_figs = [(str(tmp / "figures" / Path(p).name), c) for p, c in zoo_figs]
        build_report(tmp, rows, claims, figures, scen, meta,
                     sections=[online_att.section_html(att), beyond_section(rows, zoo_figs),
                               *(f(tmp) for f in more_sections)])
        save_headline(tmp / "headline.md", rows, claims, meta)
        atomic_write_text(tmp / "run.json", json.dumps(meta, indent=2))
        publish_output_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"rows": rows, "claims": claims, "wall_s": wall, "out": str(out),
            "flights": len(rows), "missing": missing, "extra_flights": len(frozen),
            "online_att": att}


# ----- `quadmrac reproduce` (cli.py parses the options and draws the progress bar) -----------
def check_reproduce_inputs(out, jobs: int | None = None, weights=None, robust: str | None = None,
                           weights_errors=contextlib.nullcontext):
    """Fail before anything is flown (``--jobs``, ``--robust``, the weights, ``--out``);
    returns the checked ``--robust`` table (None: the profiles' defaults). ``weights_errors``:
    a context manager around the weights' and the output's checks (the CLI's names the
    option)."""
    if jobs is not None and jobs < 1:
        raise ValueError(f"--jobs must be an integer >= 1, got {jobs}")
    if robust is not None:
        from ..robust_settings import parse_cli

        robust = parse_cli(robust)
    with weights_errors():
        check_inputs(out, weights)
    return robust


def reproduce_flights() -> int:
    """The flights :func:`reproduce` flies (its progress bar's total)."""
    from . import online_att

    return len(matrix_jobs()) + len(zoo_jobs()) + len(online_att.jobs())


def reproduce_text(res: dict, out) -> str:
    """What `quadmrac reproduce` prints: the RMSE tables, what is missing, the verdicts."""
    lines = []
    rows = res["rows"]
    cols = list(dict.fromkeys((r["controller"], r.get("profile") or "paper") for r in rows))
    cols.sort(key=lambda cp: cp[0] == REFERENCE)  # the reference column last
    heads = [f"{c}/{p}" if c != REFERENCE else f"{c} (ref)" for c, p in cols]
    width = max(16, max((len(h) for h in heads), default=0) + 2)
    cell = {(r["scenario"], r["controller"], r.get("profile") or "paper"): r for r in rows}
    for key, what in (("rmse_position_m", "position RMSE vs desired [m]"),
                      ("rmse_position_settled_m", "settled position RMSE (t >= settle_s) [m]")):
        lines.append(f"{what}:")
        lines.append(f"{'scenario':<22}" + "".join(f"{h:>{width}}" for h in heads))
        for s in SCENARIOS:
            cells = []
            for c, p in cols:
                r = cell.get((s, c, p))
                v = None if r is None else r.get(key)
                cells.append(f"{'-':>{width}}" if r is None else f"{'DIVERGED':>{width}}"
                             if r["diverged"] else f"{'n/a':>{width}}" if v is None
                             else f"{v:{width}.4f}")
            lines.append(f"{s:<22}" + "".join(cells))
        lines.append("")
    for p in PROFILES:
        if res["missing"].get(p):
            lines.append(f"not in the {p} profile yet: {', '.join(res['missing'][p])}")
    for p, claims in res["claims"].items():
        lines.append(f"claims, {p} profile:")
        lines += [f"  {c['id']}: {c['verdict']:<14} {c['claim']}" for c in claims]
    lines.append(f"wrote {out}/ ({res['flights']} flights; report.html, claims.md, metrics.csv, "
                 f"figures/; online_att.md from {res['extra_flights']} more flights) in "
                 f"{res['wall_s']:.1f} s")
    return "\n".join(lines)
