"""RNN-based self-tuning regulator (RNN-STR) for the attitude: section III-D, eq. 27, 53, fig. 5.

One pair of networks per quaternion axis i = 0, 1, 2 (q1, q2, q3), sample time ``H`` = 0.05 s.

Plant (eq. 27), per axis, state [q_i, q_i']::

    q_i'' = (1/J) (V/2 - Ca q_i')       (J, Ca) = (Jxx, Cap), (Jyy, Caq), (Jzz, Car)

discretised exactly with a zero-order hold on V (:func:`plant_discrete`). It is used to make
the identification data and as the "true dynamics" of :func:`evaluate_true`.

Plant-model network (NARX, series-parallel training, layout fixed: the flight code uses it)::

    [y(k), y(k-1), u(k), u(k-1)]  ->  y(k+1)          y = q_i, u = V [N m]

(the layout of :func:`quadmrac.learning.networks.narx_regressors` with ny = nu = 2), 10 tanh neurons,
trained by :func:`quadmrac.learning.networks.train_lm` (70/15/15 random split, early stopping) on
``N_PLANT`` = 5000 samples with |u| <= 1.1 N m and |y| <= 1 (:func:`plant_data`).

Controller network (layout fixed)::

    [r(k), y(k), y(k-1), u(k-1)]  ->  u(k),   used as  clip(u(k), -u_lim, u_lim)

10 tanh neurons, trained through the FROZEN plant-model network so that the plant model's
output follows the reference model eq. 53 driven by r (:func:`train_controller`): the loop
controller -> clip -> plant model -> back to the controller is simulated over the whole
``N_CTRL`` = 4000-sample random-reference sequence (recurrent training, the plant model fed
back on itself), and ``scipy.optimize.least_squares`` minimises
``sum_k (y_hat(k+1) - y_m(k+1))^2 + lam_du sum_k (u(k) - u(k-1))^2`` over the controller's flat
parameters, with the exact Jacobian of the recurrent loop (forward sensitivities). The
controller starts from a linear model-matching law (:func:`linear_init_law`, its gains then
refined through the plant model) whose input-output data the net first learns by
``train_lm``. The output limit is a clip in the loop (training and flight alike), not a
tanh output scaling: inside the limit the net is left linear-output as ``neural`` builds it.

Flight use: the networks are discrete-time models at ``H``; call :func:`rnnstr_step` once
every 0.05 s with y(k-1) and u(k-1) from the previous 0.05 s tick and hold u (the axis
moment V of eq. 27, the same quantity the LQR/MRAC attitude laws output) until the next.

Conventions of every closed-loop simulation here: arrays have the length n of the reference
sequence; y(0) = y(-1) = 0, u(-1) = 0, y_m(0) = y_m'(0) = 0; at step k = 0 .. n-1 the
controller computes u(k) from r(k), y(k), y(k-1), u(k-1), and (for k < n - 1) the plant gives
y(k+1). The reference model is stepped with the same r(k): y_m(k+1) = C (Ad x_m(k) + Bd r(k)).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit
from scipy.linalg import expm
from scipy.optimize import least_squares

from ..learning.networks import (
    FFNN, ffnn_forward_one, forward, narx_regressors, pack_params, train_lm, unpack_params,
)
from ..model.params import QuadrotorParams
from .reference import ATTITUDE_MODEL

H = 0.05  # sample time [s] (section III-D)
U_LIM = 1.1  # axis moment limit [N m]: 75 % of rated speed in eq. 18 (section III-D)
Y_LIM = 1.0  # quaternion range of the identification data
N_HIDDEN = 10
N_PLANT = 5000  # identification samples
N_CTRL = 4000  # controller-training samples
PLANT_EPOCHS = 3000  # LM epoch limit of the plant model (MATLAB default 1000; see train_plant)
NY = NU = 2  # plant-model delays: [y(k), y(k-1), u(k), u(k-1)]
AXIS_NAMES = ("q1", "q2", "q3")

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
LAM_DU = 1e-4  # weight of the (u(k) - u(k-1))^2 penalty in the controller cost
CTRL_MAX_NFEV = 200  # evaluation limit of the recurrent controller refinement


# --------------------------------------------------------------------------------------------
# Plant and reference model
# --------------------------------------------------------------------------------------------


def axis_constants(axis: int, params: QuadrotorParams) -> tuple[float, float]:
    """(J, Ca) of axis 0, 1, 2 (q1, q2, q3): (Jxx, Cap), (Jyy, Caq), (Jzz, Car)."""
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2 (q1, q2, q3), got {axis!r}")
    return ((params.Jxx, params.Cap), (params.Jyy, params.Caq), (params.Jzz, params.Car))[axis]


def plant_discrete(axis: int, params: QuadrotorParams,
                   h: float = H) -> tuple[np.ndarray, np.ndarray]:
    """(Ad (2, 2), Bd (2,)) of eq. 27 for ``axis``, state [q, q'], exact ZOH at h.

    x(k+1) = Ad x(k) + Bd V(k), from ``expm`` of the augmented matrix [[A, B], [0, 0]] h.
    """
    if not h > 0:
        raise ValueError(f"sample time must be > 0, got {h!r}")
    J, ca = axis_constants(axis, params)
    m = np.zeros((3, 3))
    m[0, 1] = 1.0
    m[1, 1] = -ca / J
    m[1, 2] = 0.5 / J
    e = expm(m * h)
    return np.ascontiguousarray(e[:2, :2]), e[:2, 2].copy()


def reference_discrete(h: float = H) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd) of eq. 53 (``ATTITUDE_MODEL``), exact ZOH at h."""
    ad, bd = ATTITUDE_MODEL.discretize(h)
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


def reference_output(r, h: float = H) -> np.ndarray:
    """Output y_m (n,) of eq. 53 driven by r (n,), from rest (see the module doc)."""
    r = np.ascontiguousarray(np.asarray(r, dtype=np.float64))
    if r.ndim != 1 or r.size < 1:
        raise ValueError(f"r must be a non-empty 1-D array, got shape {r.shape}")
    ad, bd = reference_discrete(h)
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
               h: float = H) -> tuple[np.ndarray, np.ndarray]:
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
    """
    g = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    _, ca = axis_constants(axis, params)
    if not ca > 0:
        raise ValueError(f"plant_data: axis {axis} needs rotational drag Ca > 0, got {ca!r}")
    ad, bd = plant_discrete(axis, params, h)
    r = random_reference(n, g, EXC_R, EXC_R_HOLD, h)
    d = _dither(n, g, EXC_DITHER, EXC_DITHER_HOLD)
    y = np.empty(n)
    u = np.empty(n)
    _excite(ad, bd, r, d, EXC_KP, U_LIM, EXC_GUARD, y, u)
    if not np.max(np.abs(y)) <= Y_LIM:
        raise RuntimeError(f"plant_data: axis {axis} output left [-1, 1] "
                           f"(max |y| = {np.max(np.abs(y)):.3f}); check the parameters")
    return u, y


# --------------------------------------------------------------------------------------------
# Compiled kernels: controller step and closed loops
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def rnnstr_step_into(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y, y_prev, u_prev, u_lim,
                     x_work, out_work):
    """Controller step without allocation: ``x_work`` (4,) and ``out_work`` (1,) are scratch.

    u = clip(net([r, y, y_prev, u_prev]), -u_lim, u_lim); a NaN output stays NaN.
    """
    x_work[0] = r
    x_work[1] = y
    x_work[2] = y_prev
    x_work[3] = u_prev
    ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, x_work, out_work)
    u = out_work[0]
    if u > u_lim:
        u = u_lim
    elif u < -u_lim:
        u = -u_lim
    return u


@njit(cache=True)
def rnnstr_step(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y, y_prev, u_prev, u_lim):
    """Controller step for the flight loop: u(k) = clip(net([r, y, y_prev, u_prev]), +-u_lim).

    Arguments in the order of ``FFNN.arrays()`` then the signals: r(k) desired q_i, y(k) and
    y(k-1) measured q_i, u(k-1) the previous (clipped) axis moment. Allocates two tiny scratch
    arrays; :func:`rnnstr_step_into` is the allocation-free form.
    """
    return rnnstr_step_into(W1, b1, W2, b2, x_min, x_max, y_min, y_max, r, y, y_prev, u_prev,
                            u_lim, np.empty(4), np.empty(1))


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


def simulate_model(plant_net: FFNN, ctrl_net: FFNN, r_sequence,
                   u_lim: float = U_LIM) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controller closed around the plant-model network: (y_hat, y_m, u), each (n,)."""
    _check_nets(plant_net, ctrl_net)
    r = _as_seq(r_sequence)
    y = np.empty(r.size)
    u = np.empty(r.size)
    _model_loop(*plant_net.arrays(), *ctrl_net.arrays(), r, float(u_lim), y, u)
    return y, reference_output(r), u


