"""Rate- and acceleration-limited prefilter of the position reference (tuned profile, issue 18
item 3; docs/paper-map.md, "A known limit").

The tuned position laws act on the reference sample (p_d, v_d, a_d) of the path. A raw jump of
p_d (a step, a start off the path) asks for a force the rotors cannot make; a slowly growing
tracking error (drag the model does not know) does not. The prefilter acts on the first only:
it keeps the reference the laws see, p_f = p_d + d, v_f = v_d + d', a_f = a_d + d'', where the
offset d from the path obeys

    d'' = sat_A(k_v (sat_V(-k d) - d')),        k_v = 4 k,

sat_V / sat_A: the vector scaled onto the ball of radius v_max / a_max when longer. The offset
is born when the path jumps (p_d jumps by D, p_f does not, so d jumps by -D) and dies out at a
velocity of at most v_max and an acceleration of at most a_max relative to the path; a smooth
path leaves d at 0, so p_f = p_d (to round-off) and its feed-forward is the path's own. The
plant's error never enters: the filter is open loop, and the laws act on all of p_f - x.

Inside both limits the offset is linear, d'' = -4 k^2 d - 4 k d', critically damped with
wn = 2 k (d(t) = (d0 + (d0' + wn d0) t) e^{-wn t}; no overshoot from rest). Out of the
velocity limit it comes back on the critically damped curve that starts at speed k |d| =
wn |d| / 2 (no overshoot; peak deceleration wn v_max / e): with k <= e a_max / (2 v_max)
the deceleration is never limited, so a step never overshoots (tests/control/test_prefilter.py).

Discretisation at the law's tick h: in the linear region the offset advances with the exact
transition matrix Phi = expm([[0, 1], [-wn^2, -2 wn]] h) (the same for every axis); outside it
with the limited acceleration held over the tick. The path itself advances by its Taylor
series to the jerk, so that the filter's absolute state p_f, v_f follows the path between the
ticks.

Entry (issue 18). A filter started at the vehicle's state (the start flag) on a path that
already moves, or away from it, enters it with its limits scaled by the cfg's entry factor
(>= 1): the offset the start leaves is born of no jump of the path, and following it slowly
costs position error for as long as the path moves away (v0^2 / (2 a) of it at most), where a
step only takes longer. The entry ends at the first tick whose offset is inside the linear
region of the unscaled limits, where both dynamics are the same (no switch is felt); later
jumps of the path get the unscaled limits.

Lead (issue 18). The acceleration of the filtered sample is the path's taken ``lead`` [s]
ahead per axis, a_f = a_d + lead j_d + d'' (control/tuned.py: the attitude loop's lag on x
and y; none on z, whose force is the collective's and goes through no attitude loop).

Layout. cfg block at ``C_PF`` (levels.py), ``N_PF_CFG`` values: [v_max, a_max, k, k_v,
Phi (4, row major), start flag, entry factor, lead (3)]; v_max = 0: no prefilter and no lead
(the paper's cfg, and the tuned laws before issue 18). State: the law's last
``N_PF_STATE`` values, [p_f (3), v_f (3), phase] (phase 0: not started, 1: on, 2: entering);
work: the law's last ``N_PF_WORK`` values, the filtered sample the law reads in place of
``ref`` (REF_WIDTH) and scratch (9).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from ..numba_cache import njit
from .law import REF_A, REF_J, REF_P, REF_V, REF_WIDTH
from .levels import C_H, C_PF, N_PF_CFG

N_PF_STATE = 7
N_PF_WORK = REF_WIDTH + 9
VEL_GAIN_RATIO = 4.0  # k_v / k: critically damped linear region


START, ENTRY, LEAD = 8, 9, 10  # offsets in the cfg block


def cfg_block(h: float, v_max: float, a_max: float, k: float, from_vehicle: bool = False,
              entry: float = 1.0, lead=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The prefilter's cfg block at tick h; v_max = 0 (or less): off (zeros).
    ``from_vehicle``: start at the vehicle's state, not at the path's; ``entry``: the factor
    on both limits until the start's offset is inside the linear region; ``lead`` [s]: per
    axis, how far ahead the path's acceleration is taken."""
    if not v_max > 0.0:
        return np.zeros(N_PF_CFG)
    if not (a_max > 0.0 and k > 0.0 and h > 0.0):
        raise ValueError(f"prefilter: a_max, k and h must be > 0, got {a_max!r}, {k!r}, {h!r}")
    if not entry >= 1.0:
        raise ValueError(f"prefilter: entry must be >= 1 (a factor on the limits), got {entry!r}")
    lead = np.asarray(lead, dtype=float)
    if lead.shape != (3,) or not np.all(lead >= 0.0):
        raise ValueError(f"prefilter: lead must be three times >= 0 [s], got {lead!r}")
    k_v = VEL_GAIN_RATIO * k
    a = np.array([[0.0, 1.0], [-k_v * k, -k_v]])
    return np.r_[v_max, a_max, k, k_v, expm(a * h).ravel(), 1.0 if from_vehicle else 0.0,
                 entry, lead]


