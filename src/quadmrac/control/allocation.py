"""The prioritising allocation: roll/pitch first, collective adjusted, yaw last.

Eq. 18 (:func:`quadmrac.model.plant.rotor_speeds_from_controls`) inverts the rotor map
U = M W^2 and clips every rotor on its own: a demand outside the rotors' range loses thrust
and moments in no particular order (a 0.5 m step asks for five times the pitch moment the
rotors can make; two rotors drop to 0 and the vehicle loses its thrust, docs/paper-map.md,
"A known limit"). This allocation solves the same problem in priority order, as PX4's
mixer does (ControlAllocationSequentialDesaturation with roll/pitch airmode):

1. **Roll and pitch** [U2, U3]: exact if a collective no larger than the demand can carry
   them: in squared rotor speed (a_i = U_i / (4 b l), a1 = U1 / (4 b)) |a2| + |a3| <=
   W_max^2 / 2 (some collective can) and max(|a2|, |a3|) <= a1 (the demanded one can, with
   yaw free); else the closest (least-squares) moment pair in that polygon (the dominant axis
   keeps what it can).
2. **Collective** U1: the demand, lowered if the rotors at the top need room for roll and
   pitch; **never raised** (PX4's default, airmode off: raising it to make room for moments
   pumps the vehicle upward while the attitude saturates; measured on a 0.5 m step, where
   the tuned lqr then climbed 6 m). The diagonal rotor pairs (1, 3) and (2, 4) sit at
   p -+ (a2 + a3) and q -+ (a2 - a3) with p, q the collective minus / plus the yaw
   (a1 -+ a4): yaw is free at this step, so the collective's range is that of (p + q) / 2
   with both pairs in range.
3. **Yaw** U4: the demand, clipped to the interval the first three leave.

Each step is the exact least-squares optimum of its channel given the channels before it
(four rotors, four channels), so the result is lexicographically optimal in that order
(tests/test_allocation.py compares it with scipy.optimize.lsq_linear). A demand the rotors can
make is allocated exactly as eq. 18 does (the same arithmetic, bit for bit). The allocation
returns the achieved U = M W^2 of the returned speeds (out of ground effect, as eq. 18's U).
Non-finite demands fall back to eq. 18 (NaN radicands stop the rotor).

Which stacks use it is carried by the law that reaches the rotors (``OUT_MOMENTS_PRIORITISED``
in :mod:`quadmrac.control.law`): the tuned profile and its zoo; the paper profile keeps eq. 18.
"""

from __future__ import annotations

import numpy as np

from ..numba_cache import njit
from ..model.params import P_B, P_D, P_L, P_WMAX, QuadrotorParams
from .law import OUT_MOMENTS_PRIORITISED, OUT_ROTORS
from ..model.plant import controls_from_rotor_speeds, kernel, rotor_speeds_from_controls


@njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return lo if v < lo else min(v, hi)


@njit(cache=True)
def roll_pitch_projection(x, y, rho, b):
    """The point of {|x| + |y| <= rho, |x| <= b, |y| <= b} (0 <= b <= rho) closest to (x, y).
    By symmetry in the first quadrant: the point itself, or the nearest of its projections on
    the boundary's three pieces (x = b, the diamond's edge x + y = rho, y = b)."""
    X, Y = abs(x), abs(y)
    if X <= b and Y <= b and X + Y <= rho:
        return x, y
    t1 = min(b, rho - b)
    # x = b, y in [0, t1]; y = b, x in [0, t1]
    bx, by = b, _clip(Y, 0.0, t1)
    best = (X - bx) ** 2 + (Y - by) ** 2
    cx, cy = _clip(X, 0.0, t1), b
    dist = (X - cx) ** 2 + (Y - cy) ** 2
    if dist < best:
        bx, by, best = cx, cy, dist
    if b > 0.5 * rho:  # the diamond's edge from (b, rho - b) to (rho - b, b)
        cx = _clip(X - 0.5 * (X + Y - rho), rho - b, b)
        cy = rho - cx
        dist = (X - cx) ** 2 + (Y - cy) ** 2
        if dist < best:
            bx, by = cx, cy
    return (bx if x >= 0.0 else -bx), (by if y >= 0.0 else -by)


