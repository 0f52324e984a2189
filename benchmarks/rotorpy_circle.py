"""RotorPy's flat circle from rest on its Hummingbird: quadmrac's stacks against SE3Control
(issue 18, "RotorPy's flat circle from rest on the Hummingbird: tuned mrac no worse than
SE3Control").

The flight: RotorPy 3's ``Environment`` with ``Multirotor(hummingbird_params.quad_params)``
(aero on, its 5 ms motor lag), ``ThreeDCircularTraj(center=[-1, 0, 0], radius=[1, 1, 0])``
(radius 1 m, 0.2 Hz, 1.26 m/s, z = 0, first point the origin), starting at rest at the origin
with hover rotor speeds (sqrt(m g / (4 k_eta)) = 469.2 rad/s), ``sim_rate`` 200 Hz,
``--duration`` s (10). Controllers: RotorPy's own ``SE3Control`` (``rotorpy``) and quadmrac
stacks (tuned profile) through ``quadmrac.interop.rotorpy.QuadmracController``.

Printed per controller: exit, position RMSE over the whole flight and settled (t >=
``--settle`` s, 3), the maximum error, the maximum climb (max z - z_ref) and the share of
steps with a commanded rotor speed at 0 or at rotor_speed_max (saturation). Few flights, a few
seconds each (a cold Numba compile adds ~45 s per stack).

Run: PYTHONPATH=src python benchmarks/rotorpy_circle.py [--stacks rotorpy mrac lqr se3]
     [--duration 10] [--settle 3] [--sim-rate 200] [--ablation] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import _bench

SIM_RATE = 200
CENTER, RADIUS = [-1.0, 0.0, 0.0], [1.0, 1.0, 0.0]


# ----- ablation: the tuned mrac with issue 18's saturation handling piece by piece ---------------

PIECES = ("allocation", "thrust_budget", "prefilter", "hedging")


def mrac_variant(pieces):
    """The tuned mrac stack with only ``pieces`` of issue 18's saturation handling (PIECES:
    the prioritising allocation, the conversion's thrust budget, the rate- and
    acceleration-limited prefilter of the position reference (control/prefilter.py: with its
    entry from the vehicle's state and the attitude-lag lead, which it carries), the hedging
    of both reference models); none: ``mrac.POSITION_TUNED_PRE`` / ``ATTITUDE_TUNED_PRE``,
    the tuned laws as they were before (the issue's figures with Cd = 0; the laws now take
    the Hummingbird's rotor drag, interop.rotorpy.rotor_drag)."""
    import dataclasses

    from quadmrac.control import levels, mrac
    from quadmrac.control.law import OUT_MOMENTS, OUT_MOMENTS_PRIORITISED
    from quadmrac.control.stacks import Stack

    pieces = set(pieces)

    def position(*a, **k):
        law = mrac.POSITION_TUNED.build(*a, **k)
        cfg = law.cfg.copy()
        for name, at in (("thrust_budget", levels.C_FMAX), ("prefilter", levels.C_PF),
                         ("hedging", levels.C_HEDGE)):
            if name not in pieces:
                cfg[at] = 0.0
        return law._replace(cfg=cfg)

    def attitude(*a, **k):
        law = mrac.ATTITUDE_TUNED.build(*a, **k)
        cfg = law.cfg.copy()
        if "hedging" not in pieces:
            cfg[levels.C_ATT_HEDGE] = 0.0
        out = OUT_MOMENTS_PRIORITISED if "allocation" in pieces else OUT_MOMENTS
        return law._replace(cfg=cfg, output=out)

    out = OUT_MOMENTS_PRIORITISED if "allocation" in pieces else OUT_MOMENTS
    name = "mrac[" + ",".join(sorted(pieces)) + "]"
    return Stack(name, dataclasses.replace(mrac.POSITION_TUNED, build=position),
                 dataclasses.replace(mrac.ATTITUDE_TUNED, build=attitude, output=out),
                 "tuned mrac, issue 18 pieces: " + (", ".join(sorted(pieces)) or "none"), "tuned")


def fly(controller, duration: float, settle: float, sim_rate: int = SIM_RATE) -> dict:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    from quadmrac.interop.rotorpy import QuadmracController

    w_hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    traj = ThreeDCircularTraj(center=np.array(CENTER), radius=np.array(RADIUS))
    x0 = {"x": traj.update(0.0)["x"], "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
          "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, w_hover)}
    ctrl = (SE3Control(quad_params) if controller == "rotorpy"
            else QuadmracController(controller, "tuned", quad_params))
    env = Environment(Multirotor(quad_params, initial_state=x0), ctrl, traj, sim_rate=sim_rate)
    t0 = time.perf_counter()
    r = env.run(t_final=duration)
    wall = time.perf_counter() - t0
    t = r["time"]
    p, pd = r["state"]["x"], r["flat"]["x"]
    err = np.linalg.norm(p - pd, axis=1)
    s = t >= settle
    w = r["control"]["cmd_motor_speeds"]
    at_limit = np.any((w <= quad_params["rotor_speed_min"] + 1e-9)
                      | (w >= quad_params["rotor_speed_max"] - 1e-9), axis=1)
    name = controller if isinstance(controller, str) else controller.name
    return {"controller": name, "exit": r["exit"].name, "t_end": float(t[-1]),
            "rmse_cm": 100 * float(np.sqrt(np.mean(err ** 2))),
            "settled_rmse_cm": 100 * float(np.sqrt(np.mean(err[s] ** 2))) if s.any() else None,
            "max_err_cm": 100 * float(err.max()),
            "max_climb_cm": 100 * float(np.max(p[:, 2] - pd[:, 2])),
            "saturated_pct": 100 * float(np.mean(at_limit)),
            "saturated_settled_pct": 100 * float(np.mean(at_limit[s])) if s.any() else None,
            "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stacks", nargs="+", default=["rotorpy", "mrac", "lqr", "se3"],
                    help="'rotorpy' (RotorPy's SE3Control) and quadmrac stack names (tuned)")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--settle", type=float, default=3.0)
    ap.add_argument("--sim-rate", type=int, default=SIM_RATE,
                    help="RotorPy's sim_rate [Hz] (l1 and indi tick at 1 kHz: 1000)")
    ap.add_argument("--ablation", action="store_true",
                    help="also the tuned mrac without issue 18's saturation handling, and with "
                         "each piece of it alone and each left out")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    print(_bench.machine_line(_bench.machine()))
    flights = list(a.stacks)
    if a.ablation:
        flights += [mrac_variant(())] + [mrac_variant((p,)) for p in PIECES] \
            + [mrac_variant(set(PIECES) - {p}) for p in PIECES]
    rows = [fly(c, a.duration, a.settle, a.sim_rate) for c in flights]
    if a.json:
        print(json.dumps(rows, indent=1))
        return
    print(f"RotorPy circle center={CENTER} radius={RADIUS}, Hummingbird, from rest, "
          f"sim_rate {a.sim_rate} Hz, {a.duration:g} s; settled: t >= {a.settle:g} s")
    print("| controller | exit | RMSE [cm] | settled RMSE [cm] | max error [cm] | max climb [cm] "
          "| rotor at a limit (all / settled) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        name = "RotorPy SE3Control" if r["controller"] == "rotorpy" else f"`{r['controller']}`"
        print(f"| {name} | {r['exit']} | {r['rmse_cm']:.2f} | {r['settled_rmse_cm']:.2f} | "
              f"{r['max_err_cm']:.1f} | {r['max_climb_cm']:.1f} | {r['saturated_pct']:.1f} % / "
              f"{r['saturated_settled_pct']:.1f} % |")


if __name__ == "__main__":
    main()
