"""``quadmrac bench SUITE --out DIR``: a suite's conditions x stacks x paired seeds on Dask.

The campaign machinery (:mod:`.engine`): batches of flights of one (condition, trajectory,
stack) in Dask tasks (one scenario per batch, so its vehicles share every array shape), each
batch's rows written as it comes back as ``DIR/flights.parquet/part-<condition>-<trajectory>-
<stack>-<first>-<last>.parquet`` (atomically), a rerun flies only the flights no part holds, a
killed worker's tasks run again elsewhere, a lock keeps a second run out of DIR.

Rows: ``suite, condition, trajectory, stack, index, seed, failed, failure_reason``, then every
key of :func:`quadmrac.flight_metrics` (lists spread as in ``metrics.csv``) but
``controller``; ``saturation_cmd_fraction`` is the saturation of the commanded rotor speeds.
``DIR/scenarios/<condition>-<trajectory>.toml`` are the scenarios flown (with ``fly --seed``
they re-fly any flight), ``DIR/bench.json`` the suite, versions, progress and results,
``DIR/bench.html`` the page (:mod:`.bench_page`).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

from ..io import atomic_write_text
from . import engine
from .engine import default_batch_size, fly_tasks, folder_lock
from .run import _now, _versions, _part_files, write_rows
from .spec import SpecError, check_size
from .suite import (SCENARIOS, BenchFlight, Suite, all_flights, load_suite, scenario_file)
from .tomlw import dumps

PARTS = "flights.parquet"
STATE = "bench.json"
PAGE = "bench.html"
RMSE = "rmse_position_settled_m"
KEY = ("condition", "trajectory", "stack", "index")


def failure(m: dict, fail_rmse_m: float) -> str:
    """Why a flight failed ("" if it did not): divergence, or settled RMSE above the limit."""
    if m["diverged"]:
        return f"diverged: {m['diverged_reason']}"
    v = m[RMSE]
    if v is None or math.isnan(v):
        return "no settled window (flight shorter than settle_s)"
    if v > fail_rmse_m:
        return f"settled RMSE above {fail_rmse_m:g} m"
    return ""


def fly_batch(scenario, stack: str, profile: str, suite_name: str, fail_rmse_m: float,
              flights: list[BenchFlight], numba_threads: int | None = None,
              sensing_loop: bool = False) -> list[dict]:
    """Fly ``flights`` (one condition, trajectory and stack; :func:`.engine.fly_flights` of
    ``numba_threads`` and ``sensing_loop``, which do not change the rows). Pure."""
    from ..analysis.experiments import _flatten
    from ..analysis.metrics import flight_metrics

    scenarios = [scenario.with_(seed=f.seed) for f in flights]
    logs = engine.fly_flights(scenarios, stack, profile, numba_threads, sensing_loop)
    rows = []
    for f, sc, log in zip(flights, scenarios, logs):
        m = flight_metrics(log, sc.params.w_max)
        del m["controller"]
        why = failure(m, fail_rmse_m)
        rows.append({"suite": suite_name, "condition": f.condition, "trajectory": f.trajectory,
                     "stack": f.stack, "index": f.index, "seed": f.seed, "failed": bool(why),
                     "failure_reason": why, **_flatten(m)})
    return rows


# ----- parts and state ------------------------------------------------------------------------
def part_path(out: Path, rows: list[dict]) -> Path:
    r = rows[0]
    idx = [x["index"] for x in rows]
    return (Path(out) / PARTS /
            f"part-{r['condition']}-{r['trajectory']}-{r['stack']}-{min(idx)}-{max(idx)}.parquet")


def read_rows(out):
    """Every row of ``out``'s parts (pyarrow Table), one per (condition, trajectory, stack,
    index), sorted by them; None without a part."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = _part_files(Path(out) / PARTS)
    if not files:
        return None
    table = pa.concat_tables([pq.read_table(f) for f in files])
    keys = list(zip(*(table[k].to_pylist() for k in KEY)))
    first = {}
    for i, k in enumerate(keys):
        first.setdefault(k, i)
    return table.take(pa.array([first[k] for k in sorted(first)], type=pa.int64()))


