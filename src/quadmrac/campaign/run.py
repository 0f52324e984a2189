"""Running a campaign on Dask: batches of flights, Parquet parts, resume, campaign.json.

``DIR/flights.parquet/`` is a directory of part files ``part-<controller>-<first>-<last>.parquet``
(first and last flight index of the part), one per finished batch, each written atomically
(:func:`quadmrac.io.atomic_write`) by this process as its batch comes back, so a killed
campaign keeps every finished batch and a reader never sees half a part. One row per flight:
``controller``, ``index``, ``seed``, each varied key (its own name, e.g. ``plant.m``), then every
key of :func:`quadmrac.flight_metrics` (lists spread into ``_x _y _z`` / ``_1 .. _4`` columns as
in ``metrics.csv``; ``diverged``, ``diverged_reason`` among them). ``pyarrow.parquet.read_table``
or ``pandas.read_parquet`` read the directory in one call; :func:`read_flights` also drops
duplicates (by controller, index) and sorts.

A batch is up to ``batch_size`` flights of one controller and one vehicle shape (duration,
sensor delay, names: :func:`.spec.shape_key`), flown by
:func:`fly_batch` (a pure function of its arguments: :func:`.engine.fly_flights`, then the
metrics) in a Dask task. A worker that dies takes its tasks with it and the scheduler runs them
again elsewhere; a rerun of the command flies only the (controller, index) pairs no part holds.
``DIR/campaign.json`` keeps the spec (a rerun with another spec is refused), the scenario
flown, the versions and the progress; it is rewritten atomically as parts arrive.
"""

from __future__ import annotations

import datetime as _dt
import json
import sys
import time
from pathlib import Path

from .. import __version__
from ..io import atomic_write, atomic_write_text
from . import engine
from .engine import (DEFAULT_BATCH, LOCK, default_batch_size, fly_tasks, folder_lock,  # noqa: F401
                     local_cluster, local_threads)
from .spec import (FlightSpec, Spec, SpecError, all_flights, apply_values, check_spec_size,
                   flight, load_spec, shape_key)

PARTS = "flights.parquet"
STATE = "campaign.json"
SUMMARY = "summary.html"
STRING_COLUMNS = ("controller", "scenario", "profile", "diverged_reason")
INT_COLUMNS = ("index", "seed")
BOOL_COLUMNS = ("diverged",)
WALL_COLUMNS = ("wall_s",)


# ----- the task --------------------------------------------------------------------------------
def fly_batch(base, controller: str, profile: str, flights: list[FlightSpec],
              numba_threads: int | None = None, sensing_loop: bool = False) -> list[dict]:
    """Fly ``flights`` (one controller, one duration; :func:`.engine.fly_flights`); one row
    each.

    Pure: the rows depend on the arguments only (not on ``numba_threads``, which picks the
    single-flight or the batch loop, and ``sensing_loop``), so a task run twice gives the same
    rows."""
    from ..analysis.experiments import _flatten
    from ..analysis.metrics import flight_metrics

    scenarios = [apply_values(base, f.values, f.seed) for f in flights]
    logs = engine.fly_flights(scenarios, controller, profile, numba_threads, sensing_loop)
    rows = []
    for f, sc, log in zip(flights, scenarios, logs):
        m = flight_metrics(log, sc.params.w_max)
        del m["controller"]
        rows.append({"controller": f.controller, "index": f.index, "seed": f.seed,
                     **f.values, **_flatten(m)})
    return rows


# ----- parts -------------------------------------------------------------------------------------
def _schema(row: dict):
    """Strings (the named columns and any text value, e.g. a categorical varied key), int64,
    booleans, float64 for the rest."""
    import pyarrow as pa

    def kind(c):
        return (pa.string() if c in STRING_COLUMNS or isinstance(row[c], str) else pa.int64()
                if c in INT_COLUMNS else pa.bool_() if c in BOOL_COLUMNS
                or isinstance(row[c], bool) else pa.float64())
    return pa.schema([(c, kind(c)) for c in row])


def write_part(parts_dir: Path, rows: list[dict]) -> Path:
    """One part file of ``rows`` (one controller), written atomically."""
    idx = [r["index"] for r in rows]
    return write_rows(parts_dir / f"part-{rows[0]['controller']}-{min(idx)}-{max(idx)}.parquet",
                      rows)


