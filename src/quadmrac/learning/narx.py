"""NARX helpers for a :class:`~quadmrac.control.networks.FFNN`: regressors, closed-loop runs.

A NARX model predicts y(k+1) from past outputs and inputs (the RNN-STR plant models of
section III-D use ny = nu = 2). :func:`narx_regressors` builds the series-parallel (open-loop)
training data, :func:`narx_simulate` runs the parallel (closed-loop) model on its own
predictions.
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit
from ..control.networks import FFNN, ffnn_forward_one


def _narx_check(u, y, nu, ny):
    if int(nu) != nu or int(ny) != ny or nu < 1 or ny < 1:
        raise ValueError(f"nu and ny must be integers >= 1, got {nu}, {ny}")
    u = np.asarray(u, dtype=np.float64)
    if u.ndim != 1:
        raise ValueError(f"u must be 1-D, got shape {u.shape}")
    if y is not None:
        y = np.asarray(y, dtype=np.float64)
        if y.shape != u.shape:
            raise ValueError(f"u and y must have the same 1-D shape, got {u.shape}, {y.shape}")
    return u, y, int(nu), int(ny)


def narx_regressors(u, y, nu: int, ny: int) -> tuple[np.ndarray, np.ndarray]:
    """Series-parallel (open-loop) NARX data from measured u (N,), y (N,).

    With k0 = max(nu, ny) - 1, for k = k0, ..., N - 2, row k - k0 is::

        X[k - k0] = [y(k), y(k-1), ..., y(k-ny+1), u(k), u(k-1), ..., u(k-nu+1)]  (ny + nu)
        T[k - k0] = [y(k+1)]                                                        (1,)

    so X has shape (N - k0 - 1, ny + nu) and T (N - k0 - 1, 1). (MATLAB's ``narxnet`` with
    delays 1:nu and 1:ny predicting y(k) is the same model shifted by one step.)
    """
    u, y, nu, ny = _narx_check(u, y, nu, ny)
    k0 = max(nu, ny) - 1
    N = u.size
    M = N - k0 - 1
    if M < 1:
        raise ValueError(f"need more than max(nu, ny) = {k0 + 1} samples, got {N}")
    k = np.arange(k0, N - 1)
    cols = [y[k - d] for d in range(ny)] + [u[k - d] for d in range(nu)]
    return np.stack(cols, axis=1), y[k + 1][:, None].copy()


@njit(cache=True)
def _narx_sim_kernel(W1, b1, W2, b2, x_min, x_max, y_min, y_max, u, y, nu, ny, k0):
    reg = np.empty(ny + nu)
    out = np.empty(1)
    for k in range(k0, u.size - 1):
        for d in range(ny):
            reg[d] = y[k - d]
        for d in range(nu):
            reg[ny + d] = u[k - d]
        ffnn_forward_one(W1, b1, W2, b2, x_min, x_max, y_min, y_max, reg, out)
        y[k + 1] = out[0]


def narx_simulate(net: FFNN, u, y0, nu: int, ny: int) -> np.ndarray:
    """Closed-loop (parallel) simulation: the net's own predictions are fed back.

    ``y0`` gives the first max(nu, ny) outputs y(0), ..., y(k0) (a scalar if nu = ny = 1);
    returns y (N,) with y[:k0+1] = y0 and y(k+1) = net([y(k..k-ny+1), u(k..k-nu+1)]) with
    the layout of :func:`narx_regressors`.
    """
    u, _, nu, ny = _narx_check(u, None, nu, ny)
    if net.n_in != nu + ny or net.n_out != 1:
        raise ValueError(f"net has {net.n_in} inputs and {net.n_out} outputs; NARX with "
                         f"nu={nu}, ny={ny} needs {nu + ny} inputs and 1 output")
    k0 = max(nu, ny) - 1
    y0 = np.atleast_1d(np.asarray(y0, dtype=np.float64))
    if y0.shape != (k0 + 1,):
        raise ValueError(f"y0 must hold max(nu, ny) = {k0 + 1} initial outputs, got shape {y0.shape}")
    if u.size < k0 + 1:
        raise ValueError(f"u must have at least {k0 + 1} samples, got {u.size}")
    y = np.empty(u.size)
    y[:k0 + 1] = y0
    _narx_sim_kernel(*net.arrays(), np.ascontiguousarray(u), y, nu, ny, k0)
    return y
