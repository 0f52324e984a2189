"""The recurrent-loop cost of the RNN-STR controller training and its exact Jacobian.

:func:`quadmrac.learning.rnnstr_training.train_controller` refines the controller network
with ``scipy.optimize.least_squares`` on the loop controller -> clip -> plant-model network fed
back on itself over the whole training reference sequence (see that module's doc): residuals
y_hat(k+1) - y_m(k+1) and sqrt(lam_du) (u(k) - u(k-1)). :class:`_LoopProblem` gives those
residuals and their Jacobian w.r.t. the controller's flat parameters, computed by forward
(real-time recurrent) sensitivities in the compiled :func:`_ctrl_loop_jac`;
:func:`_linear_residuals` is the same tracking residual for the linear initial law.
"""

from __future__ import annotations

import math

import numpy as np

from ..numba_cache import njit
from ..control.networks import FFNN
from .rnnstr_data import _linear_model_loop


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
