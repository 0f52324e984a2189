"""Robust modifications of adaptive parameter updates (issue 11, item 1; docs/robust.md).

An adaptive law integrates theta' = Gamma y (y: the law's raw direction, e.g. eq. 37's
-phi e^T P b). With a bounded disturbance and no persistent excitation, nothing in that law
keeps theta bounded: it drifts (Ioannou and Sun, Robust Adaptive Control, 1996, ch. 8; Rohrs
et al. 1985). The classic modifications, one integer code each (the law's cfg holds it):

- ``none`` (0): theta' = Gamma y.
- ``deadzone`` (1): theta' = 0 while |e| <= e0, else Gamma y (Peterson and Narendra 1982).
  The paper's rule "update the network only when its output error exceeds 0.0005"
  (section III-E) is a dead-zone of e0 = 0.0005 on the network's output error.
- ``sigma`` (2): theta' = Gamma (y - sigma (theta - theta0)) (Ioannou and Kokotovic 1983),
  a leak toward theta0 (the nominal value: 0 for the MRAC parameters, the offline weights for
  a network).
- ``emod`` (3): theta' = Gamma (y - sigma |e| (theta - theta0)) (Narendra and Annaswamy 1987):
  the leak vanishes with the tracking error.
- ``projection`` (4): theta' = Proj(theta, Gamma y), the smooth (Pomet-Praly 1992) projection
  of Lavretsky and Wise, Robust and Adaptive Control, 2013, ch. 11, with the convex function
  f(theta) = (|theta - c|^2 - theta_max^2) / (eps theta_max^2):
  Proj = Gamma y - Gamma grad f grad f^T Gamma y f / (grad f^T Gamma grad f) when f > 0 and
  y^T grad f > 0, else Gamma y. f <= 0 inside the ball of radius theta_max around c (no
  change), f = 1 on the ball of radius theta_max sqrt(1 + eps): theta never leaves it in
  continuous time. We give that outer radius (the bound the user asks for) and derive
  theta_max = bound / sqrt(1 + eps). For one scalar parameter with the interval [lo, hi]
  (c = (lo + hi) / 2, bound = (hi - lo) / 2) the operator is the step times (1 - f) when the
  step points outward. In discrete time a step can be large against the set (a network's
  normalised step moves its outputs half way to the target): f is capped at 1 (the operator
  removes at most the outward part; with f > 1 it would reflect the step, amplified by f,
  and diverge) and a step that still crosses the outer bound is put back on it.

|e| is the law's error norm: for an MRAC axis the model-following error |[s - x_m, s' - x_m']|,
for a network its law's (all axes'), for the dead-zone of a network its output error
max |e_o| (the paper's rule).

The codes, the per-law settings (:class:`Robust`, validated: one line naming the field and
what is allowed) and the profiles' defaults are in :mod:`quadmrac.robust_settings` (below
``world/``, which validates a scenario's [robust] table with them) and re-exported here; this
module holds the compiled helpers the laws call:
scalar form (:func:`scalar_step`, MRAC parameters: mrac.py) and weight form
(:func:`weights_modify`, :func:`threshold`: NN-MRAC, and the RNN-STR online attitude rule once
it is wired).
"""

from __future__ import annotations

import math

import numpy as np

from ..numba_cache import njit
from ..robust_settings import (DEADZONE, DEFAULTS, EMOD, LEVELS, NAMES, NONE, PARAMS, PROJECTION, SIGMA,
                               Robust, RobustError, check, default, parse_cli, resolve)

__all__ = ["DEADZONE", "DEFAULTS", "EMOD", "LEVELS", "NAMES", "NONE", "PARAMS", "PROJECTION", "SIGMA",
           "Robust", "RobustError", "check", "default", "parse_cli", "resolve", "N_NN", "as_array",
           "deviation", "leak_rate", "project_scalar", "scalar_step", "threshold", "weights_modify"]


# ----- compiled helpers ------------------------------------------------------------------------
@njit(cache=True, inline="always")
def leak_rate(code, sigma, e_norm):
    """The leak gain of sigma- (sigma) and e-modification (sigma |e|); 0 otherwise."""
    if code == SIGMA:
        return sigma
    if code == EMOD:
        return sigma * e_norm
    return 0.0


