"""RNN-STR data and closed loops: plant eq. 27, reference model eq. 53, signals, evaluation.

The plant of eq. 27 per axis discretised exactly, the reference model eq. 53, the
identification data and random reference sequences, and the controller closed around the
plant-model network or the exact plant (compiled loops, simulation and evaluation).

The method is described in :mod:`quadmrac.learning.rnnstr_training`; the flight law in
:mod:`quadmrac.control.rnnstr`.

Conventions of every closed-loop simulation here: arrays have the length n of the reference
sequence; y(0) = y(-1) = 0, u(-1) = 0, y_m(0) = y_m'(0) = 0; at step k = 0 .. n-1 the
controller computes u(k) from r(k), y(k), y(k-1), u(k-1), and (for k < n - 1) the plant gives
y(k+1). The reference model is stepped with the same r(k): y_m(k+1) = C (Ad x_m(k) + Bd r(k)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numba_cache import njit
from ..control.reference import ATTITUDE_MODEL, ReferenceModel
from ..control.rnnstr import H, U_LIM, axis_constants, plant_discrete, rnnstr_step_into
from ..model.params import QuadrotorParams
from ..control.networks import FFNN, ffnn_forward_one

Y_LIM = 1.0  # quaternion range of the identification data
N_PLANT = 5000  # identification samples

# Identification excitation (see plant_data): u = clip(EXC_KP (r - y_s) + d, -U_LIM, U_LIM),
# y_s = y + (J/Ca) y' the zero-input stopping point of eq. 27.
EXC_KP = 2.0  # [N m per quaternion unit]
EXC_R = 0.88  # |r| <= 0.88
EXC_R_HOLD = (0.25, 2.0)  # reference hold time range [s]
EXC_DITHER = 0.6  # |d| <= 0.6 N m, uniform
EXC_DITHER_HOLD = (1, 5)  # dither hold, samples (inclusive)
EXC_GUARD = 0.89  # beyond |y_s| = 0.89 a dither pushing outward is reversed

# Controller training references (see random_reference).
REF_RANGE = 1.0  # |r| <= 1
REF_HOLD = (1.0, 4.0)  # hold time range [s]
REF_P_EXTREME = 0.25  # share of full-swing levels in the training references


@dataclass(frozen=True)
class RnnstrConfig:
    """What a profile's RNN-STR training is made of (the paper's: :data:`PAPER`).

    ``h`` sample time [s], ``model`` the reference model the loop must follow, ``u_lim`` the
    output clip [N m]; the identification excitation (``exc_*``, see :func:`plant_data`);
    the controller-training references: ``ref_kind`` "uniform" (levels uniform in
    +-``ref_range``, a share ``ref_p_extreme`` of full swings, :func:`random_reference`) or
    "multiscale" (:func:`multiscale_reference`: steps of log-uniform size from
    ``ref_small`` to ``ref_step``, levels reflected into +-``ref_range``, a share
    ``ref_p_jump`` of fresh uniform levels; with ``ref_p_toward`` > 0 each step goes toward a
    target level on alternate sides with that probability, so that the walk sweeps both signs
    of the range), held ``ref_hold`` s;
    ``n_ctrl`` controller-training samples."""

    name: str = "paper"
    h: float = H
    model: ReferenceModel = ATTITUDE_MODEL
    u_lim: float = U_LIM
    exc_kp: float = EXC_KP
    exc_r: float = EXC_R
    exc_r_hold: tuple = EXC_R_HOLD
    exc_dither: float = EXC_DITHER
    exc_dither_hold: tuple = EXC_DITHER_HOLD
    exc_guard: float = EXC_GUARD
    n_plant: int = N_PLANT
    ref_kind: str = "uniform"
    ref_range: float = REF_RANGE
    ref_small: float = 0.0
    ref_hold: tuple = REF_HOLD
    ref_p_extreme: float = REF_P_EXTREME
    ref_step: float = 0.0
    ref_p_jump: float = 0.0
    ref_p_toward: float = 0.0
    n_ctrl: int = 4000


PAPER = RnnstrConfig()


def multiscale_reference(n: int, rng, amplitude: float, small: float, big: float, hold,
                         h: float, p_jump: float = 0.0, p_toward: float = 0.0) -> np.ndarray:
    """Piecewise-constant r (n,) of the amplitudes a flight's attitude command really has:
    each new level is the previous one plus a step of random sign and log-uniform size in
    [small, big] (reflected into +-amplitude), or with probability ``p_jump`` a fresh
    uniform level in +-amplitude; each held a whole number of samples in hold (s).

    With ``p_toward`` = 0 the sign is a fair coin: an unbiased random walk from 0, which over
    a few hundred steps makes one excursion to one side (the tuned networks of before
    2026-12-20 were trained on q1 in [-0.23, 0.02], q2 in [-0.08, 0.45], q3 in [-0.42, 0.03]).
    With ``p_toward`` > 0 each step goes toward a target level with probability ``p_toward``;
    the targets lie on alternate sides, their sizes uniform in [amplitude / 2, amplitude] (a
    step that would pass one draws the next first), so the walk sweeps the range back and
    forth, both signs alike, with the same small steps."""
    g = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo = max(1, int(round(hold[0] / h)))
    hi = max(lo, int(round(hold[1] / h)))
    r = np.empty(n)
    k = 0
    level = 0.0
    la, ls = np.log(big), np.log(small)
    side = (1.0 if g.uniform() < 0.5 else -1.0) if p_toward > 0.0 else 0.0
    target = side * g.uniform(0.5 * amplitude, amplitude) if p_toward > 0.0 else 0.0
    while k < n:
        m = int(g.integers(lo, hi + 1))
        if g.uniform() < p_jump:
            level = g.uniform(-amplitude, amplitude)
        else:
            size = np.exp(g.uniform(ls, la))
            if p_toward > 0.0:
                if abs(target - level) <= size:  # reached: the next target on the other side
                    side = -side
                    target = side * g.uniform(0.5 * amplitude, amplitude)
                toward = 1.0 if target > level else -1.0
                step = size * (toward if g.uniform() < p_toward else -toward)
            else:
                step = size * (1.0 if g.uniform() < 0.5 else -1.0)
            level = level + step
            if level > amplitude:
                level = 2.0 * amplitude - level
            elif level < -amplitude:
                level = -2.0 * amplitude - level
        r[k:k + m] = level
        k += m
    return r


def training_reference(n: int, rng, cfg: RnnstrConfig = PAPER, extreme: bool = True):
    """The controller-training (``extreme``) or test reference sequence of a profile."""
    if cfg.ref_kind == "multiscale":
        return multiscale_reference(n, rng, cfg.ref_range, cfg.ref_small, cfg.ref_step,
                                    cfg.ref_hold, cfg.h, cfg.ref_p_jump, cfg.ref_p_toward)
    return random_reference(n, rng, cfg.ref_range, cfg.ref_hold, cfg.h,
                            p_extreme=cfg.ref_p_extreme if extreme else 0.0)


# --------------------------------------------------------------------------------------------
# Plant and reference model
# --------------------------------------------------------------------------------------------


def reference_discrete(h: float = H, model: ReferenceModel = ATTITUDE_MODEL
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of eq. 53 (``ATTITUDE_MODEL``, or ``model``), exact ZOH at h."""
    ad, bd = model.discretize(h)
    return np.ascontiguousarray(ad), np.ascontiguousarray(bd)


