"""The floor a position source's drift sets on the tracking error (docs/sensors.md, "The drift
floor").

A source with drift reports p(t) + d(t) + n with d a random walk (``[sensors.position]
drift_m_sqrt_s`` = K). Nothing else in the sensor set is an absolute position reference (the
IMU measures accelerations and rates), so d cannot be told apart from p: an estimator fusing
the source follows p + d, a law tracking the estimate puts the vehicle at p_des - d, and the
tracking error against the truth carries d whatever the estimator or the law.

The sensors (:func:`quadmrac.sensing.sensors.sensors_step`) advance d at every position
sample, before the sample is taken: d_i = sum_{j <= i} K sqrt(Tp) N_j at the sample i (time
i Tp), so E|d_i|^2 = 3 K^2 Tp (i + 1) over the three axes. A log sample at time t sees the
drift of the last position sample at or before t; over a settled window [t0, t1] the expected
mean square is the mean of 3 K^2 Tp (floor(t / Tp) + 1) over the window's log samples, about
3 K^2 ((t0 + t1) / 2 + Tp / 2): :func:`expected_floor_m` is its square root.

That is the floor of the expected mean square. One flight's settled RMS of the drift
(:func:`drift_rms_m`, the seed's own draws replayed through the compiled sensors) scatters
widely around it (a random walk's time average: over 300 seeds of the vio preset its median is
0.90-0.91 of the expected floor, its 10-90 % range about 0.5-1.5 of it), so a median over ten paired seeds is compared with those seeds' own drift.
"""

from __future__ import annotations

import math

import numpy as np

from .config import SensingConfig
from .sense import build
from .sensors import I_N_POS, S_DRIFT, deliver_all, sensors_step


def _window(t0: float, t1: float, log_rate_hz: float) -> np.ndarray:
    """The log sample times in [t0, t1] (the log's samples are at k / log_rate_hz)."""
    n = round(t1 * log_rate_hz)
    t = np.arange(n + 1) / log_rate_hz
    return t[t >= t0 - 1e-9]


def expected_floor_m(drift_m_sqrt_s: float, rate_hz: float, t0: float, t1: float,
                     log_rate_hz: float = 50.0) -> float:
    """sqrt(E[mean over the window's log samples of |d(t)|^2]) [m] (module docstring) for a
    drift density K [m/sqrt(s)] advanced at ``rate_hz`` position samples from t = 0."""
    tp = 1.0 / rate_hz
    t = _window(t0, t1, log_rate_hz)
    i = np.floor(t / tp + 1e-9)
    return math.sqrt(float(np.mean(3.0 * drift_m_sqrt_s ** 2 * tp * (i + 1.0))))


def drift_path(cfg: SensingConfig, dt: float, seed: int, duration: float):
    """The drift d (N, 3) [m] at the position samples of one flight of ``cfg`` with ``seed``
    (the compiled sensors themselves: their drift stream depends on nothing else), and the
    sample times (N,) [s]."""
    x = np.zeros(13)
    x[6] = 1.0
    s = build(cfg, dt, seed, x)
    n = int(s.icfg[I_N_POS])
    if n == 0:
        raise ValueError("field 'sensors.position.rate_hz': the drift needs a position source")
    ks = np.arange(0, int(round(duration / dt)) + 1, n)
    d = np.empty((ks.size, 3))
    for i, k in enumerate(ks):
        sensors_step(s, int(k), x)
        deliver_all(s, int(k))
        d[i] = s.state[S_DRIFT:S_DRIFT + 3]
    return d, ks * dt


def drift_rms_m(cfg: SensingConfig, dt: float, seed: int, t0: float, t1: float,
                log_rate_hz: float = 50.0) -> float:
    """One flight's settled RMS of |d| [m] over the log samples in [t0, t1], each seeing the
    drift of the last position sample at or before it."""
    d, ts = drift_path(cfg, dt, seed, t1)
    t = _window(t0, t1, log_rate_hz)
    idx = np.searchsorted(ts, t + 1e-9, side="right") - 1
    return math.sqrt(float(np.mean(np.sum(d[idx] ** 2, axis=1))))
