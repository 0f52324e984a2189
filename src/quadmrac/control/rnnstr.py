"""RNN-STR attitude law in flight (RNN-based self-tuning regulator): section III-D, eq. 27, 53.

One trained controller network per quaternion axis i = 0, 1, 2 (q1, q2, q3,
``AXIS_NAMES``), a discrete-time law at the sample time ``H`` = 0.05 s::

    u(k) = clip(net([r(k), y(k), y(k-1), u(k-1)]), -u_lim, u_lim)

r(k) is the desired q_i, y(k) and y(k-1) the measured q_i at this and the previous tick,
u(k-1) the previous (clipped) output. u is the axis moment V [N m] of eq. 27 (the quantity
the LQR/MRAC attitude laws output), held until the next tick; u_lim is the weights'
``u_limit``, ``U_LIM`` = 1.1 N m as trained. The net is a
:class:`~quadmrac.learning.networks.FFNN` 4 -> 10 tanh -> 1, passed as the arrays of
``FFNN.arrays()``. :func:`rnnstr_step` (allocation-free form :func:`rnnstr_step_into`) is
called by ``control/stacks.py`` once every ``H`` per axis, with y(k-1) and u(k-1) kept from
the previous tick. The output limit is a clip, in training and flight alike.

How the networks are made (identification data of eq. 27, the NARX plant-model network, the
controller trained through the frozen plant model so that the loop follows eq. 53) is in
:mod:`quadmrac.learning.rnnstr_training`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..learning.networks import ffnn_forward_one

H = 0.05  # sample time [s] (section III-D)
U_LIM = 1.1  # axis moment limit [N m]: 75 % of rated speed in eq. 18 (section III-D)
AXIS_NAMES = ("q1", "q2", "q3")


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