@njit(cache=True)
def _ref_sim(ad, bd, r, ym):
    x0 = 0.0
    x1 = 0.0
    ym[0] = 0.0
    for k in range(r.size - 1):
        n0 = ad[0, 0] * x0 + ad[0, 1] * x1 + bd[0] * r[k]
        n1 = ad[1, 0] * x0 + ad[1, 1] * x1 + bd[1] * r[k]
        x0 = n0
        x1 = n1
        ym[k + 1] = x0


def reference_output(r, h: float = H, model: ReferenceModel = ATTITUDE_MODEL) -> np.ndarray:
    """Output y_m (n,) of eq. 53 driven by r (n,), from rest (see the module doc)."""
    r = np.ascontiguousarray(np.asarray(r, dtype=np.float64))
    if r.ndim != 1 or r.size < 1:
        raise ValueError(f"r must be a non-empty 1-D array, got shape {r.shape}")
    ad, bd = reference_discrete(h, model)
    ym = np.empty(r.size)
    _ref_sim(ad, bd, r, ym)
    return ym


def random_reference(n: int, rng, amplitude: float = REF_RANGE, hold=REF_HOLD,
                     h: float = H, p_extreme: float = 0.0) -> np.ndarray:
    """Piecewise-constant r (n,), each level held for a whole number of samples drawn
    uniformly in [hold[0], hold[1]] seconds (rounded).

    Levels are uniform in [-amplitude, amplitude]; with probability ``p_extreme`` a level is
    instead the extreme of the sign opposite to the previous level (a full swing, so the
    sequence reaches the largest steps the range allows). ``rng``: Generator or seed.
    """
    g = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    lo = max(1, int(round(hold[0] / h)))
    hi = max(lo, int(round(hold[1] / h)))
    r = np.empty(n)
    k = 0
    level = 0.0
    while k < n:
        m = int(g.integers(lo, hi + 1))
        if p_extreme > 0.0 and g.uniform() < p_extreme:
            level = -amplitude if level > 0.0 else amplitude
        else:
            level = g.uniform(-amplitude, amplitude)
        r[k:k + m] = level
        k += m
    return r


