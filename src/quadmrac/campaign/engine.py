"""What campaigns and benches share: the Dask cluster, the tasks, the loops they compile, the
output folder's state and lock, signals.

:func:`fly_tasks` runs a list of pure tasks (each returns the rows of one batch of flights) on
a LocalCluster of ``workers`` processes, on a scheduler, or on a given client, and hands each
finished batch's rows to ``write`` in the calling process (the only one that writes files).
Each task names the stack it flies; a stack's flights fly one compiled loop (with the sensors
of sensing/ if any of them has them: :func:`sensing_loops`; on a local worker, one process per
core, the single-flight loop: :func:`fly_flights`). A loop the disk cache does not hold yet is
compiled once, by one worker, before the flights that need it (:func:`compile_loop`), so the
other workers load it from Numba's cache instead of each compiling it; and before the loops,
their parts (the shared plant, world and sensing functions; each stack's laws) are compiled
as tasks of their own, so that no two workers compile the same function at once
(:func:`_compile_tasks`).
The local workers are forked from a server process that has imported what their tasks need
(:func:`start_forkserver`, started early), rather than each started as a new interpreter.
:func:`check_out_dir` is the state check of an output folder (a rerun must be of the same
spec or suite); :func:`folder_lock` keeps a second run out of it while the first runs;
:func:`interrupts` turns SIGTERM into Ctrl-C for the calling process, and the local workers
ignore SIGINT (they are ended by the cluster's shutdown, not by the terminal's Ctrl-C, so
they print nothing).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import time
import uuid
from pathlib import Path

from .. import interrupts as _pending

DEFAULT_BATCH = 32
LOCK = ".lock"


def default_batch_size(n_todo: int, n_threads: int) -> int:
    """At most DEFAULT_BATCH, and at least four batches per worker thread when there are enough
    flights (so that the workers stay busy to the end)."""
    return max(1, min(DEFAULT_BATCH, math.ceil(n_todo / (4 * max(n_threads, 1)))))


def local_threads(workers: int) -> int:
    """Numba threads per local worker: the cores shared among the workers."""
    return max(1, (os.cpu_count() or 1) // workers)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while child processes start (an ignored signal stays ignored across
    exec, and Python then installs no KeyboardInterrupt handler in them)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


# what a local worker's tasks import: loaded once in the server the workers are forked from
PRELOAD = ("distributed", "quadmrac.campaign.run", "quadmrac.campaign.bench",
           "quadmrac.analysis.experiments", "quadmrac.analysis.metrics", "quadmrac.sim.simulate")


def start_forkserver() -> None:
    """Start (once per process; it returns at once) the server process the local workers are
    forked from: it imports :data:`PRELOAD` meanwhile, so a worker starts as a fork of it
    instead of a new interpreter importing distributed, NumPy, Numba and quadmrac (measured:
    benchmarks/campaign_speed.py, docs/benchmarks.md). Started with SIGINT ignored, which its
    children inherit. Safe to fork: the server never runs a compiled kernel (no Numba
    threads), and forks from one thread."""
    import multiprocessing
    from multiprocessing import forkserver

    multiprocessing.get_context("forkserver").set_forkserver_preload(list(PRELOAD))
    with _sigint_ignored():
        forkserver.ensure_running()


def in_process(workers, scheduler, client) -> bool:
    """Whether the flights are flown here, without a cluster: ``--workers 1`` (the rows are
    the same: each task is a pure function of its arguments)."""
    return client is None and scheduler is None and workers == 1


def prestart(workers, scheduler, client=None) -> None:
    """Start the local workers' server now if a LocalCluster will be needed (call it first:
    it imports while the spec or suite is read and checked)."""
    if client is None and scheduler is None and workers != 1:
        start_forkserver()


@contextlib.contextmanager
def local_cluster(workers: int):
    """A LocalCluster of ``workers`` processes forked from :func:`start_forkserver`'s server,
    one Dask thread each, that ignore SIGINT and log only CRITICAL (a task's error reaches
    this process through its future; at an interrupt, the workers would log the closed
    scheduler, with tracebacks); no dashboard."""
    import logging

    import dask

    import distributed.utils

    start_forkserver()
    # distributed's own forkserver preload imports pandas and others here first: ours is set
    setattr(distributed.utils, "_forkserver_preload_set", True)
    from distributed import LocalCluster

    # for the cluster's life: a worker the nanny restarts is forked the same way
    with dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}):
        with _sigint_ignored():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.CRITICAL,
                                   # its HTTP server (health routes) on a free local port: on
                                   # the default, a second cluster warns of the port in use
                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        with cluster:
            yield cluster


# ----- the flight loops the tasks fly --------------------------------------------------------------
def senses(scenario) -> bool:
    """Whether a scenario has the sensors of sensing/ (its flights call the estimator)."""
    return getattr(scenario, "sensing", None) is not None


def sensing_loops(tasks) -> dict:
    """{(stack, profile): whether any of the tasks' flights of that stack has the sensors of
    sensing/} (then the stack's compile task compiles the estimator too; one loop flies every
    flight, with or without them: tests/sim/test_sensing_loop.py)."""
    out: dict = {}
    for *_, (name, profile, scenario) in tasks:
        out[(name, profile)] = out.get((name, profile), False) or senses(scenario)
    return out


def fly_flights(scenarios, stack: str, profile: str, numba_threads: int | None = None,
                sensing_loop: bool = False, duration: float | None = None) -> list:
    """The FlightLogs of a task's flights (the same whatever the arguments after
    ``profile``): with one Numba thread (a local worker: one process per core) one after the
    other through the single-flight loop (:func:`quadmrac.sim.simulate.simulate_each`: no
    parallel kernel to compile), else in the parallel batch loop
    (:func:`quadmrac.simulate_batch`) on ``numba_threads`` threads (None: Numba's default, a
    scheduler of others)."""
    from ..sim.simulate import simulate_batch, simulate_each

    if numba_threads:
        import numba

        numba.set_num_threads(min(numba_threads, numba.config.NUMBA_NUM_THREADS))
    fly = simulate_each if numba_threads == 1 else simulate_batch
    return fly(scenarios, stack, duration=duration, profile=profile, sensing_loop=sensing_loop)


def compile_loop(scenario, stack: str, profile: str, numba_threads: int | None = None,
                 sensing_loop: bool = False) -> float:
    """Compile (or load from Numba's disk cache) the loop :func:`fly_flights` flies for
    ``stack``'s flights like ``scenario``, in this process: a 0.05 s flight. Returns its wall
    seconds."""
    t0 = time.perf_counter()
    fly_flights([scenario], stack, profile, numba_threads, sensing_loop, duration=0.05)
    return time.perf_counter() - t0


def compile_parts(scenario, stack: str, profile: str, laws: bool, sensing_loop: bool) -> float:
    """Compile (or load) the laws of ``stack`` (``laws``) or the functions every loop shares
    (:func:`quadmrac.sim.simulate.compile_parts`), in this process. Returns its wall seconds."""
    from ..sim.simulate import compile_parts as parts

    t0 = time.perf_counter()
    parts(scenario, stack, profile, laws=laws, shared=not laws, sensing_loop=sensing_loop)
    return time.perf_counter() - t0


def is_compiled(key: tuple, numba_threads: int | None = None) -> bool:
    """Whether Numba's disk cache (or this process) holds what the flights of ``key`` =
    (stack, profile, sensing) compile: the loop (the single-flight one with one thread, else
    the batch loop), the stack's laws' ticks and logs, and the estimator if sensing."""
    from ..control.stacks import get_stack
    from ..sim import loop

    kernel = loop.kernels()[0 if numba_threads == 1 else 1]
    return all(loop.is_compiled(f)
               for f in loop.flight_parts(get_stack(key[0], key[1]), key[2], kernel))


def compile_order(keys) -> list:
    """Longest compile first (so that the last worker to finish is not the one that started
    the longest): loops with sensors (the estimator), then the network stacks (nnmrac-*,
    twice the others' compile time in docs/benchmarks.md), then the rest, each in the given
    order."""
    keys = list(keys)
    return sorted(keys, key=lambda k: (not k[2], not k[0].startswith("nnmrac"), keys.index(k)))


def _after(ready, fn, *args):
    """``fn(*args)``, run once ``ready`` (the compile task(s) it waits for, or None) has
    finished."""
    return fn(*args)


def _loops_line(keys, workers: int) -> str:
    from ..sim.loop import COMPILE_TIME

    names = ", ".join(dict.fromkeys(k[0] for k in keys))
    n = len(dict.fromkeys(k[:2] for k in keys))
    sensed = {k[2] for k in keys}
    which = ("with sensors" if sensed == {True} else "without sensors" if sensed == {False}
             else "with and without sensors")
    return (f"quadmrac: compiling the flights of {n} stack{'s' * (n != 1)} ({names}; {which}) "
            f"on {workers} worker{'s' * (workers != 1)}, first time only ({COMPILE_TIME} "
            "each)")


@contextlib.contextmanager
def interrupts():
    """SIGTERM handled as Ctrl-C (KeyboardInterrupt) in the calling process, for the body."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    _pending.clear()  # (one a run before this one was interrupted by is not this one's)

    def term(signum, frame):
        _pending.record(signum)  # (a raise in a GC callback is ignored: fly_tasks checks)
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, term)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def first_difference(a, b, prefix="") -> str:
    """Where two JSON values first differ, as ``'key.sub': A there, B here``."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if a.get(k) != b.get(k):
                return first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
    return f"'{prefix[:-1]}': {json.dumps(a)} there, {json.dumps(b)} here"


def check_out_dir(out: Path, state_name: str, identity: dict, what: str, other: str,
                  same: str) -> dict | None:
    """The state (``out/state_name``, JSON) of an earlier run into ``out``, None if ``out`` is
    new (or holds nothing but the lock and ``reflown/``, what ``--only`` writes).

    ``identity``: what a rerun into the same folder must match (its keys are looked up in the
    state; the first one holds the run's ``name``); another one is refused in one line
    naming the first difference (``what``: campaign or bench; ``other``: what differs;
    ``same``: what to rerun with), and so is a folder that holds other files and no state."""
    if not out.exists():
        return None
    if not out.is_dir():
        raise ValueError(f"--out '{out}' exists and is not a directory")
    state_file = out / state_name
    if not state_file.is_file():
        if any(p.name not in (LOCK, "reflown") for p in out.iterdir()):
            raise ValueError(f"--out '{out}' is not empty and holds no {state_name}: not a "
                             f"{what} folder; give a new folder")
        return None
    try:
        state = json.loads(state_file.read_text(encoding="utf-8"))
        old = {k: state[k] for k in identity}
        name = state[next(iter(identity))].get("name")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise ValueError(f"{state_file}: unreadable ({e}); give a new --out") from None
    new = json.loads(json.dumps(identity))
    if old != new:
        raise ValueError(f"--out '{out}' holds {what} '{name}' with {other} "
                         f"({first_difference(old, new)}); rerun with {same} or give a new "
                         "--out")
    return state


@contextlib.contextmanager
def folder_lock(out: Path, what: str):
    """Hold an exclusive lock on ``out/.lock`` (``out`` created if needed) for the body; a
    second holder is refused in one line. A folder this call created is removed again if the
    body leaves nothing in it but the lock."""
    import fcntl

    out = Path(out)
    path = out / LOCK
    try:
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:  # read-only, under a file, a name too long, ...
        raise ValueError(f"--out '{out}': cannot write there ({e.strerror or e})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ValueError(f"--out '{out}': another {what} is running into this folder "
                             f"(it holds {path}); wait for it or give another --out") from None
        try:
            yield
        finally:
            if created and [p.name for p in out.iterdir()] == [LOCK]:
                os.unlink(path)
                with contextlib.suppress(OSError):
                    out.rmdir()
    finally:
        os.close(fd)


def fly_tasks(make_tasks, write, *, workers=None, scheduler=None, client=None,
              progress=True, total=0, initial=0, desc="", start=None, tick=None) -> dict:
    """Run the tasks ``make_tasks(n_threads, numba_threads)`` gives (a list of ``(key, fn,
    args, loop)``, ``fn(*args, numba_threads, sensing_loop)`` returning a list of rows (of
    :func:`fly_flights` of those two), ``loop`` = ``(stack, profile, scenario)`` the stack
    and a scenario of its flights) and call ``write(rows)`` here for each
    finished one: on a new LocalCluster of ``workers`` processes (default all cores), on
    ``scheduler``, on ``client``, or here without a cluster with ``workers=1``.

    A stack's flights all fly one loop, with the sensors of sensing/ if any of them has
    them (:func:`sensing_loops`). On a cluster, each loop not compiled yet is compiled once first, by one worker (a task of
    its own, longest first, one line printed), and the flights of a loop wait for it only;
    on a scheduler of others (whose workers' caches this process cannot see) every loop gets
    that task (a cache load when compiled). ``start()`` is called once the cluster is ready
    (nothing should be written before), ``tick()`` at most once a second. Returns the seconds
    until the cluster was ready (``start_s``) and until the first batch was written
    (``first_s``), and how many loops were compiled (``compiled``; None on a scheduler)."""
    from contextlib import ExitStack

    from tqdm import tqdm

    t0 = time.perf_counter()
    local = client is None and scheduler is None
    threads = tasks = need = None  # threads None: a cluster of others' own Numba settings
    if local:  # what to fly and compile, while the workers' server imports
        workers = workers or os.cpu_count() or 1
        threads = local_threads(workers)
        tasks = make_tasks(workers, threads)
        need = [k for k in compile_order(_loops(tasks)) if not is_compiled(k, threads)]
        if need and workers > 1:
            print(_loops_line(need, workers), file=sys.stderr, flush=True)
    marks = {"start_s": None, "first_s": None, "compiled": None if need is None else len(need)}

    def ready() -> None:
        marks["start_s"] = time.perf_counter() - t0
        if start is not None:
            start()

    with ExitStack() as stack:
        bar = None

        def written(rows) -> None:
            nonlocal last
            _pending.check()  # an interrupt whose KeyboardInterrupt Python ignored
            write(rows)
            if marks["first_s"] is None:
                marks["first_s"] = time.perf_counter() - t0
            bar.update(len(rows))
            if tick is not None and time.monotonic() - last > 1.0:
                tick()
                last = time.monotonic()

        def new_bar():
            return stack.enter_context(tqdm(total=total, initial=initial, desc=desc,
                                            unit="flight", file=sys.stderr,
                                            disable=not progress))
        last = time.monotonic()
        if in_process(workers, scheduler, client):  # here: each task as a worker runs it
            ready()
            bar = new_bar()
            sensed = sensing_loops(tasks)
            for key, fn, args, (name, profile, _) in tasks:
                written(_run_task(desc, key, fn, *args, threads, sensed[(name, profile)]))
            return marks
        from distributed import Client, as_completed

        if local:
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster))
        elif client is None:
            try:
                client = stack.enter_context(Client(scheduler, timeout="30s"))
            except (OSError, TimeoutError, ValueError, TypeError) as e:
                raise ValueError(f"--scheduler {scheduler}: cannot connect ({e})") from None
        ready()
        if not local:
            tasks = make_tasks(sum(client.nthreads().values()), threads)
            need = compile_order(_loops(tasks))
        loops, sensed = _loops(tasks), sensing_loops(tasks)
        token = uuid.uuid4().hex[:12]  # fresh: a rerun on a scheduler compiles (loads) again
        compiled = _compile_tasks(client, need, loops, threads, token)
        futures = [client.submit(_after, compiled.get((*loop[:2], sensed[loop[:2]])), fn, *args,
                                 threads, sensed[loop[:2]], key=key, pure=False)
                   for key, fn, args, loop in tasks]
        bar = new_bar()
        for fut in as_completed(futures):
            written(_run_task(desc, fut.key, fut.result))
            fut.release()
    return marks


def _compile_tasks(client, need: list, loops: dict, threads, token: str) -> dict:
    """{loop key: the future of its compile} for the loops ``need`` (longest first). Their
    parts first, each a task of its own: the functions every loop shares (one task, first)
    and each stack's laws, then each loop once its parts are there (a loop's compile then
    only loads them from the cache): two workers never compile the same function at the same
    time, as two loops compiled at once would (the shared ones take about 20 s)."""
    if not need:
        return {}
    n = len(need)
    sensing = any(k[2] for k in need)
    first = next(k for k in need if k[2] == sensing)
    shared = client.submit(compile_parts, *loops[first], False, sensing, pure=False,
                           key=f"quadmrac-compile-shared-{int(sensing)}-{token}",
                           priority=2 * n + 1)
    out = {}
    for i, k in enumerate(need):
        name = f"{k[0]}-{k[1]}-{int(k[2])}-{token}"
        laws = client.submit(compile_parts, *loops[k], True, k[2], pure=False,
                             key=f"quadmrac-compile-laws-{name}", priority=2 * n - i)
        out[k] = client.submit(_after, (shared, laws), compile_loop, *loops[k], threads,
                               k[2], pure=False, key=f"quadmrac-compile-{name}", priority=n - i)
    return out


def _loops(tasks) -> dict:
    """{loop key (stack, profile, sensing): (scenario, stack, profile)} of the tasks' loops
    (the first scenario of each stack: what :func:`compile_loop` flies), in the tasks'
    order."""
    sensed = sensing_loops(tasks)
    loops: dict = {}
    for *_, (name, profile, scenario) in tasks:
        loops.setdefault((name, profile, sensed[(name, profile)]), (scenario, name, profile))
    return loops


def _run_task(desc: str, key: str, fn, *args):
    """``fn(*args)`` (a task, or a future's result); an error in it is one RuntimeError naming
    the batch (a flight that fails is a bug: every value was checked before the first)."""
    try:
        return fn(*args)
    except Exception as e:
        raise RuntimeError(f"{desc}: a batch failed ({key}): {type(e).__name__}: {e}") from e