def write_rows(path: Path, rows: list[dict]) -> Path:
    """``rows`` (dicts of the same keys) as one Parquet file, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows, schema=_schema(rows[0]))
    return atomic_write(path, lambda fh: pq.write_table(table, fh))


def _part_files(parts_dir: Path) -> list[Path]:
    if not parts_dir.is_dir():
        return []
    return sorted(p for p in parts_dir.iterdir()
                  if p.name.startswith("part-") and p.name.endswith(".parquet"))


def read_flights(out):
    """Every row of ``out``'s parts as a pyarrow Table, one per (controller, index), sorted by
    them (None if there is no part yet)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = _part_files(Path(out) / PARTS)
    if not files:
        return None
    table = pa.concat_tables([pq.read_table(f) for f in files])
    keys = list(zip(table["controller"].to_pylist(), table["index"].to_pylist()))
    first = {}
    for i, k in enumerate(keys):
        first.setdefault(k, i)
    order = sorted(first, key=lambda k: k)
    return table.take(pa.array([first[k] for k in order], type=pa.int64()))


def done_keys(out) -> set:
    import pyarrow.parquet as pq

    keys = set()
    for f in _part_files(Path(out) / PARTS):
        t = pq.read_table(f, columns=["controller", "index"])
        keys.update(zip(t["controller"].to_pylist(), t["index"].to_pylist()))
    return keys


# ----- campaign.json ---------------------------------------------------------------------------
def _versions() -> dict:
    import dask
    import numba
    import numpy
    import pyarrow

    import distributed

    return {"quadmrac": __version__, "python": sys.version.split()[0], "numpy": numpy.__version__,
            "numba": numba.__version__, "dask": dask.__version__,
            "distributed": distributed.__version__, "pyarrow": pyarrow.__version__}


def _plain_json(obj):
    from ..analysis.metrics import metrics_to_json

    return json.loads(metrics_to_json(obj))


def _scenario_json(spec: Spec) -> dict:
    d = _plain_json(spec.base.describe())
    d.pop("source", None)  # where the package is installed does not change a flight
    return d


def check_out_dir(out: Path, spec: Spec) -> dict | None:
    """The state of an earlier run of the same spec in ``out`` (None if ``out`` is new);
    another spec, or a folder that is not a campaign, is refused in one line."""
    return engine.check_out_dir(out, STATE, {"spec": spec.to_json(),
                                             "scenario": _scenario_json(spec)},
                                "campaign", "another spec", "its spec")


def write_state(out: Path, spec: Spec, done: int, created: str, command: str) -> None:
    state = {"spec": spec.to_json(), "scenario": _scenario_json(spec),
             "spec_file": spec.source, "versions": _versions(),
             "progress": {"done": done, "total": spec.total},
             "created": created, "updated": _now(), "command": command}
    atomic_write_text(out / STATE, json.dumps(state, indent=2) + "\n")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# ----- batching and the cluster -------------------------------------------------------------------
def batches(spec: Spec, todo: list[FlightSpec], batch_size: int) -> list[list[FlightSpec]]:
    """Up to ``batch_size`` flights of one controller and one vehicle shape each (the values
    of :func:`.spec.shape_key`: duration, sensor delay, categorical values), in index order."""
    groups: dict = {}
    for f in todo:
        groups.setdefault((f.controller, shape_key(spec, f.values)), []).append(f)
    return [g[i:i + batch_size] for g in groups.values() for i in range(0, len(g), batch_size)]


def run(spec_path, out, workers: int | None = None, scheduler: str | None = None,
        batch_size: int | None = None, client=None, progress: bool = True,
        command: str = "") -> dict:
    """Fly the flights of ``spec_path`` that ``out`` does not hold yet, then write summary.html.

    ``client``: a ``distributed.Client`` to use (else one on ``scheduler``, else on a new
    LocalCluster of ``workers`` processes, default all cores). Returns counts and paths."""
    check_engine_options(workers, scheduler, batch_size)
    engine.prestart(workers, scheduler, client)  # its imports overlap the checks below
    spec = load_spec(spec_path)
    check_spec_size(spec, batch_size or DEFAULT_BATCH)
    out = Path(out)
    with folder_lock(out, "campaign"):
        return _run_locked(spec, spec_path, out, workers, scheduler, batch_size, client,
                           progress, command)