def _dither(n: int, g: np.random.Generator, amplitude: float, hold=(1, 5)) -> np.ndarray:
    """Piecewise-constant dither (n,): uniform in +-amplitude, held hold[0]..hold[1] samples."""
    d = np.empty(n)
    k = 0
    while k < n:
        m = int(g.integers(hold[0], hold[1] + 1))
        d[k:k + m] = g.uniform(-amplitude, amplitude)
        k += m
    return d


# --------------------------------------------------------------------------------------------
# Identification data
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _excite(ad, bd, r, d, kp, u_lim, guard, y, u):
    tau = ad[0, 1] / (1.0 - ad[1, 1])  # y_s = y + tau x1: J/Ca, from the discrete model
    x0 = 0.0
    x1 = 0.0
    for k in range(r.size):
        y[k] = x0
        ys = x0 + tau * x1
        dk = d[k]
        if (ys > guard and dk > 0.0) or (ys < -guard and dk < 0.0):
            dk = -dk
        v = kp * (r[k] - ys) + dk
        if v > u_lim:
            v = u_lim
        elif v < -u_lim:
            v = -u_lim
        u[k] = v
        n0 = ad[0, 0] * x0 + ad[0, 1] * x1 + bd[0] * v
        n1 = ad[1, 0] * x0 + ad[1, 1] * x1 + bd[1] * v
        x0 = n0
        x1 = n1


