"""The ``tuned`` profile: the paper's architecture, designed to track (issue 10).

Same cascade as the paper (reference model -> adaptive position law -> conversion -> attitude
law -> allocation); what changes is every number the paper left slow or mismatched. The
derivations (docs/paper-map.md, "The tuned profile"):

1. **Shaped reference input.** The eq. 38 model driven by the raw path lags it (0.99 m RMS on
   the helix). Driving it with r = p_d + (2 zeta / wn) v_d + a_d / wn^2 makes the path itself a
   solution of the model (x_m'' + 2 zeta wn x_m' + wn^2 x_m = wn^2 r holds for x_m = p_d), so
   perfect model following is perfect tracking.
2. **Bandwidth separation.** Position model wn_p = 6 rad/s, zeta 0.9 (a 1 N force at 3 rad/s
   then moves a PD loop by about 5 cm: |wn^2 - w^2 + 2 j zeta wn w| = 42 s^-2, F/m = 2.14);
   attitude model wn_a = 40 rad/s, zeta 0.9: 6.7 x the position bandwidth, 15.7 x below the
   200 Hz attitude rate's Nyquist frequency (628 rad/s).
3. **Gains matched to the reference models.** Per translational axis m s'' = u - Cd s': the
   law u = k1 (r - s) - k2 s' equals the model for k1 = m wn^2, k2 = 2 zeta wn m - Cd. Per
   attitude axis (eq. 27) q'' = V / (2 J) - (Ca / J) q': k1 = 2 J wn^2, k2 = 2 (2 zeta wn J - Ca).
   The adaptive parameters then start at their ideal nominal values (0) and adapt only to
   what really differs.
4. **Tilt limit from the thrust margin**: the vertical thrust must hold the weight with the
   total at most ``THRUST_FRACTION`` of the rotors' maximum (eq. 18 at rated speed, 13.07 N):
   cos(tilt) >= m g / (0.8 U1_max) gives 64 deg for Table 1, capped at ``MAX_TILT_DEG`` = 60.
5. **Adaptation sized to the scenarios.** Bounds: the matched case doubles J (k_r up to
   +1.5 k1 on attitude) and grows Cd to 13 Cd0 over the 124 s survey (theta_sdot down to
   -12 Cd0 = -2.4 N s/m); the unmatched cases add 1 N per axis (theta_1 up to 3 N with margin).
6. **Reference prefilter** (issue 18; control/prefilter.py): the position laws act on the path
   with its jumps followed at <= ``PREFILTER_V_MAX`` and <= ``PREFILTER_A_MAX`` relative to it
   (a raw step otherwise asks for a 60 deg tilt and 5x the moments the rotors make); a smooth
   path passes unchanged and the tracking error is never limited. 2 m/s^2 by measurement:
   3 m/s^2 still saturates the tuned RNN-STR attitude on a 0.5 m step (docs/paper-map.md).
   It starts at the vehicle's state (``PREFILTER_FROM_VEHICLE``): the helix starts at rest
   under a path already moving at 1.41 m/s, and entered from rest it asks for a bounded
   acceleration instead of the whole thrust budget at a 57 deg tilt. That entry is not a jump
   of the path, and following it slowly costs position error for as long as the path moves
   away (v0^2 / (2 a) at most), where a step only takes longer: it gets both limits times
   :func:`prefilter_entry`, up to ``PREFILTER_ENTRY_FRACTION`` of the vehicle's horizontal
   acceleration at its tilt limit (:func:`lateral_acceleration`), until its offset is inside
   the unscaled limits' linear region (control/prefilter.py, "Entry").
7. **Attitude-lag lead** (issue 18): the force the position law asks for arrives through the
   attitude loop, which follows q_d about ``ATTITUDE_LAG_S`` = 2 zeta_a / wn_a = 45 ms late
   (the 40 rad/s model's low-frequency lag, the same for every vehicle: the attitude gains
   are matched to its inertia; measured 42-47 ms on RotorPy's Hummingbird as on Table 1's
   vehicle); the feed-forward m a_d is taken that far ahead, m (a_d + tau j_d): the
   prefilter's sample carries a_d + tau j_d (:func:`lead`, control/prefilter.py), so r
   gains tau j_d / wn_p^2. The vertical force is the collective's, which goes through no
   attitude loop: z has no lead (``THRUST_LAG_S`` = 0; with 45 ms on z too, RotorPy's
   min-snap, which climbs and sinks, lost 0.08 cm). The reference model's output then leads
   the path by tau j_d / wn_p^2 (1.2 mm on the helix) and the vehicle, a lag behind it,
   flies on the path (so the logged model-following error, ``rmse_model_following_m``,
   carries that lead). Every tuned position law that reads the prefilter's sample gets it:
   mrac, nnmrac-offline / online, nnmrac-lyap through r, lqr through its feed-forward
   m a_d + Cd v_d (helical 0.141 -> 0.054 cm, main 0.123 -> 0.032 cm; docs/rotorpy.md).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import levels, prefilter
from .reference import ReferenceModel

POSITION_MODEL = ReferenceModel(wn=6.0, zeta=0.9)
ATTITUDE_MODEL = ReferenceModel(wn=40.0, zeta=0.9)
THRUST_FRACTION = 0.8
MAX_TILT_DEG = 60.0
# the position reference's prefilter (control/prefilter.py): the offset from the path that a
# jump of the path leaves dies out at <= PREFILTER_V_MAX [m/s] and <= PREFILTER_A_MAX [m/s^2]
# relative to the path; PREFILTER_GAIN k [1/s] (linear region critically damped at 2 k rad/s;
# k <= e a_max / (2 v_max) keeps a step from overshooting); v_max 0: no prefilter
PREFILTER_V_MAX = 1.0
PREFILTER_A_MAX = 2.0
PREFILTER_GAIN = 2.0
PREFILTER_FROM_VEHICLE = True  # start at the vehicle's state (True) or at the path's
# the entry from the vehicle's state asks for up to this fraction of the vehicle's horizontal
# acceleration (lateral_acceleration) relative to the path (item 6): 5.1 m/s^2 on Table 1
# (0.5 measured too much for the RNN-STR stacks on payload-30 helical, 0.4 not)
PREFILTER_ENTRY_FRACTION = 0.3
# the attitude loop's low-frequency lag [s]: 2 zeta / wn of its reference model (item 7);
# the collective's (z) goes through no attitude loop: no lead
ATTITUDE_LAG_S = 2.0 * ATTITUDE_MODEL.zeta / ATTITUDE_MODEL.wn
THRUST_LAG_S = 0.0

# adaptation rates and projection bounds (units of levels.MracGains)
POSITION_GAINS = levels.MracGains(20.0, (20.0, 200.0), (-1.0, 20.0), (3.0, 3.0))
ATTITUDE_GAINS_FACTOR = 1.5  # k_r bounds [-0.5 k1, 1.5 k1] on attitude


def position_gain(params, axis: int) -> tuple[float, float]:
    wn, z = POSITION_MODEL.wn, POSITION_MODEL.zeta
    cd = (params.Cdx, params.Cdy, params.Cdz)[axis]
    return params.m * wn * wn, 2.0 * z * wn * params.m - cd


def attitude_gain(params, axis: int) -> tuple[float, float]:
    wn, z = ATTITUDE_MODEL.wn, ATTITUDE_MODEL.zeta
    j = (params.Jxx, params.Jyy, params.Jzz)[axis]
    ca = (params.Cap, params.Caq, params.Car)[axis]
    return 2.0 * j * wn * wn, 2.0 * (2.0 * z * wn * j - ca)


def max_tilt_rad(params) -> float:
    """Largest tilt at which THRUST_FRACTION of the maximum thrust still holds the weight."""
    c = params.m * params.g / (THRUST_FRACTION * float(params.max_control[0]))
    return math.radians(min(MAX_TILT_DEG, math.degrees(math.acos(min(c, 1.0)))))


def thrust_budget(params) -> float:
    """The total thrust [N] the conversion may ask for (thrust first,
    conversion.convert_thrust_first): THRUST_FRACTION of the rotors' maximum, the same margin
    the tilt limit keeps for the moments."""
    return THRUST_FRACTION * float(params.max_control[0])


def lateral_acceleration(params) -> float:
    """The largest horizontal acceleration [m/s^2] with the weight held: g tan(max tilt)
    (below the MAX_TILT_DEG cap the tilt limit is where the thrust budget just holds the
    weight, and this is sqrt((budget / m)^2 - g^2)); 17.0 m/s^2 for Table 1 and the
    Hummingbird (both at the 60 deg cap)."""
    return params.g * math.tan(max_tilt_rad(params))


def prefilter_entry(params) -> float:
    """The prefilter's entry factor: its limits scaled so that the entry asks for
    PREFILTER_ENTRY_FRACTION of :func:`lateral_acceleration` (at least the unscaled ones)."""
    return max(1.0, PREFILTER_ENTRY_FRACTION * lateral_acceleration(params) / PREFILTER_A_MAX)


def lead() -> tuple[float, float, float]:
    """The feed-forward's lead [s] per axis (x, y: the attitude loop's lag; z: the thrust's)."""
    return ATTITUDE_LAG_S, ATTITUDE_LAG_S, THRUST_LAG_S


