"""The estimator's error in flight beside the sensors' sigmas (issue 18: "position / attitude
estimation RMSE in mocap and rtk beside the sensor sigmas").

Per preset (mocap, rtk, vio, each with its default estimator, the EKF) and trajectory
(``helical``, ``main``), ``--seeds`` flights of ``--seconds`` with the tuned ``--stack``; after
the scenario's settling time (5 s) the RMS over time of x_hat - x (``FlightLog.state_est``
against ``FlightLog.state``): position and velocity as 3-D norms, attitude as the angle of
q_hat^-1 q. Prints a Markdown table: the median over the seeds (the range in brackets) beside
the preset's position (3-D), velocity and heading sigmas and the position's Kalman bound
(``quadmrac.sensing.kalman_bound``: a consistent linear filter on the same sensors at hover,
over the same window; the drift, which no filter sees, left out). Not a speed benchmark; it lives here
because it is run by hand, as they are (docs/sensors.md, "Estimation error").

Run: python benchmarks/estimation_error.py [--seeds 5] [--seconds 30] [--stack lqr]
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from quadmrac import load_scenario, simulate
from quadmrac.sensing.config import PRESETS, parse
from quadmrac.sensing.kalman_bound import position_bound_m


def angle_deg(q, qh):
    """The angle of q_hat^-1 q per row [deg]."""
    d = np.abs(np.sum(q * qh, axis=1)).clip(0.0, 1.0)
    return np.degrees(2.0 * np.arccos(d))


def errors(log, settle_s: float):
    m = log.t >= settle_s
    x, xh = log.state[m], log.state_est[m]
    pos = np.sqrt(np.mean(np.sum((x[:, 0:3] - xh[:, 0:3]) ** 2, axis=1)))
    vel = np.sqrt(np.mean(np.sum((x[:, 3:6] - xh[:, 3:6]) ** 2, axis=1)))
    att = np.sqrt(np.mean(angle_deg(x[:, 6:10], xh[:, 6:10]) ** 2))
    return pos, vel, att


def _cell(v, scale, fmt):
    return (f"{statistics.median(v) * scale:{fmt}} ({min(v) * scale:{fmt}}-"
            f"{max(v) * scale:{fmt}})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--stack", default="lqr")
    args = ap.parse_args()
    print("| preset | trajectory | position RMSE [mm] | Kalman bound [mm] | position sigma (3-D) "
          "[mm] | velocity RMSE [mm/s] | velocity sigma [mm/s] | attitude RMSE [deg] | heading "
          "sigma [deg] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for traj in ("helical", "main"):
        sc = load_scenario(traj)
        for preset in ("mocap", "rtk", "vio"):
            rows = [errors(simulate(sc.with_(sensing=parse({"preset": preset}, None), seed=s),
                                    args.stack, duration=args.seconds, profile="tuned"),
                           sc.settle_s)
                    for s in range(args.seeds)]
            p, v, a = (list(c) for c in zip(*rows))
            _, pos, hdg = PRESETS[preset]
            vs = f"{pos.velocity_sigma_m_s * 1000:g}" if pos.velocity_sigma_m_s else "none"
            bound = position_bound_m(parse({"preset": preset}, None), sc.settle_s, args.seconds)
            print(f"| {preset} | {traj} | {_cell(p, 1000, '.2f')} | {bound * 1000:.2f} | "
                  f"{np.linalg.norm(pos.sigma_m) * 1000:.2f} | {_cell(v, 1000, '.1f')} | {vs} | "
                  f"{_cell(a, 1, '.3f')} | {np.degrees(hdg.sigma_rad):.2f} |", flush=True)


if __name__ == "__main__":
    main()