def plant_data(axis: int, params: QuadrotorParams, seed, n: int = N_PLANT,
               h: float = H, cfg: RnnstrConfig = PAPER) -> tuple[np.ndarray, np.ndarray]:
    """Identification data (u (n,), y (n,)) of the exact discretised eq. 27 for ``axis``.

    The open-loop plant integrates, so the data are taken in a stabilising loop with a
    random dither (section III-D gives only the ranges |u| <= 1.1 N m, |y| <= 1)::

        u(k) = clip(EXC_KP (r(k) - y_s(k)) + d(k), -U_LIM, U_LIM),   y_s = y + (J/Ca) y'

    y_s is where q_i would stop with no input (a PD law with derivative gain EXC_KP J/Ca).
    r piecewise constant, uniform in [-EXC_R, EXC_R], held EXC_R_HOLD seconds; d uniform in
    [-EXC_DITHER, EXC_DITHER], held EXC_DITHER_HOLD samples; when |y_s| > EXC_GUARD a dither
    pushing outward is reversed. Then u pushes inward whenever |y_s| > EXC_GUARD (as
    EXC_R < EXC_GUARD), and, since eq. 27's response to an input of one sign is monotone,
    |y| <= EXC_GUARD + U_LIM h / (2 Ca) (= 1.00 for Table 1). Start at rest. ``seed``: int or
    Generator (r first, then d). Needs Ca > 0; raises if the output leaves [-1, 1].
    ``cfg`` gives the excitation constants of another profile (its ``h`` is passed as h).
    """
    g = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    _, ca = axis_constants(axis, params)
    if not ca > 0:
        raise ValueError(f"plant_data: axis {axis} needs rotational drag Ca > 0, got {ca!r}")
    ad, bd = plant_discrete(axis, params, h)
    r = random_reference(n, g, cfg.exc_r, cfg.exc_r_hold, h)
    d = _dither(n, g, cfg.exc_dither, cfg.exc_dither_hold)
    y = np.empty(n)
    u = np.empty(n)
    _excite(ad, bd, r, d, cfg.exc_kp, cfg.u_lim, cfg.exc_guard, y, u)
    if not np.max(np.abs(y)) <= Y_LIM:
        raise RuntimeError(f"plant_data: axis {axis} output left [-1, 1] "
                           f"(max |y| = {np.max(np.abs(y)):.3f}); check the parameters")
    return u, y


# --------------------------------------------------------------------------------------------
# Compiled closed loops, simulation and evaluation
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def _model_next(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max, y, y_prev, u, u_prev, xp,
                out):
    """y(k+1) predicted by the plant-model network from [y(k), y(k-1), u(k), u(k-1)]."""
    xp[0] = y
    xp[1] = y_prev
    xp[2] = u
    xp[3] = u_prev
    ffnn_forward_one(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max, xp, out)
    return out[0]


@njit(cache=True)
def _model_loop(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max,
                cW1, cb1, cW2, cb2, cx_min, cx_max, cy_min, cy_max, r, u_lim, y, u):
    """Controller closed around the plant-model network (fed back on itself)."""
    xc = np.empty(4)
    xp = np.empty(4)
    out = np.empty(1)
    n = r.size
    y[0] = 0.0
    y_prev = 0.0
    u_prev = 0.0
    for k in range(n):
        uk = rnnstr_step_into(cW1, cb1, cW2, cb2, cx_min, cx_max, cy_min, cy_max,
                              r[k], y[k], y_prev, u_prev, u_lim, xc, out)
        u[k] = uk
        if k + 1 < n:
            y[k + 1] = _model_next(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max,
                                   y[k], y_prev, uk, u_prev, xp, out)
        y_prev = y[k]
        u_prev = uk


@njit(cache=True)
def _true_loop(ad, bd, cW1, cb1, cW2, cb2, cx_min, cx_max, cy_min, cy_max, r, u_lim, y, u):
    """Controller closed around the exact discretised eq. 27 (from rest)."""
    xc = np.empty(4)
    out = np.empty(1)
    n = r.size
    x0 = 0.0
    x1 = 0.0
    y_prev = 0.0
    u_prev = 0.0
    for k in range(n):
        y[k] = x0
        uk = rnnstr_step_into(cW1, cb1, cW2, cb2, cx_min, cx_max, cy_min, cy_max,
                              r[k], x0, y_prev, u_prev, u_lim, xc, out)
        u[k] = uk
        n0 = ad[0, 0] * x0 + ad[0, 1] * x1 + bd[0] * uk
        n1 = ad[1, 0] * x0 + ad[1, 1] * x1 + bd[1] * uk
        y_prev = x0
        u_prev = uk
        x0 = n0
        x1 = n1