def check_engine_options(workers, scheduler, batch_size) -> None:
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be an integer >= 1, got {workers}")
    if batch_size is not None and batch_size < 1:
        raise ValueError(f"--batch-size must be an integer >= 1, got {batch_size}")
    if workers is not None and scheduler is not None:
        raise ValueError("--workers starts a local cluster; with --scheduler the cluster's own "
                         "workers fly: give one of them")


def _run_locked(spec, spec_path, out, workers, scheduler, batch_size, client, progress,
                command) -> dict:
    state = check_out_dir(out, spec)
    created = state["created"] if state else _now()
    done = done_keys(out)
    todo = [f for f in all_flights(spec) if (f.controller, f.index) not in done]
    n_done = [spec.total - len(todo)]

    def start() -> None:  # once the cluster is there: nothing is written before
        parts = out / PARTS
        parts.mkdir(parents=True, exist_ok=True)
        for stale in parts.glob(".part-*.tmp"):  # a write cut by a kill, never renamed
            stale.unlink()
        write_state(out, spec, n_done[0], created, command)

    def make_tasks(n_threads, threads):
        from dask.base import tokenize

        size = batch_size or default_batch_size(len(todo), n_threads)
        token = tokenize(json.dumps(spec.to_json(), sort_keys=True), _scenario_json(spec))
        return [(f"quadmrac-campaign-{spec.name}-{b[0].controller}-{b[0].index}-"
                 f"{b[-1].index}-{token}", fly_batch, (spec.base, b[0].controller, spec.profile, b),
                 (b[0].controller, spec.profile, apply_values(spec.base, b[0].values, b[0].seed)))
                for b in batches(spec, todo, size)]

    def write(rows) -> None:
        write_part(out / PARTS, rows)
        n_done[0] += len(rows)

    t0 = time.perf_counter()
    times = {"start_s": 0.0, "first_s": None, "compiled": 0}
    if todo:
        times = fly_tasks(make_tasks, write, workers=workers, scheduler=scheduler,
                          client=client, progress=progress, total=spec.total,
                          initial=n_done[0], desc=spec.name, start=start,
                          tick=lambda: write_state(out, spec, n_done[0], created, command))
        write_state(out, spec, n_done[0], created, command)
    else:
        start()
    t1 = time.perf_counter()
    from .summary import build_summary

    build_summary(out, spec, read_flights(out), command_spec=str(spec.source))
    t2 = time.perf_counter()
    return {"flown": len(todo), "done": n_done[0], "total": spec.total, "wall_s": t2 - t0,
            "fly_s": t1 - t0, **times, "summary_s": t2 - t1, "out": str(out)}


# ----- one flight alone ----------------------------------------------------------------------------
def refly(spec_path, out, only: str) -> tuple[dict, Path]:
    """Fly flight ``CONTROLLER:INDEX`` of the spec alone (simulate, in this process) and write
    ``out/reflown/<controller>-<index>/`` (metrics.json, flight.csv, figures/)."""
    import shutil

    from ..analysis.metrics import flight_metrics
    from ..fly import write_outputs
    from ..io import new_output_dir, publish_output_dir
    from ..sim.simulate import simulate

    spec = load_spec(spec_path)
    controller, sep, index = only.rpartition(":")
    if not sep or controller not in spec.controllers or not index.isdigit() \
            or int(index) >= spec.flights:
        raise SpecError("--only", None, f"must be CONTROLLER:INDEX with CONTROLLER one of "
                        f"{', '.join(spec.controllers)} and INDEX in [0, {spec.flights - 1}], "
                        f"got {only!r}")
    out = Path(out)
    check_out_dir(out, spec)
    f = flight(spec, controller, int(index))
    sc = apply_values(spec.base, f.values, f.seed)
    log = simulate(sc, controller, profile=spec.profile)
    m = flight_metrics(log, sc.params.w_max)
    dest = out / "reflown" / f"{controller}-{f.index}"
    tmp = new_output_dir(dest)
    try:
        write_outputs(log, m, tmp, figures=True)
        publish_output_dir(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"controller": controller, "index": f.index, "seed": f.seed, **f.values, **m}, dest