def attitude_gains(params, axis: int) -> levels.MracGains:
    k1, k2 = attitude_gain(params, axis)
    return levels.MracGains(2000.0, (20.0, 20.0), (-0.5 * k1, ATTITUDE_GAINS_FACTOR * k1),
                          (abs(k2) + 0.5, 0.2))


@lru_cache(maxsize=64)
def _level(params, h: float, level: str) -> np.ndarray:
    if level == "position":
        parts = [levels.axis_config(position_gain(params, i), POSITION_MODEL, POSITION_GAINS, h)
                 for i in range(3)]
    else:
        parts = [levels.axis_config(attitude_gain(params, i), ATTITUDE_MODEL,
                                  attitude_gains(params, i), h) for i in range(3)]
    cfg = np.concatenate(parts)
    cfg.flags.writeable = False
    return cfg


def shaping(h: float, lag: float = 0.0) -> tuple[float, float, float]:
    """Coefficients (c_v, c_a, c_j) of r = p_d + c_v v_d + c_a a_d + c_j j_d at a tick.

    The continuous shaping is r = p_d + (2 zeta / wn) v_d + a_d / wn^2. The discretised model
    holds r over the tick (zero-order hold), which lags by half a tick (5 mm at 1 m/s and
    100 Hz); the command is therefore taken half a tick ahead, r(t + h/2) ~ r(t) + h/2 r'(t),
    with r' = v_d + (2 zeta / wn) a_d + j_d / wn^2: that is what the jerk is used for.
    ``lag`` [s] adds the attitude-lag lead lag j_d / wn^2 (item 7; 0: the model follows the
    path itself, as before issue 18's lead)."""
    wn, z = POSITION_MODEL.wn, POSITION_MODEL.zeta
    c_v, c_a = 2.0 * z / wn, 1.0 / (wn * wn)
    return c_v + 0.5 * h, c_a + 0.5 * h * c_v, (0.5 * h + lag) * c_a


def level_cfg(params, h: float, level: str) -> np.ndarray:
    """cfg of a tuned law: three axis configurations, the nominal parameters, and (position)
    [c_v, c_a, c_j, tan(max tilt), thrust budget] for the shaped command (with the
    attitude-lag lead), the tilt limit and thrust first, then the reference prefilter's block (levels.C_PF)."""
    base = [_level(params, float(h), level), params.to_array()]
    if level == "position":
        base.append([*shaping(float(h)), math.tan(max_tilt_rad(params)),
                     thrust_budget(params)])
        base.append(prefilter.cfg_block(float(h), PREFILTER_V_MAX, PREFILTER_A_MAX,
                                        PREFILTER_GAIN, PREFILTER_FROM_VEHICLE,
                                        prefilter_entry(params), lead()))
    return np.concatenate(base)