def state_block() -> np.ndarray:
    """The prefilter's state at build time (not started: the first tick starts it)."""
    return np.zeros(N_PF_STATE)


@njit(cache=True)
def on(cfg) -> bool:
    """Whether a position law's cfg asks for the prefilter."""
    return cfg[C_PF] > 0.0


@njit(cache=True, inline="always")
def _scale_onto(n2, limit):
    """1, or the factor that scales a vector of squared length n2 onto length ``limit``."""
    if n2 <= limit * limit:
        return 1.0
    return limit / math.sqrt(n2)


@njit(cache=True)
def offset_acceleration(cfg, d, dv, a, scale):
    """d'' of the offset (d, d') into ``a`` (3) with both limits times ``scale``; returns
    whether both limits were inactive (the linear region)."""
    v_max, a_max = scale * cfg[C_PF], scale * cfg[C_PF + 1]
    k, k_v = cfg[C_PF + 2], cfg[C_PF + 3]
    n2 = 0.0
    for i in range(3):
        n2 += (k * d[i]) ** 2
    sv = _scale_onto(n2, v_max)
    m2 = 0.0
    for i in range(3):
        a[i] = k_v * (-sv * k * d[i] - dv[i])
        m2 += a[i] * a[i]
    sa = _scale_onto(m2, a_max)
    for i in range(3):
        a[i] *= sa
    return sv == 1.0 and sa == 1.0


@njit(cache=True)
def step(cfg, pst, x, ref, h, wk):
    """One tick: the filtered sample into ``wk[:REF_WIDTH]`` (``ref`` with p, v, a replaced;
    returned), then the state ``pst`` ([p_f, v_f, phase]) advanced to the next tick
    (``wk``: N_PF_WORK). A filter not started starts at the path (d = 0: the laws see the
    path's first sample as it is) or, with the cfg's start flag, at the vehicle's position
    and velocity ``x[:6]`` (a start off the path, or at rest on a moving path, is then a jump
    too, entered with the limits times the entry factor)."""
    rf = wk[:REF_WIDTH]
    d = wk[REF_WIDTH:REF_WIDTH + 3]
    dv = wk[REF_WIDTH + 3:REF_WIDTH + 6]
    a = wk[REF_WIDTH + 6:REF_WIDTH + 9]
    for j in range(REF_WIDTH):
        rf[j] = ref[j]
    if pst[6] == 0.0:
        vehicle = cfg[C_PF + START] != 0.0
        for i in range(3):
            pst[i] = x[i] if vehicle else ref[REF_P + i]
            pst[3 + i] = x[3 + i] if vehicle else ref[REF_V + i]
        pst[6] = 2.0 if vehicle and cfg[C_PF + ENTRY] > 1.0 else 1.0
    for i in range(3):
        d[i] = pst[i] - ref[REF_P + i]
        dv[i] = pst[3 + i] - ref[REF_V + i]
    linear = offset_acceleration(cfg, d, dv, a, 1.0)
    if pst[6] == 2.0:
        if linear:
            pst[6] = 1.0  # the entry is over: the same dynamics from here on
        else:
            linear = offset_acceleration(cfg, d, dv, a, cfg[C_PF + ENTRY])
    f = C_PF + 4
    ld = C_PF + LEAD
    for i in range(3):
        rf[REF_P + i] = pst[i]
        rf[REF_V + i] = pst[3 + i]
        rf[REF_A + i] = ref[REF_A + i] + cfg[ld + i] * ref[REF_J + i] + a[i]
        if linear:
            dn = cfg[f] * d[i] + cfg[f + 1] * dv[i]
            dvn = cfg[f + 2] * d[i] + cfg[f + 3] * dv[i]
        else:
            dn = d[i] + h * dv[i] + 0.5 * h * h * a[i]
            dvn = dv[i] + h * a[i]
        ad, jd = ref[REF_A + i], ref[REF_J + i]
        pst[i] = ref[REF_P + i] + h * (ref[REF_V + i] + h * (0.5 * ad + h * jd / 6.0)) + dn
        pst[3 + i] = ref[REF_V + i] + h * (ad + 0.5 * h * jd) + dvn
    return rf


@njit(cache=True)
def reference(law, x, ref):
    """The sample a position law acts on: ``ref`` itself without the prefilter, else the
    filtered sample (in the law's last N_PF_WORK work values; its state's last N_PF_STATE
    values advanced by the law's tick, the first axis' ``C_H``)."""
    if not on(law.cfg):
        return ref
    st, w = law.state, law.work
    return step(law.cfg, st[st.shape[0] - N_PF_STATE:], x, ref, law.cfg[C_H],
                w[w.shape[0] - N_PF_WORK:])
