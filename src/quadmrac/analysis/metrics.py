"""Scalar figures of merit of one flight, computed from its :class:`~quadmrac.sim.flightlog.FlightLog`.

:func:`flight_metrics` returns a plain dict (floats, lists of floats, str, bool, None) with the
keys below; :func:`save_metrics` writes it as JSON. Window: every metric but
``rmse_position_settled_m`` covers the whole flown window, from the first log sample to the
last one, ``[t[0], t[-1]]`` (``t[0] = 0`` for the flights ``simulate()`` makes);
``rmse_position_settled_m`` covers only the settled part of it, ``[t[0] + settle_s, t[-1]]``. A diverged flight is cut at its divergence, so its metrics cover
``[0, flown_s]``, not the requested duration. Integrals use the trapezoid rule over the log
samples; "RMS" is the square root of the mean over the log samples (equally spaced samples
make the two the same up to the end points). A value that cannot be computed (an empty log,
a signal the controller does not log, NaN in the log) is ``float('nan')`` in the dict and
``null`` in the JSON file.

Notation: e(t) = p(t) - p_des(t) is the position error against the desired trajectory,
|e| its Euclidean norm [m]; U_i is the applied control (``u_applied``: what the limited
rotors really produce).

Identification
    ``scenario``, ``controller``, ``profile`` (str): from the log (``profile``: "paper",
    "tuned", or "" for a stack built by hand).
    ``diverged`` (bool), ``diverged_reason`` (str, "" if none), ``diverged_time_s``
    (float [s] or None): whether, why and when the flight diverged.
    ``duration_s`` [s]: the requested flight duration.
    ``flown_s`` [s]: the duration actually flown, t[-1] - t[0] (< duration_s if diverged).
    ``wall_s`` [s]: wall-clock time the simulation took.

Position tracking
    ``rmse_position_m`` [m]: sqrt(mean |e|^2), Euclidean, against ``pos_des``.
    ``rmse_xyz_m`` [m] (3): sqrt(mean e_x^2), ... per axis.
    ``rmse_position_settled_m`` [m]: sqrt(mean |e|^2) over the log samples with
    t >= t[0] + settle_s only (within 1e-9 s, so that a sample at settle_s counts despite
    rounding), the take-off transient left out; NaN (``null``) if there is no such sample (a
    flight shorter than settle_s, or one that diverged before it).
    ``settle_s`` [s]: the settling time of that window, the scenario's ``[metrics] settle_s``
    (default 5 s), carried by the log (``FlightLog.settle_s``).
    ``max_position_error_m`` [m]: max |e|.
    ``max_abs_error_xyz_m`` [m] (3): max |e_x|, max |e_y|, max |e_z|.
    ``rmse_model_following_m`` [m]: sqrt(mean |p - p_ref|^2) against ``pos_ref``, the output
    of the position reference model (eq. 38): the error the paper plots (figs 25-26).
    ``max_model_following_error_m`` [m]: max |p - p_ref|, Euclidean (the paper's
    |e| <= 0.0005 bound of fig. 25 is checked against it).
    ``iae_position`` [m s]: integral of |e| dt.
    ``itae_position`` [m s^2]: integral of (t - t[0]) |e| dt.

Attitude tracking
    ``rmse_attitude`` [-]: sqrt(mean |vec(q_e)|^2) with q_e = q_des^* (x) q, sign-fixed so
    that its scalar part is >= 0; |vec(q_e)| = sin(angle/2) of the rotation from the desired to
    the actual attitude (0.0872 for a 10 degree error).

Control effort (U1 [N], U2..U4 [N m]; lists of 4)
    ``control_energy`` [N^2 s, (N m)^2 s]: integral of U_i^2 dt.
    ``control_total_variation`` [N, N m]: sum over samples of |U_i[k+1] - U_i[k]|; measures
    how much the control chatters (it depends on the log rate for a noisy signal).
    ``peak_control`` [N, N m]: max |U_i|.
    ``peak_control_fraction`` [-]: peak_control / max_control, the log's limits at rated
    rotor speed (eq. 18: 13.07 N, 1.47 N m, 1.47 N m, 0.25 N m with Table 1).
    ``saturation_fraction`` [-]: fraction of log samples in which at least one rotor speed is
    at a limit, <= 1e-9 rad/s or >= w_max (1 - 1e-9). These are the logged speeds, those the
    plant sees: after a loss of effectiveness e they are scaled by sqrt(e), so a faulty rotor
    at full command does not count here.
    ``saturation_cmd_fraction`` [-]: fraction of log samples in which at least one COMMANDED
    rotor speed is at a limit: ``u_cmd`` through the nominal allocation (eq. 18 without its
    1/f_GE, before any fault), W_i^2 <= 0 or W_i >= w_max (1 - 1e-9), with b, l and d taken
    from the log's ``max_control`` and ``w_max``; without the fault it is saturation_fraction
    (the allocation clips the same speeds). NaN without ``max_control``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..model import quaternion
from ..io import atomic_write_text
from ..sim.flightlog import FlightLog
from ..world.scenario import SETTLE_S, settle_s_problem

METRIC_KEYS = (
    "scenario",
    "controller",
    "profile",
    "diverged",
    "diverged_reason",
    "diverged_time_s",
    "duration_s",
    "flown_s",
    "wall_s",
    "rmse_position_m",
    "rmse_xyz_m",
    "max_position_error_m",
    "rmse_model_following_m",
    "max_model_following_error_m",
    "iae_position",
    "itae_position",
    "rmse_attitude",
    "control_energy",
    "control_total_variation",
    "peak_control",
    "peak_control_fraction",
    "saturation_fraction",
    "saturation_cmd_fraction",
    "max_abs_error_xyz_m",
    "rmse_position_settled_m",
    "settle_s",
)

#: Tolerance [s] of the settled window's start t[0] + settle_s.
SETTLE_TOL = 1e-9

NAN = float("nan")


def _f(x) -> float:
    return float(x)


def _fl(a) -> list[float]:
    return [float(v) for v in np.asarray(a, dtype=float).ravel()]


def _rms(a: np.ndarray, axis=0) -> np.ndarray:
    if a.shape[0] == 0:
        return np.full(a.shape[1:], np.nan) if a.ndim > 1 else np.float64(np.nan)
    return np.sqrt(np.mean(a**2, axis=axis))


def _max(a: np.ndarray, axis=0) -> np.ndarray:
    if a.shape[0] == 0:
        return np.full(a.shape[1:], np.nan) if a.ndim > 1 else np.float64(np.nan)
    return np.max(a, axis=axis)


def _integral(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoid integral over the samples along axis 0 (0 for fewer than two samples)."""
    if t.shape[0] == 0:
        return np.full(y.shape[1:], np.nan) if y.ndim > 1 else np.float64(np.nan)
    if t.shape[0] == 1:
        return np.zeros(y.shape[1:]) if y.ndim > 1 else np.float64(0.0)
    return np.trapezoid(y, t, axis=0)


