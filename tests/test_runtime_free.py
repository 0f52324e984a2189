"""The kernels compiled without Numba's runtime (``_nrt=False``: the plant step,
``model.plant.kernel``, the world's and the allocation's steps, the cascade step of sim/step.py
and its command, and all of sensing/, ``sensing.sensors.compiled``) skip reference
counting, which is safe only while none of them hands an array back to a caller compiled with
the runtime (it would release a reference it was never given: a double free) and the flights'
arrays are freed exactly once (the runtime's own counts balance)."""

from __future__ import annotations

import ast
import gc
import importlib
import inspect
import pkgutil

import quadmrac
from quadmrac import load_scenario, simulate, simulate_batch


def _runtime_free_functions():
    for info in pkgutil.walk_packages(quadmrac.__path__, "quadmrac."):
        if info.name.startswith(("quadmrac.gym", "quadmrac.interop", "quadmrac.campaign")):
            continue  # optional extras; they compile nothing of the kind
        mod = importlib.import_module(info.name)
        tree = ast.parse(inspect.getsource(mod))
        for fn in tree.body:
            obj = getattr(mod, getattr(fn, "name", ""), None)
            if getattr(obj, "targetoptions", {}).get("_nrt") is False or (
                    (info.name, getattr(fn, "name", "")) in BOUND):
                yield mod, fn


# plain functions compiled without the runtime under other names (none since the command is
# one function for every stack, sim/calls.py)
BOUND: set = set()


def test_no_runtime_free_function_returns_an_array():
    seen = set()
    for mod, fn in _runtime_free_functions():
        seen.add(mod.__name__)
        arrays = {a.arg for a in fn.args.args}  # every argument may be an array
        for node in ast.walk(fn):
            if isinstance(node, (ast.Assign, ast.AnnAssign)) and isinstance(
                    getattr(node, "value", None), (ast.Subscript, ast.Attribute)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:  # views and fields: cfg, st = s.cfg, s.state; R = w[0:9]
                    arrays |= {e.id for e in ast.walk(t) if isinstance(e, ast.Name)}
            if isinstance(node, ast.Call) and getattr(node.func, "attr", "") in (
                    "empty", "zeros", "ones", "copy", "full"):
                raise AssertionError(f"{mod.__name__}.{fn.name} allocates an array")
        for node in ast.walk(fn):
            if isinstance(node, ast.Return) and node.value is not None:
                names = {e.id for e in ast.walk(node.value) if isinstance(e, ast.Name)
                         and isinstance(e.ctx, ast.Load)}
                bare = isinstance(node.value, ast.Name) or (
                    isinstance(node.value, ast.Tuple)
                    and any(isinstance(e, ast.Name) for e in node.value.elts))
                assert not (bare and names & arrays), (mod.__name__, fn.name)
    assert {"quadmrac.model.plant", "quadmrac.sensing.ekf", "quadmrac.sensing.sense",
            "quadmrac.sim.step", "quadmrac.world.world", "quadmrac.control.allocation"} <= seen


def test_ideal_flights_and_batches_free_their_arrays_exactly_once():
    from numba.core.runtime import _nrt_python, rtsys

    _nrt_python.memsys_enable_stats()  # (what NUMBA_NRT_STATS=1 switches on at start)
    sc = load_scenario("main-unmatched-fast")
    for stack, profile in (("lqr", "paper"), ("mrac", "tuned")):
        simulate(sc, stack, duration=0.2, profile=profile)  # compiled or loaded: not counted
        simulate_batch([sc, sc], stack, duration=0.2, profile=profile)
        gc.collect()
        a = rtsys.get_allocation_stats()
        for _ in range(2):
            simulate(sc, stack, duration=1.0, profile=profile)
            simulate_batch([sc, sc], stack, duration=1.0, profile=profile)
        gc.collect()
        b = rtsys.get_allocation_stats()
        assert b.mi_alloc - a.mi_alloc > 0
        assert b.mi_alloc - a.mi_alloc == b.mi_free - a.mi_free, stack
        assert b.alloc - a.alloc == b.free - a.free, stack