def done_keys(out) -> set:
    import pyarrow.parquet as pq

    keys = set()
    for f in _part_files(Path(out) / PARTS):
        t = pq.read_table(f, columns=list(KEY))
        keys.update(zip(*(t[k].to_pylist() for k in KEY)))
    return keys


def _identity(suite: Suite) -> dict:
    """What a rerun into the same folder must match: the suite and every scenario table."""
    return {"suite": suite.to_json(),
            "scenarios": {f"{c}-{t}": table for (c, t), (_, table) in suite.scenarios.items()}}


def check_out_dir(out: Path, suite: Suite) -> dict | None:
    """The state of an earlier run of the same suite and options in ``out`` (None if new)."""
    return engine.check_out_dir(out, STATE, _identity(suite), "bench",
                                "another suite or options", "the same ones")


def write_state(out: Path, suite: Suite, done: int, created: str, command: str,
                results: dict | None = None) -> None:
    state = {**_identity(suite), "suite_file": suite.source, "versions": _versions(),
             "progress": {"done": done, "total": suite.total}, "created": created,
             "updated": _now(), "command": command}
    if results is not None:
        state["results"] = results
    atomic_write_text(out / STATE, json.dumps(state, indent=2, allow_nan=False) + "\n")


# ----- the run ---------------------------------------------------------------------------------
def batches(todo: list[BenchFlight], size: int) -> list[list[BenchFlight]]:
    groups: dict = {}
    for f in todo:
        groups.setdefault((f.condition, f.trajectory, f.stack), []).append(f)
    return [g[i:i + size] for g in groups.values() for i in range(0, len(g), size)]


def run(suite_src, out, stacks=None, seeds=None, trajectories=None, profile=None,
        workers: int | None = None, scheduler: str | None = None,
        batch_size: int | None = None, client=None, progress: bool = True,
        command: str = "") -> dict:
    """Fly what ``out`` does not hold yet of the suite, then write bench.json and bench.html."""
    from .run import check_engine_options

    check_engine_options(workers, scheduler, batch_size)
    engine.prestart(workers, scheduler, client)  # its imports overlap the checks below
    suite = load_suite(suite_src, stacks=stacks, seeds=seeds, trajectories=trajectories,
                       profile=profile)
    for (c, t), (sc, _) in suite.scenarios.items():
        check_size(suite.source, f"conditions.{c}", sc, batch_size or 32)
    out = Path(out)
    with folder_lock(out, "bench"):
        return _run_locked(suite, out, workers, scheduler, batch_size, client, progress,
                           command)


def _run_locked(suite, out, workers, scheduler, batch_size, client, progress, command):
    state = check_out_dir(out, suite)
    created = state["created"] if state else _now()
    done = done_keys(out)
    todo = [f for f in all_flights(suite)
            if (f.condition, f.trajectory, f.stack, f.index) not in done]
    n_done = [suite.total - len(todo)]

    def start() -> None:
        (out / PARTS).mkdir(parents=True, exist_ok=True)
        for stale in (out / PARTS).glob(".part-*.tmp"):
            stale.unlink()
        (out / SCENARIOS).mkdir(exist_ok=True)
        for (c, t), (_, table) in suite.scenarios.items():
            atomic_write_text(scenario_file(out, c, t), dumps(table))
        write_state(out, suite, n_done[0], created, command)

    def make_tasks(n_threads, threads):
        from dask.base import tokenize

        size = batch_size or default_batch_size(len(todo), n_threads)
        token = tokenize(json.dumps(_identity(suite), sort_keys=True))
        tasks = []
        for b in batches(todo, size):
            f = b[0]
            sc, _ = suite.scenarios[(f.condition, f.trajectory)]
            key = (f"quadmrac-bench-{suite.name}-{f.condition}-{f.trajectory}-{f.stack}-"
                   f"{f.index}-{b[-1].index}-{token}")
            tasks.append((key, fly_batch, (sc, f.stack, suite.profile, suite.name,
                                           suite.fail_rmse_m, b), (f.stack, suite.profile, sc)))
        return tasks

    def write(rows) -> None:
        write_rows(part_path(out, rows), rows)
        n_done[0] += len(rows)

    t0 = time.perf_counter()
    times = {"start_s": 0.0, "first_s": None, "compiled": 0}
    if todo:
        times = fly_tasks(make_tasks, write, workers=workers, scheduler=scheduler,
                          client=client, progress=progress, total=suite.total,
                          initial=n_done[0], desc=f"bench {suite.name}", start=start,
                          tick=lambda: write_state(out, suite, n_done[0], created, command))
    else:
        start()
    t1 = time.perf_counter()
    from .bench_page import build_page, results

    table = read_rows(out)
    rows = table.to_pylist() if table is not None else []
    res = results(suite, rows)
    write_state(out, suite, n_done[0], created, command, res)
    build_page(out, suite, rows, res)
    t2 = time.perf_counter()
    return {"flown": len(todo), "done": n_done[0], "total": suite.total, "wall_s": t2 - t0,
            "fly_s": t1 - t0, **times, "page_s": t2 - t1, "out": str(out),
            "results": res, "suite": suite}


