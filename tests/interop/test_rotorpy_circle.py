"""RotorPy's flat circle from rest on its Hummingbird (issue 18: "tuned mrac no worse than
SE3Control"; benchmarks/rotorpy_circle.py, docs/rotorpy.md "The flat circle from rest").

``ThreeDCircularTraj(center=[-1, 0, 0], radius=[1, 1, 0])`` starts at the origin at 1.26 m/s;
the vehicle starts there at rest, level, with hover rotor speeds. The first tick asks for a
60 deg tilt (the velocity step): the attitude law's moment demand is beyond the rotors. With
eq. 18 (each rotor clipped on its own) two rotors went to W_max and two to 0: about 5x the
weight in thrust for half a second, a 1.7 m climb, and the position adaptation at its bounds
(15 cm settled). The prioritising allocation (control/allocation.py: roll/pitch first, the
collective never raised) is what removes it. Skipped without RotorPy.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("rotorpy")

from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.environments import Environment
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
from rotorpy.vehicles.hummingbird_params import quad_params as HUMMINGBIRD
from rotorpy.vehicles.multirotor import Multirotor

from quadmrac.control import mrac
from quadmrac.control.law import OUT_MOMENTS_PRIORITISED
from quadmrac.control.stacks import Stack
from quadmrac.interop.rotorpy import QuadmracController

SETTLE = 3.0  # [s]: settled RMSE over t >= 3 s (the issue's window: SE3Control 5.6 cm)


def _fly(controller) -> dict:
    w_hover = np.sqrt(HUMMINGBIRD["mass"] * 9.81 / (4 * HUMMINGBIRD["k_eta"]))  # 469.2 rad/s
    traj = ThreeDCircularTraj(center=np.array([-1.0, 0.0, 0.0]),
                              radius=np.array([1.0, 1.0, 0.0]))
    x0 = {"x": traj.update(0.0)["x"], "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
          "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, w_hover)}
    assert np.array_equal(x0["x"], np.zeros(3))
    r = Environment(Multirotor(HUMMINGBIRD, initial_state=x0), controller, traj,
                    sim_rate=200).run(t_final=10.0)
    assert r["exit"].name == "TIMEOUT"
    p, pd = r["state"]["x"], r["flat"]["x"]
    err = np.linalg.norm(p - pd, axis=1)
    return {"settled": float(np.sqrt(np.mean(err[r["time"] >= SETTLE] ** 2))),
            "rmse": float(np.sqrt(np.mean(err ** 2))),
            "climb": float(np.max(p[:, 2] - pd[:, 2])), "max": float(err.max())}


def _pre_issue_18(prioritised: bool) -> Stack:
    """The tuned mrac laws as they were before issue 18 (no hedging, thrust budget or error
    limit; eq. 18), optionally with the prioritising allocation alone."""
    att = mrac.ATTITUDE_TUNED_PRE
    if prioritised:
        def build(*a, **k):
            return mrac.ATTITUDE_TUNED_PRE.build(*a, **k)._replace(output=OUT_MOMENTS_PRIORITISED)
        att = dataclasses.replace(att, build=build, output=OUT_MOMENTS_PRIORITISED)
    return Stack("mrac-pre" + ("-prio" if prioritised else ""), mrac.POSITION_TUNED_PRE, att,
                 "tuned mrac before issue 18", "tuned")


@pytest.mark.slow
def test_tuned_mrac_no_worse_than_se3control_on_the_flat_circle_from_rest():
    theirs = _fly(SE3Control(HUMMINGBIRD))
    ours = _fly(QuadmracController("mrac", "tuned", HUMMINGBIRD))
    print(f"SE3Control {theirs}, tuned mrac {ours}")
    assert 0.04 < theirs["settled"] < 0.07  # 5.57 cm measured (the issue's 5.6 cm)
    assert ours["climb"] < 0.02  # 0.04 cm measured (1.7 m before issue 18)
    assert ours["settled"] < 0.005  # 0.25 cm measured (15 cm before issue 18)
    # 18.4 cm measured, in the first second (SE3Control 27.7 cm): the prefilter enters the
    # moving circle from rest at <= 5.1 m/s^2 relative to it (39.8 cm at 2 m/s^2)
    assert ours["max"] < 0.23
    # no worse than SE3Control over the whole flight too: 3.60 against 8.76 cm RMSE
    assert ours["rmse"] < 0.05
    assert ours["settled"] < theirs["settled"] and ours["max"] < theirs["max"]
    assert ours["rmse"] < theirs["rmse"]


@pytest.mark.slow
def test_the_climb_was_eq18_clipping_and_the_prioritising_allocation_alone_removes_it():
    before = _fly(QuadmracController(_pre_issue_18(False), "tuned", HUMMINGBIRD))
    print(f"before issue 18: {before}")
    # 2.285 m, 17.3 cm measured (1.715 m, 15.4 cm, the issue's, before the rotor drag was in
    # the laws' Cd: docs/rotorpy.md)
    assert before["climb"] > 1.0 and before["settled"] > 0.10
    alone = _fly(QuadmracController(_pre_issue_18(True), "tuned", HUMMINGBIRD))
    print(f"+ prioritising allocation: {alone}")
    assert alone["climb"] < 0.06 and alone["settled"] < 0.008  # 2.7 cm, 0.37 cm measured