def evaluate_true(ctrl_net: FFNN, axis: int, params: QuadrotorParams, r_sequence,
                  u_lim: float = U_LIM) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controller closed around the exact discretised eq. 27: (y, y_m, u), each (n,).

    y = q_i of the plant, y_m the output of eq. 53 driven by the same r, u the clipped axis
    moment; from rest (see the module doc for the timing).
    """
    _check_nets(None, ctrl_net)
    r = _as_seq(r_sequence)
    ad, bd = plant_discrete(axis, params)
    y = np.empty(r.size)
    u = np.empty(r.size)
    _true_loop(ad, bd, *ctrl_net.arrays(), r, float(u_lim), y, u)
    return y, reference_output(r), u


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


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------


def _say(progress, msg: str) -> None:
    if progress is not None:
        progress(msg)


def train_plant(u, y, seed, max_epochs: int = PLANT_EPOCHS) -> tuple[FFNN, object, np.ndarray,
                                                                       np.ndarray]:
    """Plant-model network from identification data: (net, TrainingRecord, X, T).

    X = [y(k), y(k-1), u(k), u(k-1)], T = y(k+1) (``narx_regressors(u, y, nu=2, ny=2)``);
    ``train_lm`` with 10 hidden neurons, the default 70/15/15 split and early stopping, at
    most ``max_epochs`` epochs. The data are noise-free, so the validation error keeps
    falling and the run normally ends at the epoch limit; 3000 rather than MATLAB's 1000
    because the controller is trained on this model fed back on itself over 4000 samples,
    where a static error of the model at rest (f(y, y, 0, 0) - y, ~2e-4 after 1000 epochs,
    ~5e-5 after 3000) acts as an input disturbance: for q3 (seeds 0, 1, 3) the tracking RMSE
    on the true plant fell from 0.6e-3 .. 1.3e-3 to 1.2e-4 .. 2.9e-4.
    """
    X, T = narx_regressors(u, y, NU, NY)
    net, rec = train_lm(X, T, n_hidden=N_HIDDEN, seed=seed, max_epochs=max_epochs)
    return net, rec, X, T


def arx_fit(u, y) -> np.ndarray:
    """Least-squares ARX [a1, a2, b1, b2]: y(k+1) = a1 y(k) + a2 y(k-1) + b1 u(k) + b2 u(k-1).

    Same regressors as the plant-model network; it only seeds the controller (linear_init_law).
    """
    X, T = narx_regressors(u, y, NU, NY)
    theta, *_ = np.linalg.lstsq(X, T[:, 0], rcond=None)
    return theta


def linear_init_law(arx, h: float = H) -> np.ndarray:
    """Linear law c: u(k) = c0 r(k) + c1 y(k) + c2 y(k-1) + c3 u(k-1), by pole placement.

    For the ARX plant A(z) y = B(z) u (A = z^2 - a1 z - a2, B = b1 z + b2) the loop has the
    characteristic polynomial A(z)(z - c3) - B(z)(c1 z + c2); it is set to
    (z - p)^2 z with p = exp(-2 h), the double pole of eq. 53 sampled at h, plus a dead-beat
    pole; c0 = D(1) / B(1) gives unit static gain. The closed loop r -> y is then
    c0 z B(z) / ((z - p)^2 z), close to eq. 53 sampled (same poles and gain).
    """
    a1, a2, b1, b2 = (float(v) for v in arx)
    p = math.exp(-ATTITUDE_MODEL.wn * ATTITUDE_MODEL.zeta * h)
    # D(z) = (z - p)^2 z = z^3 + d2 z^2 + d1 z + d0
    d2, d1, d0 = -2.0 * p, p * p, 0.0
    # unknowns (c1, c2, c3); coefficient equations of z^2, z^1, z^0
    M = np.array([[-b1, 0.0, -1.0],
                  [-b2, -b1, a1],
                  [0.0, -b2, a2]])
    rhs = np.array([d2 + a1, d1 + a2, d0])
    c1, c2, c3 = np.linalg.solve(M, rhs)
    c0 = (1.0 + d2 + d1 + d0) / (b1 + b2)
    return np.array([c0, c1, c2, c3])


@njit(cache=True)
def _ctrl_loop_jac(pW1, pb1, pW2, pb2, px_min, px_max, py_min, py_max,
                   theta, n_hidden, cx_min, cx_max, cy_min, cy_max,
                   r, ym, u_lim, sq_lam, want_jac, res, jac):
    """Residuals of the controller (flat parameters ``theta``) closed around the plant net.

    res (2 n - 1,): rows 0 .. n-2 are y_hat(k+1) - y_m(k+1); rows n-1 .. 2n-2 are
    sq_lam (u(k) - u(k-1)), k = 0 .. n-1. If ``want_jac``, ``jac`` (2 n - 1, P) receives
    d res / d theta by forward-mode (real-time recurrent) sensitivities through the loop:
    S_u(k) = clip'(k) [du/dtheta|direct + du/dy S_y(k) + du/dy_prev S_y(k-1)
    + du/du_prev S_u(k-1)] and S_y(k+1) = sum over the plant inputs of df/dx_i times their
    sensitivities. A clipped u has zero sensitivity.
    """
    Hc = n_hidden
    P = theta.size
    i1 = Hc * 4
    i2 = i1 + Hc
    i3 = i2 + Hc
    Hp = pW1.shape[0]
    n = r.size
    sy = np.zeros(P)
    sy_prev = np.zeros(P)
    su = np.zeros(P)
    su_prev = np.zeros(P)
    sy_next = np.zeros(P)
    hc = np.empty(Hc)
    xc = np.empty(4)
    xn = np.empty(4)
    sx = np.empty(4)
    dudx = np.empty(4)
    xp = np.empty(4)
    dfdx = np.empty(4)
    gy = 0.5 * (cy_max[0] - cy_min[0])
    gp = 0.5 * (py_max[0] - py_min[0])
    for i in range(4):
        sx[i] = 2.0 / (cx_max[i] - cx_min[i])
    y = 0.0
    y_prev = 0.0
    u_prev = 0.0
    for k in range(n):
        xc[0] = r[k]
        xc[1] = y
        xc[2] = y_prev
        xc[3] = u_prev
        for i in range(4):
            xn[i] = sx[i] * (xc[i] - cx_min[i]) - 1.0
        on = theta[i3]
        for j in range(Hc):
            a = theta[i1 + j]
            for i in range(4):
                a += theta[j * 4 + i] * xn[i]
            hc[j] = math.tanh(a)
            on += theta[i2 + j] * hc[j]
        uk = (on + 1.0) * gy + cy_min[0]
        sat = False
        if uk > u_lim:
            uk = u_lim
            sat = True
        elif uk < -u_lim:
            uk = -u_lim
            sat = True
        if want_jac:
            if sat:
                for q in range(P):
                    su[q] = 0.0
            else:
                for i in range(4):
                    dudx[i] = 0.0
                for j in range(Hc):
                    g = theta[i2 + j] * (1.0 - hc[j] * hc[j])
                    for i in range(4):
                        dudx[i] += g * theta[j * 4 + i]
                for i in range(4):
                    dudx[i] *= gy * sx[i]
                for q in range(P):
                    su[q] = dudx[1] * sy[q] + dudx[2] * sy_prev[q] + dudx[3] * su_prev[q]
                for j in range(Hc):
                    g = gy * theta[i2 + j] * (1.0 - hc[j] * hc[j])
                    for i in range(4):
                        su[j * 4 + i] += g * xn[i]
                    su[i1 + j] += g
                    su[i2 + j] += gy * hc[j]
                su[i3] += gy
            row = n - 1 + k
            for q in range(P):
                jac[row, q] = sq_lam * (su[q] - su_prev[q])
        res[n - 1 + k] = sq_lam * (uk - u_prev)
        y_next = 0.0
        if k + 1 < n:
            xp[0] = y
            xp[1] = y_prev
            xp[2] = uk
            xp[3] = u_prev
            on = pb2[0]
            for i in range(4):
                dfdx[i] = 0.0
            for j in range(Hp):
                a = pb1[j]
                for i in range(4):
                    a += pW1[j, i] * (2.0 * (xp[i] - px_min[i]) / (px_max[i] - px_min[i]) - 1.0)
                hj = math.tanh(a)
                on += pW2[0, j] * hj
                g = pW2[0, j] * (1.0 - hj * hj)
                for i in range(4):
                    dfdx[i] += g * pW1[j, i]
            y_next = (on + 1.0) * gp + py_min[0]
            res[k] = y_next - ym[k + 1]
            if want_jac:
                for i in range(4):
                    dfdx[i] *= gp * 2.0 / (px_max[i] - px_min[i])
                for q in range(P):
                    sy_next[q] = (dfdx[0] * sy[q] + dfdx[1] * sy_prev[q] + dfdx[2] * su[q]
                                  + dfdx[3] * su_prev[q])
                    jac[k, q] = sy_next[q]
                for q in range(P):
                    sy_prev[q] = sy[q]
                    sy[q] = sy_next[q]
        if want_jac:
            for q in range(P):
                su_prev[q] = su[q]
        y_prev = y
        y = y_next
        u_prev = uk


class _LoopProblem:
    """Residuals and analytic Jacobian of the controller loop for ``least_squares``."""

    def __init__(self, plant_net: FFNN, like: FFNN, r, ym, u_lim: float, lam_du: float):
        self.plant = plant_net.arrays()
        self.like = like
        self.r = r
        self.ym = ym
        self.u_lim = float(u_lim)
        self.sq_lam = math.sqrt(lam_du)
        m = 2 * r.size - 1
        self.res = np.empty(m)
        self.jac = np.empty((m, like.n_params))

    def _run(self, theta, want_jac):
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        lk = self.like
        _ctrl_loop_jac(*self.plant, theta, lk.n_hidden, lk.x_min, lk.x_max, lk.y_min, lk.y_max,
                       self.r, self.ym, self.u_lim, self.sq_lam, want_jac, self.res, self.jac)

    def fun(self, theta):
        self._run(theta, False)
        return self.res.copy()

    def jacobian(self, theta):
        self._run(theta, True)
        return self.jac.copy()

    def cost(self, theta) -> float:
        self._run(theta, False)
        return 0.5 * float(self.res @ self.res)


def _linear_residuals(c, plant_arrays, r, ym, zero, u_lim, y, ua, ul):
    _linear_model_loop(*plant_arrays, np.ascontiguousarray(c), r, zero, u_lim, y, ua, ul)
    return y[1:] - ym[1:]


def train_controller(plant_net: FFNN, r, seed, arx, u_lim: float = U_LIM,
                     lam_du: float = LAM_DU, init_epochs: int = 300,
                     max_nfev: int = CTRL_MAX_NFEV, progress=None) -> tuple[FFNN, dict]:
    """Controller network trained through the FROZEN plant-model network: (net, info).

    ``r`` (n,) is the training reference sequence; ``arx`` = [a1, a2, b1, b2] a linear model
    of the identification data (:func:`arx_fit`); ``seed`` int or Generator.

    1. Linear model-matching law: :func:`linear_init_law` on ``arx`` (pole placement), then
       its four gains refined by ``least_squares`` on the same cost as step 3 (without the
       u penalty) with the law closed around the plant-model network.
    2. That law is closed around the plant-model network on r with a seeded dither
       (|d| <= 0.05 N m, held 1-5 samples) on the applied input, so the states spread, and
       ``train_lm`` (10 hidden, 70/15/15, early stopping, <= ``init_epochs`` epochs) fits the
       net to its data [r(k), y(k), y(k-1), u(k-1)] -> u_law(k).
    3. ``least_squares`` ("lm", i.e. MINPACK, at most ``max_nfev`` evaluations; "trf" does
       the same work but its dense SVD in multithreaded BLAS ran 10-20x slower when the two
       cores were shared with other jobs) refines all the net's
       parameters on the recurrent loop controller -> clip -> plant model fed back on itself
       over the whole r: residuals y_hat(k+1) - y_m(k+1) and sqrt(lam_du) (u(k) - u(k-1)),
       exact Jacobian by forward sensitivities (:func:`_ctrl_loop_jac`). The plant net is
       never changed.
    """
    _check_nets(plant_net, plant_net)
    r = _as_seq(r)
    g = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    ym = reference_output(r)
    n = r.size
    pa = plant_net.arrays()
    u_lim = float(u_lim)
    y = np.empty(n)
    ua = np.empty(n)
    ul = np.empty(n)
    c_pp = linear_init_law(arx)
    lin_args = (pa, r, ym, np.zeros(n), u_lim, y, ua, ul)
    e_pp = _linear_residuals(c_pp, *lin_args)
    t0 = time.perf_counter()
    lin = least_squares(_linear_residuals, c_pp, args=lin_args, method="lm")
    c = lin.x
    e_lin = _linear_residuals(c, *lin_args)
    rm_pp, rm_lin = _rmse(np.append(0.0, e_pp), 0.0), _rmse(np.append(0.0, e_lin), 0.0)
    _say(progress, f"linear law: tracking RMSE (plant model) {rm_pp:.3g} by pole placement, "
                   f"{rm_lin:.3g} refined ({time.perf_counter() - t0:.1f} s)")

    d = _dither(n, g, 0.05)
    _linear_model_loop(*pa, c, r, d, u_lim, y, ua, ul)
    X = np.stack([r, y, np.concatenate([[0.0], y[:-1]]), np.concatenate([[0.0], ua[:-1]])],
                 axis=1)
    t0 = time.perf_counter()
    init_net, init_rec = train_lm(X, ul, n_hidden=N_HIDDEN, seed=g, max_epochs=init_epochs)
    prob = _LoopProblem(plant_net, init_net, r, ym, u_lim, lam_du)
    theta0 = pack_params(init_net)
    cost0 = prob.cost(theta0)
    _say(progress, f"controller net fitted to the linear law: MSE {init_rec.best_test_mse:.3g} "
                   f"(test), loop cost {cost0:.4g} ({time.perf_counter() - t0:.1f} s)")

    t0 = time.perf_counter()
    sol = least_squares(prob.fun, theta0, jac=prob.jacobian, method="lm", x_scale="jac",
                        max_nfev=max_nfev)
    theta = sol.x
    if prob.cost(theta) > cost0:  # never worse than the start
        theta = theta0
    ctrl = unpack_params(theta, init_net)
    y_hat, _, u = simulate_model(plant_net, ctrl, r, u_lim)
    cost = prob.cost(theta)
    _say(progress, f"controller refined through the plant model: cost {cost0:.4g} -> "
                   f"{cost:.4g}, {sol.nfev} evaluations ({time.perf_counter() - t0:.1f} s)")
    info = {
        "arx": [float(v) for v in arx],
        "linear_law_pole_placement": [float(v) for v in c_pp],
        "linear_law": [float(v) for v in c],
        "linear_rmse_model": rm_lin,
        "init_fit_test_mse": float(init_rec.best_test_mse),
        "init_epochs": int(init_rec.n_epochs),
        "cost_init": cost0, "cost": cost, "nfev": int(sol.nfev), "njev": int(sol.njev or 0),
        "status": int(sol.status), "message": str(sol.message), "lam_du": float(lam_du),
        "train_rmse_model": _rmse(y_hat, ym),
        "train_y_hat": y_hat, "train_u": u,
    }
    return ctrl, info


# --------------------------------------------------------------------------------------------
# One axis, all axes
# --------------------------------------------------------------------------------------------


def _rng(seed: int, axis: int, stream: int) -> np.random.Generator:
    """Independent, reproducible streams: (seed, axis, stream) -> Generator."""
    return np.random.default_rng([int(seed), int(axis), int(stream)])


# stream numbers of _rng
_S_PLANT_DATA, _S_PLANT_LM, _S_CTRL_REF, _S_CTRL_TRAIN, _S_TEST_REF = range(5)


def train_axis(axis: int, params: QuadrotorParams, seed: int, progress=None, *,
               plant_epochs: int = PLANT_EPOCHS, init_epochs: int = 300,
               max_nfev: int = CTRL_MAX_NFEV,
               lam_du: float = LAM_DU) -> tuple[FFNN, FFNN, dict]:
    """Train the RNN-STR pair of one axis (0, 1, 2 = q1, q2, q3): (plant_net, ctrl_net, report).

    Deterministic for (axis, params, seed, options) on one machine and BLAS thread count.
    ``seed`` is a non-negative int; each random stream (identification data, plant split and
    initial weights, controller references, controller training, test references) is
    ``numpy.random.default_rng([seed, axis, stream])``. ``progress`` is None or a callable
    taking one line of text. The keyword options reduce the effort (tests); the defaults
    are the documented training.

    Data: ``N_PLANT`` identification samples (:func:`plant_data`); ``N_CTRL`` training
    references, levels uniform in [-1, 1] held 1-4 s, a quarter of them full swings to the
    opposite extreme (``REF_P_EXTREME``; without them the largest steps of a fresh sequence
    were outside the training set and its RMSE up to 5.6x the training one); the test
    sequence is ``N_CTRL`` samples of plain uniform levels held 1-4 s from its own stream.

    ``report`` holds scalars (see :func:`report_summary`) and, under ``"figures"``, arrays
    for the paper's figures 7-9 (one-step plant prediction vs target with the train/val/test
    indices) and 10 (reference, reference-model output and plant-model output on the
    controller-training sequence), plus the same on a fresh random-reference test sequence
    with the controller closed around the true discretised eq. 27.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    J, ca = axis_constants(axis, params)
    name = AXIS_NAMES[axis]
    say = (lambda m: progress(f"[{name}] {m}")) if progress is not None else None
    t_start = time.perf_counter()

    u_id, y_id = plant_data(axis, params, _rng(seed, axis, _S_PLANT_DATA))
    plant_net, rec, X, T = train_plant(u_id, y_id, _rng(seed, axis, _S_PLANT_LM), plant_epochs)
    t_plant = time.perf_counter() - t_start
    _say(say, f"plant model: {rec.n_epochs} epochs ({rec.stop_reason}), MSE train "
              f"{rec.best_train_mse:.3g} val {rec.best_val_mse:.3g} test {rec.best_test_mse:.3g} "
              f"({t_plant:.1f} s)")
    arx = arx_fit(u_id, y_id)

    t0 = time.perf_counter()
    r_train = random_reference(N_CTRL, _rng(seed, axis, _S_CTRL_REF),
                               p_extreme=REF_P_EXTREME)
    ctrl_net, info = train_controller(plant_net, r_train, _rng(seed, axis, _S_CTRL_TRAIN), arx,
                                      lam_du=lam_du, init_epochs=init_epochs,
                                      max_nfev=max_nfev, progress=say)
    t_ctrl = time.perf_counter() - t0

    r_test = random_reference(N_CTRL, _rng(seed, axis, _S_TEST_REF))
    y_hat_t, ym_t, u_hat_t = simulate_model(plant_net, ctrl_net, r_test)
    y_true, _, u_true = evaluate_true(ctrl_net, axis, params, r_test)
    ad, bd = plant_discrete(axis, params)
    y_lin = np.empty(r_test.size)
    u_lin = np.empty(r_test.size)
    _linear_true_loop(ad, bd, np.asarray(info["linear_law"]), r_test, U_LIM, y_lin, u_lin)
    pred = forward(plant_net, X)[:, 0]
    ym_train = reference_output(r_train)
    t_total = time.perf_counter() - t_start
    report = {
        "axis": int(axis), "name": name, "J": float(J), "Ca": float(ca), "h": H,
        "u_lim": U_LIM, "seed": int(seed),
        "n_plant_samples": int(u_id.size), "n_plant_regressors": int(X.shape[0]),
        "n_plant_train": int(rec.train_ind.size), "n_plant_val": int(rec.val_ind.size),
        "n_plant_test": int(rec.test_ind.size),
        "plant_u_range": [float(u_id.min()), float(u_id.max())],
        "plant_y_range": [float(y_id.min()), float(y_id.max())],
        "plant_train_mse": rec.best_train_mse, "plant_val_mse": rec.best_val_mse,
        "plant_test_mse": rec.best_test_mse, "plant_epochs": rec.n_epochs,
        "plant_best_epoch": int(rec.best_epoch), "plant_stop_reason": rec.stop_reason,
        "n_ctrl_samples": int(r_train.size), "n_test_samples": int(r_test.size),
        "ctrl_cost_init": info["cost_init"], "ctrl_cost": info["cost"],
        "ctrl_nfev": info["nfev"], "ctrl_status": info["status"],
        "ctrl_train_rmse_model": info["train_rmse_model"],
        "arx": info["arx"], "linear_law": info["linear_law"],
        "linear_law_pole_placement": info["linear_law_pole_placement"],
        "linear_rmse_model": info["linear_rmse_model"],
        "test_rmse_model": _rmse(y_hat_t, ym_t), "test_rmse_true": _rmse(y_true, ym_t),
        "test_rmse_zero": _rmse(0.0, ym_t), "test_rmse_linear_true": _rmse(y_lin, ym_t),
        "test_u_max_true": float(np.max(np.abs(u_true))),
        "lam_du": float(lam_du),
        "time_plant_s": t_plant, "time_ctrl_s": t_ctrl, "time_total_s": t_total,
        "figures": {
            "plant": {  # figures 7-9 (index sets pick train / validation / test)
                "t": H * np.arange(1, X.shape[0] + 1), "u": X[:, 2].copy(),
                "target": T[:, 0].copy(), "prediction": pred,
                "train_ind": rec.train_ind, "val_ind": rec.val_ind, "test_ind": rec.test_ind,
                "mse_train": rec.train_mse, "mse_val": rec.val_mse, "mse_test": rec.test_mse,
            },
            "tracking_train": {  # figure 10: plant model in the loop, training references
                "t": H * np.arange(r_train.size), "r": r_train, "y_m": ym_train,
                "y_hat": info["train_y_hat"], "u": info["train_u"],
            },
            "tracking_test": {  # fresh references; plant model and true eq. 27 in the loop
                "t": H * np.arange(r_test.size), "r": r_test, "y_m": ym_t,
                "y_hat": y_hat_t, "u_hat": u_hat_t, "y_true": y_true, "u_true": u_true,
            },
        },
    }
    _say(say, f"tracking RMSE vs eq. 53 on test references: plant model "
              f"{report['test_rmse_model']:.3g}, true eq. 27 {report['test_rmse_true']:.3g} "
              f"(u = 0: {report['test_rmse_zero']:.3g}); total {t_total:.1f} s")
    return plant_net, ctrl_net, report


def train_all(params: QuadrotorParams, seed: int, progress=None,
              **options) -> list[tuple[FFNN, FFNN, dict]]:
    """:func:`train_axis` for q1, q2, q3: a list, indexed by axis, of (plant, ctrl, report)."""
    return [train_axis(axis, params, seed, progress, **options) for axis in range(3)]


def report_summary(report: dict) -> dict:
    """The JSON-ready scalars of a :func:`train_axis` report (everything but the figures)."""
    return {k: v for k, v in report.items() if k != "figures"}