@njit(cache=True)
def _linear_true_loop(ad, bd, c, r, u_lim, y, u):
    """Linear law u = clip(c . [r, y, y_prev, u_prev]) around eq. 27 (used for the init data)."""
    n = r.size
    x0 = 0.0
    x1 = 0.0
    y_prev = 0.0
    u_prev = 0.0
    for k in range(n):
        y[k] = x0
        uk = c[0] * r[k] + c[1] * x0 + c[2] * y_prev + c[3] * u_prev
        if uk > u_lim:
            uk = u_lim
        elif uk < -u_lim:
            uk = -u_lim
        u[k] = uk
        n0 = ad[0, 0] * x0 + ad[0, 1] * x1 + bd[0] * uk
        n1 = ad[1, 0] * x0 + ad[1, 1] * x1 + bd[1] * uk
        y_prev = x0
        u_prev = uk
        x0 = n0
        x1 = n1


def _as_seq(r) -> np.ndarray:
    r = np.ascontiguousarray(np.asarray(r, dtype=np.float64))
    if r.ndim != 1 or r.size < 1 or not np.all(np.isfinite(r)):
        raise ValueError(f"the reference sequence must be a finite non-empty 1-D array, "
                         f"got shape {r.shape}")
    return r


def _check_nets(plant_net: FFNN | None, ctrl_net: FFNN) -> None:
    for name, net in (("plant_net", plant_net), ("ctrl_net", ctrl_net)):
        if net is not None and (net.n_in != 4 or net.n_out != 1):
            raise ValueError(f"{name} must have 4 inputs and 1 output, got {net.n_in} and "
                             f"{net.n_out}")


def simulate_model(plant_net: FFNN, ctrl_net: FFNN, r_sequence, u_lim: float = U_LIM,
                   cfg: RnnstrConfig = PAPER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controller closed around the plant-model network: (y_hat, y_m, u), each (n,)."""
    _check_nets(plant_net, ctrl_net)
    r = _as_seq(r_sequence)
    y = np.empty(r.size)
    u = np.empty(r.size)
    _model_loop(*plant_net.arrays(), *ctrl_net.arrays(), r, float(u_lim), y, u)
    return y, reference_output(r, cfg.h, cfg.model), u


def evaluate_true(ctrl_net: FFNN, axis: int, params: QuadrotorParams, r_sequence,
                  u_lim: float = U_LIM, cfg: RnnstrConfig = PAPER
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controller closed around the exact discretised eq. 27: (y, y_m, u), each (n,).

    y = q_i of the plant, y_m the output of eq. 53 driven by the same r, u the clipped axis
    moment; from rest (see the module doc for the timing).
    """
    _check_nets(None, ctrl_net)
    r = _as_seq(r_sequence)
    ad, bd = plant_discrete(axis, params, cfg.h)
    y = np.empty(r.size)
    u = np.empty(r.size)
    _true_loop(ad, bd, *ctrl_net.arrays(), r, float(u_lim), y, u)
    return y, reference_output(r, cfg.h, cfg.model), u


def _rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@njit(cache=True)
def _linear_model_loop(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max, c, r, d, u_lim,
                       y, u_applied, u_law):
    """Linear law closed around the plant-model network; d (n,) is added to the applied input."""
    xp = np.empty(4)
    out = np.empty(1)
    n = r.size
    y[0] = 0.0
    y_prev = 0.0
    u_prev = 0.0
    for k in range(n):
        ul = c[0] * r[k] + c[1] * y[k] + c[2] * y_prev + c[3] * u_prev
        if ul > u_lim:
            ul = u_lim
        elif ul < -u_lim:
            ul = -u_lim
        u_law[k] = ul
        uk = ul + d[k]
        if uk > u_lim:
            uk = u_lim
        elif uk < -u_lim:
            uk = -u_lim
        u_applied[k] = uk
        if k + 1 < n:
            y[k + 1] = _model_next(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max,
                                   y[k], y_prev, uk, u_prev, xp, out)
        y_prev = y[k]
        u_prev = uk
