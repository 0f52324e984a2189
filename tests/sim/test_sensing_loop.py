"""Flights without sensors flown as a campaign or bench whose flights of a stack include sensed
ones flies them (``sensing_loop``: before 2026-12-20 a loop compiled with the sensors of
sensing/; now the one loop of every flight, the estimator's row of the call table empty) give
``simulate``'s logs bit for bit: the estimator is off (``Sensing.icfg[I_ON] == 0``), the same
arithmetic runs on the same numbers. And the campaign's choice: a stack's compile task
compiles the estimator if any of its flights has sensors.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadmrac import simulate, simulate_batch
from quadmrac.campaign.engine import fly_flights, sensing_loops
from quadmrac.campaign.suite import load_suite
from quadmrac.sim.simulate import simulate_each

QUICK = load_suite("quick").scenarios  # {(condition, trajectory): (scenario, table)}


def _scenarios():
    """The quick suite's conditions without sensors: calm, Dryden turbulence (seeded), rotor 1
    at 70 % from t = 5 s, a 0.5 m step."""
    return [QUICK[("ideal", "helical")][0],
            QUICK[("wind-moderate", "helical")][0].with_(seed=11),
            QUICK[("rotor-loss-30", "helical")][0], QUICK[("step-0.5", "step")][0]]


def _same(a, b) -> None:
    for f in dataclasses.fields(a):
        if f.name == "wall_s":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("stack, profile", [("lqr", "tuned"), ("mrac", "paper")])
def test_unsensed_flights_through_the_sensing_loop_are_bit_identical(stack, profile):
    scs = _scenarios()
    assert all(sc.sensing is None for sc in scs)
    own = [simulate(sc, stack, duration=6.0, profile=profile) for sc in scs]
    assert not any(log.diverged for log in own)
    assert np.ptp(own[1].force_dist[:, 0]) > 0.1  # the turbulence acts
    assert not np.array_equal(own[2].state, own[0].state)  # and the fault
    sensed = simulate_each(scs, stack, duration=6.0, profile=profile, sensing_loop=True)
    for a, b in zip(own, sensed):
        _same(a, b)


def test_batch_through_the_sensing_loop_and_the_campaign_choice():
    scs = _scenarios()[:2]
    own = simulate_each(scs, "lqr", duration=6.0, profile="tuned")
    for a, b in zip(own, simulate_batch(scs, "lqr", duration=6.0, profile="tuned",
                                        sensing_loop=True)):
        _same(a, b)
    # a worker of a local cluster (one thread): the single-flight loop, the same logs
    for a, b in zip(own, fly_flights(scs, "lqr", "tuned", 1, True, duration=6.0)):
        _same(a, b)
    plain, sensed = QUICK[("ideal", "helical")][0], QUICK[("vio", "helical")][0]
    assert sensed.sensing is not None
    tasks = [("k1", None, (), ("lqr", "tuned", plain)), ("k2", None, (), ("lqr", "tuned", sensed)),
             ("k3", None, (), ("mrac", "tuned", plain)), ("k4", None, (), ("lqr", "paper", plain))]
    assert sensing_loops(tasks) == {("lqr", "tuned"): True, ("mrac", "tuned"): False,
                                    ("lqr", "paper"): False}

