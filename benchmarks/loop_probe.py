"""Where the flight loop's time goes: the shipped compiled loop against edited copies of it.

The probe for the issue-9 speed comparison (``ab_speed.py``). It takes the source of
``quadmrac.sim.loop._fly_py``, applies small textual edits, compiles each variant (and a
``_fly_batch`` around it, as ``quadmrac.sim.loop.kernels`` does; the laws are called by
address, as in the shipped loop) and flies the same
flights through ``simulate`` / ``simulate_batch`` with each, round robin, in one process:

- ``shipped``: ``loop.kernels()`` as they are;
- ``recompiled``: the same source compiled here (the reference for the edited variants:
  compiled the same way, outside the Numba cache);
- ``no world step``: ``world_step`` replaced by a function that does nothing (p stays the
  nominal parameters, force and torque zero: exact for a scenario without uncertainty
  schedule and disturbance, such as ``main``);
- ``p, force, torque loop-local``: the plant's parameters, force and torque in arrays made
  inside the loop instead of views of the world's argument array ``World.now`` (the loop
  before the batch-kernel fix: the batch kernel then loses its noalias advantage).

Every variant gives the same flight (checked: final state equal to the shipped loop's).
Figures: ns per plant step of the compiled call (``FlightLog.wall_s``), min and median over
``--runs`` rounds; one flight of ``--duration`` s and a batch of ``--vehicles`` of the same.
Set ``NUMBA_NUM_THREADS=1`` to compare the batch kernel per thread without the second core.

Run: python benchmarks/loop_probe.py [--stack mrac] [--duration 20] [--vehicles 5] [--runs 12]
"""

from __future__ import annotations

import argparse
import inspect
import statistics
import textwrap

import _bench
import numpy as np
from numba import njit

from quadmrac.control.stacks import get_stack
from quadmrac.sim import loop
from quadmrac.sim import simulate as sim
from quadmrac.world.scenario import load_scenario

_LOCAL = ("    p = world.now[:n_p]\n    force = world.now[n_p:n_p + 3]\n"
          "    torque = world.now[n_p + 3:n_p + 6]\n",
          "    p = world.p0.copy()\n    force = np.zeros(3)\n    torque = np.zeros(3)\n")


@njit(cache=False)
def _world_noop(world, t, x, p, force, torque):
    pass


def _variant(name: str, edits=(), **globals_):
    """(fly, fly_batch) compiled from the loop's source with ``edits`` (old, new) applied."""
    src = textwrap.dedent(inspect.getsource(loop._fly_py))
    for old, new in edits:
        if old not in src:
            raise RuntimeError(f"loop_probe: the loop's source changed ({old.strip()!r} not "
                               "found); update the edits")
        src = src.replace(old, new, 1)
    g = dict(loop._fly_py.__globals__)
    g.update(globals_)
    exec(compile(src, f"<loop_probe {name}>", "exec"), g)  # noqa: S102 - our own source
    fly = njit(cache=False)(g["_fly_py"])
    batch = njit(cache=False, parallel=True)(loop._rebind(loop._fly_batch_py, "_fly_batch_probe",
                                                          _fly=fly))
    return fly, batch


def variants(stack) -> dict:
    return {
        "shipped": loop.kernels(),
        "recompiled": _variant("recompiled"),
        "no world step": _variant("no world step", world_step=_world_noop),
        "p, force, torque loop-local": _variant("local", [_LOCAL]),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stack", default="mrac")
    ap.add_argument("--scenario", default="main")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--vehicles", type=int, default=5)
    ap.add_argument("--runs", type=int, default=12)
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    steps = round(args.duration / sc.dt)
    stack = get_stack(args.stack)
    vs = variants(stack)
    key = None  # the one loop of every stack (loop.kernels)
    shipped = loop._KERNELS[key]

    def fly(name):
        loop._KERNELS[key] = vs[name]  # simulate / simulate_batch look them up here
        try:
            one = sim.simulate(sc, args.stack, duration=args.duration)
            many = sim.simulate_batch([sc] * args.vehicles, args.stack, duration=args.duration)
        finally:
            loop._KERNELS[key] = shipped
        return one, many

    ref_state = fly("shipped")[0].state[-1]
    for name in vs:  # compile, and check that every variant flies the same flight
        one, many = fly(name)
        if not (np.array_equal(one.state[-1], ref_state)
                and np.array_equal(many[0].state[-1], ref_state)):
            raise RuntimeError(f"loop_probe: variant '{name}' flies another flight")
    t1 = {n: [] for n in vs}
    tb = {n: [] for n in vs}
    for _ in range(args.runs):
        for name in vs:
            one, many = fly(name)
            t1[name].append(one.wall_s / steps * 1e9)
            tb[name].append(many[0].wall_s / steps * 1e9)
    m = _bench.machine()
    print(f"loop probe: {args.stack} on {sc.name}, {args.duration:g} s ({steps} steps), batch of "
          f"{args.vehicles}, {args.runs} rounds; ns per (vehicle-)step of the compiled call")
    print(f"  {_bench.machine_line(m)}")
    print(f"  {'variant':<34}{'one flight min':>15}{'median':>9}{'batch min':>12}{'median':>9}")
    for name in vs:
        print(f"  {name:<34}{min(t1[name]):>15.1f}{statistics.median(t1[name]):>9.1f}"
              f"{min(tb[name]):>12.1f}{statistics.median(tb[name]):>9.1f}")
    return {"machine": m, "one_ns": t1, "batch_ns": tb}


if __name__ == "__main__":
    main()