def main(suite, out, stacks, seeds, trajectories, workers, scheduler, batch_size, profile,
         command: str) -> dict:
    """The body of ``quadmrac bench`` (the click command in :mod:`quadmrac.cli` calls it)."""
    from importlib.util import find_spec

    import click

    from .engine import interrupts

    missing = [m for m in ("distributed", "pyarrow") if find_spec(m) is None]
    if missing:
        raise ValueError(f"quadmrac bench needs {' and '.join(missing)}: pip install "
                         "'quadmrac[campaign]'")

    def split(v):
        return None if v is None else [x.strip() for x in v.split(",") if x.strip()]
    try:
        with interrupts():
            res = run(suite, out, stacks=split(stacks), seeds=seeds,
                      trajectories=split(trajectories), profile=profile, workers=workers,
                      scheduler=scheduler, batch_size=batch_size, command=command)
    except KeyboardInterrupt:
        click.echo(f"\nquadmrac: interrupted; the finished batches are kept in {out}/: rerun "
                   "the same command to fly the rest", err=True)
        sys.exit(130)
    from .bench_page import text_table

    click.echo(text_table(res["suite"], res["results"]))
    click.echo(f"{res['flown']} flights flown in {res['fly_s']:.1f} s; {res['done']} of "
               f"{res['total']} done; wrote {out}/flights.parquet/, {STATE}, {PAGE}")
    return res


def report_section(folder, workers: int | None = None, suite_src="quick") -> str:
    """For ``quadmrac reproduce``: fly ``suite_src`` (the quick suite) into ``folder``, write
    ``folder``.md (its table) beside it and return the report's HTML section. Without the
    campaign extra (distributed, pyarrow) the section says so and nothing is flown."""
    from importlib.util import find_spec

    from .bench_page import markdown_table, section_html

    missing = [m for m in ("distributed", "pyarrow") if find_spec(m) is None]
    if missing:
        return section_html(None, None, f"Not flown: needs {' and '.join(missing)} (pip "
                            "install 'quadmrac[campaign]').")
    folder = Path(folder)
    res = run(suite_src, folder, workers=workers, progress=False,
              command=f"quadmrac bench {suite_src} --out {folder.name}")
    suite = res["suite"]
    atomic_write_text(folder.parent / f"{folder.name}.md",
                      f"# quadmrac bench {suite.name}\n\n{suite.description}; failures / "
                      f"flights (diverged or settled RMSE > {suite.fail_rmse_m:g} m), median "
                      "settled RMSE [cm].\n\n" + markdown_table(suite, res["results"]))
    return section_html(suite, res["results"],
                        f"{res['done']} flights in {res['fly_s']:.1f} s.")


__all__ = ["report_section", "run", "main", "read_rows", "failure", "SpecError"]
