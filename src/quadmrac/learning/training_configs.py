"""The training configurations of each profile's networks (``quadmrac train --profile``).

``paper``: the paper's RNN-STR (H = 0.05 s, eq. 53, references +-1;
:data:`quadmrac.learning.rnnstr_data.PAPER`). ``tuned`` (docs/neural-tuned.md): the tuned
loop's attitude rate and reference model (control/tuned.py), and references of the size the
tuned flights command (quaternion components from a few thousandths to 0.35, many small
steps; the paper's +-1 references left the networks badly wrong at small amplitudes).
"""

from __future__ import annotations

from ..control import tuned
from ..profiles import PROFILES
from .rnnstr_data import PAPER, RnnstrConfig

TUNED_ATTITUDE_RATE_HZ = 200.0  # the scenarios' attitude_rate_hz
# Output clip [N m]: above the rated roll/pitch moment (eq. 18: U2max = 1.47 N m) so that, as
# for the tuned MRAC (whose V is not clipped), the allocation limits the moments; the paper's
# 1.1 N m clip made the helix start (a 0.24 quaternion error at t = 0) a limit cycle (2.8 m).
TUNED_U_LIM = 2.0

TUNED = RnnstrConfig(
    name="tuned", h=1.0 / TUNED_ATTITUDE_RATE_HZ, model=tuned.ATTITUDE_MODEL, u_lim=TUNED_U_LIM,
    exc_kp=10.0, exc_r=0.6, exc_r_hold=(0.05, 0.5), exc_dither=0.6, exc_dither_hold=(1, 5),
    exc_guard=0.65, n_plant=5000,
    ref_kind="multiscale", ref_range=0.55, ref_small=0.002, ref_step=0.06, ref_hold=(0.01, 0.15),
    ref_p_jump=0.0, ref_p_toward=0.8, n_ctrl=4000)

ATTITUDE = dict(zip(PROFILES, (PAPER, TUNED)))


def attitude_config(profile: str) -> RnnstrConfig:
    if profile not in ATTITUDE:
        raise ValueError(f"unknown profile '{profile}': allowed are {', '.join(PROFILES)}")
    return ATTITUDE[profile]