@kernel
def allocate_prioritised(u, p, w_out, u_out):
    """Rotor speeds (``w_out``, in [0, W_max]) for the demand ``u`` = [U1, U2, U3, U4] in the
    order roll/pitch, collective, yaw, and the achieved [U1..U4] (``u_out``). Returns True when
    the demand was made exactly (no channel changed beyond round-off), False when limited."""
    b, l, d, wmax = p[P_B], p[P_L], p[P_D], p[P_WMAX]
    smax = wmax * wmax
    a1 = u[0] / (4.0 * b)
    a2 = u[1] / (4.0 * b * l)
    a3 = u[2] / (4.0 * b * l)
    a4 = u[3] / (4.0 * d)
    s0 = a1 + a2 + a3 - a4
    s1 = a1 - a2 + a3 + a4
    s2 = a1 - a2 - a3 - a4
    s3 = a1 + a2 - a3 + a4
    inside = (s0 >= 0.0 and s1 >= 0.0 and s2 >= 0.0 and s3 >= 0.0 and s0 <= smax
              and s1 <= smax and s2 <= smax and s3 <= smax)
    finite = np.isfinite(a1) and np.isfinite(a2) and np.isfinite(a3) and np.isfinite(a4)
    if inside or not finite:  # eq. 18 as it is (NaN and inf: its clipping)
        rotor_speeds_from_controls(u, p, w_out)
        controls_from_rotor_speeds(w_out, p, u_out)
        return inside
    # 1. roll/pitch: the L2-closest (a2, a3) in the polygon |a2| + |a3| <= smax / 2 (some
    # collective carries them), max(|a2|, |a3|) <= a1 (that collective is not above the demand)
    a2, a3 = roll_pitch_projection(a2, a3, 0.5 * smax, min(max(a1, 0.0), 0.5 * smax))
    # the rotors pair up: 1, 3 at p -+ (a2 + a3) and 2, 4 at q -+ (a2 - a3), with p = a1 - a4,
    # q = a1 + a4; each pair must fit in [0, smax]: p in [sp, smax - sp], q in [sq, smax - sq]
    sp, sq = abs(a2 + a3), abs(a2 - a3)
    # 2. collective a1 = (p + q) / 2 (yaw free: it comes last): lowered if the top needs it,
    # never raised (max(|a2|, |a3|) = (sp + sq) / 2 <= a1 by step 1)
    a1 = max(min(a1, smax - 0.5 * (sp + sq)), 0.5 * (sp + sq))
    # 3. yaw a4 = (q - p) / 2 within what the collective leaves
    lo = max(a1 - (smax - sp), sq - a1)
    hi = min(a1 - sp, (smax - sq) - a1)
    if hi < lo:  # round-off only
        lo = hi = 0.5 * (lo + hi)
    a4 = _clip(a4, lo, hi)
    r0 = a1 + a2 + a3
    r1 = a1 - a2 + a3
    r2 = a1 - a2 - a3
    r3 = a1 + a2 - a3
    s = (r0 - a4, r1 + a4, r2 - a4, r3 + a4)
    for i in range(4):
        w_out[i] = np.sqrt(_clip(s[i], 0.0, smax))
    controls_from_rotor_speeds(w_out, p, u_out)
    return False


def allocate(u, params: QuadrotorParams | None = None):
    """(rotor speeds, achieved U) of :func:`allocate_prioritised` for a demand ``u`` (4)."""
    p = (params or QuadrotorParams()).to_array()
    w, ua = np.empty(4), np.empty(4)
    allocate_prioritised(np.ascontiguousarray(u, dtype=float), p, w, ua)
    return w, ua


@kernel
def allocate_into(last, u, w, p, back):
    """The loop's allocation step for the law that reaches the rotors (its ``output``
    ``last``): rotor speeds ``w`` from the demand ``u`` by eq. 18 (OUT_MOMENTS) or by
    :func:`allocate_prioritised` (OUT_MOMENTS_PRIORITISED); for a rotor-speed law
    (OUT_ROTORS) ``u`` becomes what its speeds make. ``back`` (5, the command vector's
    ``CMD_UACH:CMD_WIDTH``) receives the achieved [U1..U4] and 1.0 if the demand was not made
    (a rotor clipped), else 0.0 (a rotor-speed law limits itself: 0.0)."""
    if last == OUT_ROTORS:
        controls_from_rotor_speeds(w, p, u)
        for i in range(4):
            back[i] = u[i]
        back[4] = 0.0
    elif last == OUT_MOMENTS_PRIORITISED:
        back[4] = 0.0 if allocate_prioritised(u, p, w, back) else 1.0
    else:
        rotor_speeds_from_controls(u, p, w)
        controls_from_rotor_speeds(w, p, back)
        made = True
        for i in range(4):
            if not abs(back[i] - u[i]) <= 1e-9 * (1.0 + abs(u[i])):
                made = False
        back[4] = 0.0 if made else 1.0
