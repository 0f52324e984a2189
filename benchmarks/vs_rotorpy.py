"""quadmrac side by side with RotorPy on one 10 s circle (issue 6, item 5).

The flight: a horizontal circle of radius 1 m at 0.2 Hz (1.26 m/s) centred at (0, 0, 1) m,
constant heading, for 10 s, starting at rest on the circle at (1, 0, 1).

- RotorPy (``pip install -e '.[bench]'``): its default vehicle (``crazyflie_params``) and
  SE3 controller, ``ThreeDCircularTraj(center=[0, 0, 1], radius=[1, 1, 0], freq=0.2)``, in
  its ``Environment`` with the defaults (no wind, its default IMU and motion-capture models,
  ``Multirotor`` integrated by ``scipy.integrate.solve_ivp`` RK45 each step), timed around
  ``Environment.run(t_final=10, terminate=False)``, at ``sim_rate`` 1000 Hz (quadmrac's
  dt = 1 ms: the like-for-like figure) and 100 Hz (RotorPy's examples).
- quadmrac: the same circle as a small ``Trajectory`` subclass below, in a ``Scenario`` with
  the default (paper) vehicle, dt = 1 ms and the scenario rates, flown with ``lqr`` and
  ``nnmrac-online`` through ``simulate()``: end to end (the whole call) and the compiled loop
  alone (``FlightLog.wall_s``).

Both are measured in the same process, one after the other, ``--runs`` times each after a
warm-up (median); the printed ratios are quadmrac steps/s over RotorPy steps/s. The vehicles
differ (a 30 g Crazyflie with RotorPy's aerodynamics against the paper's 0.468 kg quadrotor):
this compares simulator speed, not controllers; the position RMSE of each flight is printed
only to show that each one did fly the circle.

Run: python benchmarks/vs_rotorpy.py [--runs 3] [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import time

import numpy as np

import _bench
from quadmrac.world.scenario import Scenario
from quadmrac.sim.simulate import simulate
from quadmrac.world.trajectories import Trajectory, TrajectorySample

RADIUS, FREQ_HZ, CENTER, DURATION = 1.0, 0.2, (0.0, 0.0, 1.0), 10.0
STACKS = ("lqr", "nnmrac-online")


class Circle(Trajectory):
    """x = cx + r cos(w t), y = cy + r sin(w t), z = cz, yaw 0 (RotorPy's ThreeDCircularTraj)."""

    name = "circle"
    duration = None

    def __init__(self, radius=RADIUS, freq_hz=FREQ_HZ, center=CENTER) -> None:
        self.radius, self.freq_hz, self.center = float(radius), float(freq_hz), tuple(center)

    def sample(self, t) -> TrajectorySample:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w, r = 2.0 * np.pi * self.freq_hz, self.radius
        c, s = np.cos(w * t), np.sin(w * t)
        z = np.zeros_like(t)
        pos = np.stack([self.center[0] + r * c, self.center[1] + r * s, self.center[2] + z], 1)
        vel = np.stack([-r * w * s, r * w * c, z], 1)
        acc = np.stack([-r * w * w * c, -r * w * w * s, z], 1)
        jerk = np.stack([r * w ** 3 * s, -r * w ** 3 * c, z], 1)
        return TrajectorySample(pos, vel, acc, z.copy(), z.copy(), jerk, z.copy())

    def describe(self) -> dict:
        return {"name": self.name, "radius": self.radius, "freq_hz": self.freq_hz,
                "center": list(self.center)}


def circle_scenario() -> Scenario:
    return Scenario(name="circle-10s", trajectory=Circle(), duration=DURATION,
                    description="10 s circle, radius 1 m, 0.2 Hz (benchmarks/vs_rotorpy.py)")


def run_quadmrac(stack: str, weights, runs: int) -> dict:
    sc = circle_scenario()
    simulate(sc, stack, weights=weights)  # warm-up
    e2e, loop = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        log = simulate(sc, stack, weights=weights)
        e2e.append(time.perf_counter() - t0)
        loop.append(log.wall_s)
    steps = round(DURATION / sc.dt)
    rmse = float(np.sqrt(np.mean(np.sum((log.state[:, :3] - log.pos_des) ** 2, axis=1))))
    return {"sim": f"quadmrac {stack}", "steps": steps, "dt": sc.dt,
            "end_to_end_s": _bench.stats(e2e), "loop_s": _bench.stats(loop),
            "steps_per_s": steps / statistics.median(e2e),
            "loop_steps_per_s": steps / statistics.median(loop), "rmse_m": rmse,
            "diverged": bool(log.diverged)}


def run_rotorpy(sim_rate: int, runs: int) -> dict:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    def one(t_final=DURATION):
        x0 = {"x": np.array([CENTER[0] + RADIUS, CENTER[1], CENTER[2]]), "v": np.zeros(3),
              "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
              "rotor_speeds": np.full(4, 1788.53)}
        env = Environment(vehicle=Multirotor(quad_params, initial_state=x0),
                          controller=SE3Control(quad_params),
                          trajectory=ThreeDCircularTraj(center=np.array(CENTER),
                                                        radius=np.array([RADIUS, RADIUS, 0.0]),
                                                        freq=np.full(3, FREQ_HZ)),
                          sim_rate=sim_rate)
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            res = env.run(t_final=t_final, use_mocap=False, terminate=False, plot=False,
                          animate_bool=False, verbose=False)
        return time.perf_counter() - t0, res

    one(1.0)  # warm-up (imports, first calls), 1 s
    walls = []
    for _ in range(runs):
        wall, res = one()
        walls.append(wall)
    steps = len(res["time"]) - 1
    err = res["state"]["x"] - res["flat"]["x"]
    return {"sim": f"RotorPy SE3 {sim_rate} Hz", "steps": steps, "dt": 1.0 / sim_rate,
            "end_to_end_s": _bench.stats(walls), "steps_per_s": steps / statistics.median(walls),
            "rmse_m": float(np.sqrt(np.mean(np.sum(err ** 2, axis=1)))),
            "exit": str(res["exit"].value)}


def _text(r: dict) -> None:
    print(f"10 s circle (r = {RADIUS} m, {FREQ_HZ} Hz), quadmrac vs RotorPy {r['rotorpy']}, "
          f"median of {r['runs']} runs each, same process")
    print(f"  {_bench.machine_line(r['machine'])}")
    print(f"  {'simulator':<26}{'steps':>7}{'wall s':>9}{'steps/s':>12}{'loop steps/s':>14}"
          f"{'RMSE m':>8}")
    for s in r["results"]:
        loop = f"{s['loop_steps_per_s']:>14,.0f}" if "loop_steps_per_s" in s else f"{'':>14}"
        print(f"  {s['sim']:<26}{s['steps']:>7}{s['end_to_end_s']['median']:>9.3f}"
              f"{s['steps_per_s']:>12,.0f}{loop}{s['rmse_m']:>8.3f}")
    for line in r["ratios"]:
        print(f"  {line}")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rates", type=int, nargs="*", default=[1000, 100],
                    help="RotorPy sim_rate values [Hz]")
    ap.add_argument("--weights", default=None, help="weights folder (default: shipped)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        import rotorpy  # noqa: F401
        from importlib.metadata import version

        rp_version = version("rotorpy")
    except ImportError as e:  # optional: say so and skip (run_all.py goes on)
        result = {"machine": _bench.machine(), "runs": args.runs,
                  "skipped": f"RotorPy is not installed ({e}): pip install -e '.[bench]'"}
        _bench.emit(result, args.json, lambda r: print(f"vs_rotorpy: skipped: {r['skipped']}"))
        return result
    weights = _bench.load_weights_or_none(args.weights)
    ours = [run_quadmrac(s, weights, args.runs) for s in _bench.stacks_for(weights, STACKS)]
    theirs = [run_rotorpy(rate, args.runs) for rate in args.rates]
    ratios = []
    for rp in theirs:
        for q in ours:
            ratios.append(f"{q['sim']} / {rp['sim']}: {q['steps_per_s'] / rp['steps_per_s']:,.0f}x "
                          f"end to end, {q['loop_steps_per_s'] / rp['steps_per_s']:,.0f}x "
                          f"compiled loop")
    result = {"machine": _bench.machine(), "rotorpy": rp_version, "runs": args.runs,
              "results": ours + theirs, "ratios": ratios}
    _bench.emit(result, args.json, _text)
    return result


if __name__ == "__main__":
    main()