@njit(cache=True, inline="always")
def project_scalar(theta, step, lo, hi, eps):
    """The step of one parameter with interval [lo, hi] after the smooth projection:
    step (1 - min(f, 1)) when f > 0 and the step points outward, else the step.
    theta_max = (hi - lo) / 2 / sqrt(1 + eps) around c = (lo + hi) / 2."""
    c = 0.5 * (lo + hi)
    r2 = 0.25 * (hi - lo) * (hi - lo) / (1.0 + eps)
    d = theta - c
    f = (d * d - r2) / (eps * r2)
    if f > 0.0 and step * d > 0.0:
        return step * (1.0 - min(f, 1.0))
    return step


@njit(cache=True, inline="always")
def scalar_step(code, theta, d, gamma_h, lo, hi, eps, sigma, e_norm):
    """theta after one Euler step theta - d of the raw law (d = h Gamma (-y)) with the
    modification ``code`` (the dead-zone is the caller's: it skips the whole update).

    The leak is integrated backward (theta_new = (theta - d) / (1 + h gamma rate)): the same
    to first order as the forward step theta - d - h gamma rate theta, and stable for any
    rate (the forward step oscillates once h gamma rate > 2: gamma = 200, h = 0.01 allows
    only sigma < 1)."""
    if code == SIGMA or code == EMOD:
        return (theta - d) / (1.0 + gamma_h * leak_rate(code, sigma, e_norm))
    if code == PROJECTION:  # a step that crosses the outer bound stops on it
        return min(max(theta + project_scalar(theta, -d, lo, hi, eps), lo), hi)
    return theta - d


@njit(cache=True, inline="always")
def threshold(code, e0):
    """The dead-zone size of a network's update: e0 for ``deadzone``, else 0 (update always)."""
    return e0 if code == DEADZONE else 0.0


@njit(cache=True)
def weights_modify(code, w, w_prev, w0, h, sigma, e_norm, bound, eps):
    """Apply the modification ``code`` in place to ``w``, the weights after this tick's
    gradient step (``w_prev`` before it, ``w0`` the offline weights; flat arrays):
    sigma / e-mod: w - w0 <- (w - w0) / (1 + h rate) (the leak integrated backward, as in
    :func:`scalar_step`); projection: the step w - w_prev is replaced by
    Proj(w_prev - w0, step) with the outer bound |w - w0| <= ``bound`` (f capped at 1, and
    w - w0 scaled back onto the bound if the step crossed it). None / dead-zone: no change
    (the dead-zone is the update's threshold, :func:`threshold`)."""
    n = w.shape[0]
    if code == SIGMA or code == EMOD:
        k = 1.0 / (1.0 + h * leak_rate(code, sigma, e_norm))
        for i in range(n):
            w[i] = w0[i] + k * (w[i] - w0[i])
    elif code == PROJECTION:
        r2 = bound * bound / (1.0 + eps)
        d2 = 0.0
        ds = 0.0
        for i in range(n):
            d = w_prev[i] - w0[i]
            d2 += d * d
            ds += d * (w[i] - w_prev[i])
        f = (d2 - r2) / (eps * r2)
        if f > 0.0 and ds > 0.0:
            k = ds * min(f, 1.0) / d2
            for i in range(n):
                w[i] -= k * (w_prev[i] - w0[i])
        n2 = 0.0
        for i in range(n):
            n2 += (w[i] - w0[i]) * (w[i] - w0[i])
        if n2 > bound * bound:
            k = bound / math.sqrt(n2)
            for i in range(n):
                w[i] = w0[i] + k * (w[i] - w0[i])


@njit(cache=True)
def deviation(w, w0):
    """|w - w0| (Euclidean) of flat arrays."""
    s = 0.0
    for i in range(w.shape[0]):
        d = w[i] - w0[i]
        s += d * d
    return math.sqrt(s)


def as_array(r: Robust) -> np.ndarray:
    """The weight-form block a network law keeps in its cfg: [code, nn_e0, nn_sigma,
    nn_bound, eps]."""
    return np.array([r.code, r.nn_e0, r.nn_sigma, r.nn_bound, r.eps], dtype=float)


N_NN = 5  # length of as_array
