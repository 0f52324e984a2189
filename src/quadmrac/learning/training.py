"""Offline training of every network (sections III-B-2 and III-D) and `quadmrac train`.

Position (FFNN-MRAC): the conventional MRAC stack flies ``N_EXCITATION_FLIGHTS`` excitation
paths (smooth random sums of sines around a hover point at 6 m, +-6 m horizontally and +-3 m
vertically, so that speeds reach the survey's 2 m/s and the helix's 1 m/s climb; never the
test scenarios). A first version stayed within +-1.5 m/s, and nearly every sample of the
test flights then lay outside the network's training range. The
adaptation-law inputs (control/nnmrac.py's 12 features) and outputs (the 9 adapted
parameters) are logged at 50 Hz and 5000 samples are taken evenly from them. A 12-10-9 FFNN is
trained on them with Levenberg-Marquardt and early stopping (70/15/15).

Attitude (RNN-STR): per axis q1, q2, q3, a NARX plant model and a controller network trained
through it (learning/rnnstr_training.py; the flight law is control/rnnstr.py).

Everything is deterministic for a seed: the excitation paths, the data split, the initial
weights.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import __version__
from ..control import nnmrac
from .lm import train_lm
from .networks import save_ffnn
from ..model.params import QuadrotorParams
from ..model.plant import hover_state
from ..world.scenario import Scenario
from ..world.trajectories import Excitation
from . import loader as W

N_POSITION_SAMPLES = 5000
N_EXCITATION_FLIGHTS = 5
EXCITATION_DURATION = 100.0  # s per flight
DEFAULT_SEED = 0


def generate_position_data(params: QuadrotorParams, seed: int, n_samples: int = N_POSITION_SAMPLES,
                           progress=None):
    """(X (n, 12), Y (n, 9), spec) from MRAC flights on seeded excitation paths."""
    from ..sim.simulate import simulate

    rng = np.random.default_rng(seed)
    xs, ys = [], []
    for i in range(N_EXCITATION_FLIGHTS):
        traj = Excitation(rng)
        sc = Scenario(name=f"excitation-{i}", trajectory=traj, duration=EXCITATION_DURATION,
                      params=params, initial_state=tuple(hover_state(traj.centre)))
        log = simulate(sc, "mrac")
        if log.diverged:
            raise RuntimeError(f"MRAC diverged on excitation flight {i}: {log.diverged_reason}")
        xs.append(nnmrac.features(log.pos_des, log.vel_des, log.state[:, :3], log.state[:, 3:6],
                                  log.pos_ref))
        ys.append(log.adaptive[:, :nnmrac.N_OUT])
        if progress:
            progress(1)
    X, Y = np.concatenate(xs), np.concatenate(ys)
    idx = np.linspace(0, len(X) - 1, n_samples).round().astype(int)
    spec = {"source": "conventional MRAC stack ('mrac') on excitation paths",
            "flights": N_EXCITATION_FLIGHTS, "flight_duration_s": EXCITATION_DURATION,
            "log_rate_hz": 50, "samples": n_samples, "inputs": nnmrac.INPUT_NAMES,
            "outputs": nnmrac.OUTPUT_NAMES}
    return X[idx], Y[idx], spec


def train_position(params: QuadrotorParams, seed: int, progress=None):
    X, Y, spec = generate_position_data(params, seed, progress=progress)
    net, rec = train_lm(X, Y, n_hidden=nnmrac.N_HIDDEN, seed=seed, max_epochs=300,
                        performance="normalized")
    meta = {"network": "position_ffnn", "data": spec, "seed": seed,
            "sample_counts": {"train": int(rec.train_ind.size), "val": int(rec.val_ind.size),
                              "test": int(rec.test_ind.size)},
            "mse": {"train": rec.best_train_mse, "val": rec.best_val_mse,
                    "test": rec.best_test_mse},
            "best_epoch": int(rec.best_epoch), "stop_reason": rec.stop_reason,
            "online_learning_rate": nnmrac.ONLINE_LEARNING_RATE,
            "online_threshold": nnmrac.ONLINE_THRESHOLD, "package_version": __version__}
    return net, rec, meta, (X, Y)


def _json_safe(obj):
    """Metadata for the .json files: arrays to lists, NaN to None."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def train_all(out_dir, seed: int = DEFAULT_SEED, params: QuadrotorParams | None = None,
              progress=None, figures: bool = True) -> dict:
    """Train every network, write them to ``out_dir`` (atomically, file by file), return a summary."""
    from ..control.rnnstr import H, U_LIM
    from . import rnnstr_training

    params = params or QuadrotorParams()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    t0 = time.perf_counter()
    net, rec, meta, data = train_position(params, seed, progress=progress)
    meta["train_seconds"] = time.perf_counter() - t0
    save_ffnn(out / W.POSITION, net, _json_safe(meta))
    summary[W.POSITION] = meta
    reports = {}
    for i, ax in enumerate(W.AXES):
        t1 = time.perf_counter()
        plant, ctrl, report = rnnstr_training.train_axis(i, params, seed, progress=None)
        common = {"axis": ax, "seed": seed, "package_version": __version__,
                  "sample_time": H, "u_limit": U_LIM,
                  "train_seconds": time.perf_counter() - t1}
        rep = _json_safe(rnnstr_training.report_summary(report))
        save_ffnn(out / W.plant_name(ax), plant, {**common, "network": W.plant_name(ax), **rep})
        save_ffnn(out / W.ctrl_name(ax), ctrl, {**common, "network": W.ctrl_name(ax), **rep})
        summary[W.ctrl_name(ax)] = {**common, **rep}
        reports[ax] = report
        if progress:
            progress(1)
    if figures:
        from ..analysis.plots_training import save_training_figures

        save_training_figures(out / "figures", rec, net, data, reports)
    return summary