def attitude_error_vector(q_des: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Vector part of q_des^* (x) q, sign-fixed so that the scalar part is >= 0, shape (..., 3).

    Its norm is sin(angle / 2) of the rotation that takes the desired attitude to the actual one.
    """
    qe = quaternion.product(quaternion.conjugate(q_des), q)
    sign = np.where(qe[..., :1] < 0.0, -1.0, 1.0)
    return sign * qe[..., 1:]


def flight_metrics(log: FlightLog, w_max: float | None = None,
                   settle_s: float | None = None) -> dict:
    """The figures of merit of one flight.

    Parameters
    ----------
    log : FlightLog
        What :func:`quadmrac.simulate` returned (or any log with the same arrays).
    w_max : float, optional
        Rated rotor speed [rad/s], the upper rotor limit of ``saturation_fraction``; default:
        the log's own (``log.w_max``, the flown vehicle's).
    settle_s : float, optional
        Settling time [s] of ``rmse_position_settled_m`` (a finite number >= 0); default: the
        log's own (``log.settle_s``, the scenario's ``[metrics] settle_s``).

    Returns
    -------
    dict
        Plain values (floats, lists of floats, str, bool, None) under the keys of
        :data:`METRIC_KEYS`; windows and definitions are in the module docstring.
    """
    if not all(hasattr(log, a) for a in ("t", "state", "pos_des", "rotor_speeds", "w_max")):
        raise TypeError(f"flight_metrics: log must be a FlightLog (what simulate returns), got "
                        f"{type(log).__name__}")
    given = w_max is not None
    if w_max is None:
        w_max = log.w_max
    if w_max is None:
        raise ValueError("flight_metrics: the log has no w_max; pass the rated rotor speed")
    if isinstance(w_max, bool) or not isinstance(w_max, (int, float, np.integer, np.floating)):
        raise TypeError(f"flight_metrics: w_max must be a number [rad/s], got "
                        f"{type(w_max).__name__} {w_max!r:.60}")
    if not (math.isfinite(w_max) and w_max > 0):
        raise ValueError(f"flight_metrics: w_max must be a finite number > 0 [rad/s] (the "
                         f"rated rotor speed), got {w_max!r}" if given else
                         f"flight_metrics: the log's w_max must be a finite number > 0, got "
                         f"{w_max!r}; pass the rated rotor speed")
    w_max = float(w_max)
    if settle_s is None:
        settle_s = getattr(log, "settle_s", SETTLE_S)
    if (problem := settle_s_problem(settle_s)) is not None:
        raise ValueError(f"flight_metrics: settle_s {problem}")
    settle_s = float(settle_s)
    t = np.asarray(log.t, dtype=float).reshape(-1)
    n = t.shape[0]
    state = np.asarray(log.state, dtype=float).reshape(n, 13)
    p = state[:, 0:3]
    q = state[:, 6:10]
    pos_des = np.asarray(log.pos_des, dtype=float).reshape(n, 3)
    pos_ref = np.asarray(log.pos_ref, dtype=float).reshape(n, 3)
    q_des = np.asarray(log.q_des, dtype=float).reshape(n, 4)
    u = np.asarray(log.u_applied, dtype=float).reshape(n, 4)
    w = np.asarray(log.rotor_speeds, dtype=float).reshape(n, 4)

    e = p - pos_des
    e_norm = np.linalg.norm(e, axis=1)
    e_ref = np.linalg.norm(p - pos_ref, axis=1)
    elapsed = t - t[0] if n else t
    settled = elapsed >= settle_s - SETTLE_TOL
    att = np.linalg.norm(attitude_error_vector(q_des, q), axis=1)

    peak = _max(np.abs(u))
    if log.max_control is not None:
        max_control = np.asarray(log.max_control, dtype=float).reshape(4)
        with np.errstate(divide="ignore", invalid="ignore"):
            peak_fraction = peak / max_control
    else:
        peak_fraction = np.full(4, np.nan)
    tv = np.sum(np.abs(np.diff(u, axis=0)), axis=0) if n else np.full(4, np.nan)
    at_limit = np.any((w <= 1e-9) | (w >= w_max * (1.0 - 1e-9)), axis=1)
    u_cmd = np.asarray(log.u_cmd, dtype=float).reshape(n, 4)

    return {
        "scenario": str(log.scenario),
        "controller": str(log.controller),
        "profile": str(getattr(log, "profile", "") or ""),
        "diverged": bool(log.diverged),
        "diverged_reason": str(log.diverged_reason or ""),
        "diverged_time_s": None if log.diverged_time is None else _f(log.diverged_time),
        "duration_s": _f(log.duration_s),
        "flown_s": _f(t[-1] - t[0]) if n else 0.0,
        "wall_s": _f(log.wall_s),
        "rmse_position_m": _f(_rms(e_norm)),
        "rmse_xyz_m": _fl(_rms(e)),
        "max_position_error_m": _f(_max(e_norm)),
        "rmse_model_following_m": _f(_rms(e_ref)),
        "max_model_following_error_m": _f(_max(e_ref)),
        "iae_position": _f(_integral(e_norm, t)),
        "itae_position": _f(_integral(elapsed * e_norm, t)),
        "rmse_attitude": _f(_rms(att)),
        "control_energy": _fl(_integral(u**2, t)),
        "control_total_variation": _fl(tv),
        "peak_control": _fl(peak),
        "peak_control_fraction": _fl(peak_fraction),
        "saturation_fraction": _f(np.mean(at_limit)) if n else NAN,
        "saturation_cmd_fraction": _cmd_saturation(u_cmd, log.max_control,
                                                   w_max if log.w_max is None else log.w_max,
                                                   w_max),
        "max_abs_error_xyz_m": _fl(_max(np.abs(e))),
        "rmse_position_settled_m": _f(_rms(e_norm[settled])),
        "settle_s": settle_s,
    }


def commanded_speeds_squared(u_cmd: np.ndarray, max_control, w_max: float) -> np.ndarray:
    """W_i^2 [rad^2/s^2] the nominal allocation (eq. 18 without 1/f_GE, before limits and
    faults) gives for commanded U (n, 4). With max_control = [4b, 2lb, 2lb, 2d] W_max^2:
    U1/(4b) = U1 W^2/mc1, U2/(4lb) = U2 W^2/(2 mc2), U3 likewise, U4/(4d) = U4 W^2/(2 mc4)."""
    mc = np.asarray(max_control, dtype=float).reshape(4)
    w2 = np.float64(w_max) ** 2
    a1 = u_cmd[:, 0] * w2 / mc[0]
    a2 = u_cmd[:, 1] * w2 / (2 * mc[1])
    a3 = u_cmd[:, 2] * w2 / (2 * mc[2])
    a4 = u_cmd[:, 3] * w2 / (2 * mc[3])
    return np.stack([a1 + a2 + a3 - a4, a1 - a2 + a3 + a4, a1 - a2 - a3 - a4,
                     a1 + a2 - a3 + a4], axis=1)


def _cmd_saturation(u_cmd: np.ndarray, max_control, rated, w_max: float) -> float:
    """``rated``: the log's own rated speed, which ``max_control`` was computed at (so the
    allocation is the flown vehicle's); ``w_max``: the limit the speeds are judged against."""
    if max_control is None or rated is None or u_cmd.shape[0] == 0:
        return NAN
    s = commanded_speeds_squared(u_cmd, max_control, rated)
    with np.errstate(invalid="ignore", over="ignore"):
        lim = (np.float64(w_max) * (1.0 - 1e-9)) ** 2
        at = np.any(~(s > 1e-18) | (s >= lim), axis=1)  # NaN: the rotor stops, at a limit
    return _f(np.mean(at))


def _nan_to_none(obj):
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else obj
    if isinstance(obj, (np.floating, np.integer)):
        return _nan_to_none(obj.item())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.ndarray):
        return _nan_to_none(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_nan_to_none(v) for v in obj]
    return obj


def metrics_to_json(metrics) -> str:
    """JSON text of a metrics dict (or a list of them); NaN and infinities become ``null``."""
    return json.dumps(_nan_to_none(metrics), indent=2, allow_nan=False) + "\n"


def save_metrics(path, metrics) -> None:
    """Write ``metrics`` (a dict from :func:`flight_metrics`, or a list of them) as JSON,
    atomically; NaN is written as ``null``."""
    atomic_write_text(path, metrics_to_json(metrics))


def load_metrics(path):
    """Read a file written by :func:`save_metrics`. ``null`` stays ``None``."""
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)
