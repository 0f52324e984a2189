"""Controller stacks: the table of named stacks.

A stack is a position-level law and, when that law outputs a thrust and a desired attitude
(``OUT_ATTITUDE``), an attitude-level law; the cascade of the paper is

    position law (x, y, z) -> conversion (eq. 44-52) -> U1, q_d
    attitude law (q1, q2, q3) -> [U2, U3, U4] = J G(q)^-1 J^-1 V -> allocation (eq. 18;
    tuned: the prioritising one, control/allocation.py)

Each law is a module behind the contract of :mod:`quadmrac.control.law`. There is no
dispatcher: every stack (from this table or a user's own, see ``docs/laws.md``) flies through
the one loop, which calls its two laws' own tick and log functions by address
(:func:`quadmrac.sim.loop.call_table`), so a new law needs no edit here beyond its table line.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..profiles import PROFILES
from . import indi, l1, lqr, mrac, nnmrac, nnmrac_lyap, rnnstr, se3
from .law import OUT_ATTITUDE, OUT_MOMENTS_PRIORITISED, LawSpec


@dataclass(frozen=True)
class Stack:
    """A named pair of laws. ``attitude`` is None when ``position`` outputs moments or rotor
    speeds itself."""

    name: str
    position: LawSpec
    attitude: LawSpec | None = None
    description: str = ""
    profile: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.position, LawSpec):
            raise TypeError(f"stack '{self.name}': position must be a LawSpec, got {self.position!r}")
        for law in (self.position, self.attitude):
            if isinstance(law, LawSpec):
                _check_compiled(self.name, law)
        needs = self.position.output == OUT_ATTITUDE
        if needs and not isinstance(self.attitude, LawSpec):
            raise ValueError(f"stack '{self.name}': position law '{self.position.name}' outputs "
                             "a desired attitude, so the stack needs an attitude law")
        if not needs and self.attitude is not None:
            raise ValueError(f"stack '{self.name}': position law '{self.position.name}' outputs "
                             "moments or rotor speeds; it takes no attitude law")

    @property
    def laws(self) -> tuple:
        return (self.position,) if self.attitude is None else (self.position, self.attitude)

    @property
    def neural(self) -> bool:
        return any(law.neural for law in self.laws)

    @property
    def builtin(self) -> bool:
        """Whether both laws are laws of this module's table (shipped with the package)."""
        return all(BUILTIN_LAWS.get(law.id) is law.tick for law in self.laws)


def _check_compiled(stack: str, law: LawSpec) -> None:
    """The runners call a law's tick and log_into by address: both must be Numba-compiled
    (@njit)."""
    from numba.core.dispatcher import Dispatcher

    for what, fn in (("tick", law.tick), ("log_into", law.log_into)):
        if not isinstance(fn, Dispatcher) and (what == "tick" or fn is not None):
            raise TypeError(f"stack '{stack}': law '{law.name}': {what} must be a compiled "
                            f"Numba function (numba.njit), got {fn!r}")


# The field's baseline (not the paper's): RotorPy's SE(3) law with full feedforward; yaw gains
# lowered for this vehicle's yaw authority (0.25 N m at rated speed: with RotorPy's 544 / 46.64
# a 3 deg yaw error saturates the yaw moment and the vehicle flips under sin(3t) N). The same
# law in both profiles (docs/se3.md).
_SE3_GAINS = se3.Se3Gains(kr=(544.0, 544.0, 100.0), kw=(46.64, 46.64, 20.0))
_SE3_TEXT = ("geometric SE(3) tracking (Lee et al. 2010, RotorPy's SE3Control), full "
             "feedforward, yaw gains 100 / 20 for Table 1's yaw authority")
SE3 = se3.spec(_SE3_GAINS, "se3", _SE3_TEXT)

# The allocation (control/allocation.py): the paper profile keeps eq. 18 for every stack, the
# zoo's included (the frozen record); the tuned profile's laws, the zoo's included, declare the
# prioritising allocation (roll/pitch, collective, yaw): OUT_MOMENTS_PRIORITISED, or for INDI,
# which allocates itself, prioritised=True.
_P = OUT_MOMENTS_PRIORITISED
L1_RATE_FILTER = 40.0  # [rad/s], tuned l1 (docs/l1.md, "Sensor noise")
_ZOO = {
    "paper": (("se3", SE3), ("se3-rotorpy", se3.SE3_ROTORPY), ("l1", l1.L1), ("indi", indi.INDI)),
    "tuned": (("se3", se3.spec(_SE3_GAINS, "se3", _SE3_TEXT, output=_P)),
              ("se3-rotorpy", se3.spec(se3.Se3Gains(feedforward="rotorpy"), "se3-rotorpy",
                                       output=_P)),
              # l1's rate feedforward low-passed at 40 rad/s (docs/l1.md, issue 18 item 4)
              ("l1", l1.spec(l1.L1Gains(rate_filter=L1_RATE_FILTER), output=_P)),
              ("indi", indi.spec(prioritised=True))),
}

_TABLE = (
    Stack("lqr", lqr.POSITION, lqr.ATTITUDE,
          "LQR position and attitude laws (eq. 56-69), Q = I, R = 1", "paper"),
    Stack("mrac", mrac.POSITION, mrac.ATTITUDE,
          "conventional MRAC (eq. 31-41) on x, y, z and q1, q2, q3, LQR k_x", "paper"),
    Stack("nnmrac-offline", nnmrac.OFFLINE, rnnstr.ATTITUDE,
          "FFNN-MRAC position (offline-trained, frozen) + RNN-STR attitude", "paper"),
    Stack("nnmrac-online", nnmrac.ONLINE, rnnstr.ATTITUDE_ONLINE,
          "FFNN-MRAC position + RNN-STR attitude, both networks updated online (eq. 54-55)",
          "paper"),
    # ablations (not in the paper's matrix): which half of a neural stack makes the difference
    Stack("nnmrac-online+mrac-att", nnmrac.ONLINE, mrac.ATTITUDE,
          "ablation: online FFNN-MRAC position + MRAC attitude", "paper"),
    Stack("mrac+rnnstr-att", mrac.POSITION, rnnstr.ATTITUDE,
          "ablation: MRAC position + RNN-STR attitude", "paper"),
    Stack("nnmrac-online+frozen-att", nnmrac.ONLINE, rnnstr.ATTITUDE,
          "ablation: online FFNN-MRAC position + RNN-STR attitude with its networks frozen "
          "(nnmrac-online before issue 10 item 6)", "paper"),
    # the tuned profile (control/tuned.py): the same architecture, designed to track
    Stack("lqr", lqr.POSITION_TUNED, lqr.ATTITUDE_TUNED,
          "PD + feedforward position, PD attitude, gains matched to 6 / 40 rad/s", "tuned"),
    Stack("mrac", mrac.POSITION_TUNED, mrac.ATTITUDE_TUNED,
          "MRAC, shaped command, gains matched to 6 / 40 rad/s models, 60 deg tilt", "tuned"),
    Stack("nnmrac-offline", nnmrac.OFFLINE_TUNED, rnnstr.ATTITUDE_TUNED,
          "FFNN-MRAC position (tuned MRAC's parameters, offline-trained, frozen) + RNN-STR "
          "attitude at 200 Hz (docs/neural-tuned.md)", "tuned"),
    Stack("nnmrac-online", nnmrac.ONLINE_TUNED, rnnstr.ATTITUDE_ONLINE_TUNED,
          "FFNN-MRAC position updated online (tuned MRAC laws as teacher) + RNN-STR attitude "
          "at 200 Hz, its networks updated online", "tuned"),
    # ablations of the tuned neural stacks (docs/neural-tuned.md)
    Stack("mrac+rnnstr-att", mrac.POSITION_TUNED, rnnstr.ATTITUDE_TUNED,
          "ablation: tuned MRAC position + tuned RNN-STR attitude", "tuned"),
    Stack("nnmrac-zero", nnmrac.ZERO_TUNED, rnnstr.ATTITUDE_TUNED,
          "ablation: the tuned NN-MRAC law with the network's parameters replaced by 0",
          "tuned"),
    Stack("nnmrac-teacher", nnmrac.TEACHER_TUNED, rnnstr.ATTITUDE_TUNED,
          "ablation: the tuned NN-MRAC law with the teacher's (tuned MRAC laws') parameters",
          "tuned"),
    Stack("nnmrac-lyap", nnmrac_lyap.POSITION_TUNED, mrac.ATTITUDE_TUNED,
          "tuned baseline + single-hidden-layer NN adaptive element, Lyapunov weight laws with "
          "e-modification and projection (Lavretsky & Wise 2013, ch. 12) + tuned MRAC attitude "
          "(docs/nnmrac-lyap.md)", "tuned"),
    Stack("nnmrac-online+mrac-att", nnmrac.ONLINE_TUNED, mrac.ATTITUDE_TUNED,
          "ablation: online FFNN-MRAC position + tuned MRAC attitude", "tuned"),
    Stack("nnmrac-online+frozen-att", nnmrac.ONLINE_TUNED, rnnstr.ATTITUDE_TUNED,
          "ablation: online FFNN-MRAC position + tuned RNN-STR attitude with its networks "
          "frozen", "tuned"),
) + tuple(Stack(name, law, None, law.description, prof) for prof in PROFILES
          for name, law in _ZOO[prof])
STACKS_BY_PROFILE = {prof: {s.name: s for s in _TABLE if s.profile == prof} for prof in PROFILES}
STACKS = STACKS_BY_PROFILE["paper"]

# id -> tick of every law of the table (ids are unique per tick function: the RotorPy adapter
# and the logs name laws by id)
BUILTIN_LAWS = {}
for _s in _TABLE:
    for _law in _s.laws:
        if BUILTIN_LAWS.setdefault(_law.id, _law.tick) is not _law.tick:
            raise RuntimeError(f"law id {_law.id} is used by two different ticks")


class UnknownControllerError(ValueError):
    pass


def get_stack(controller, profile: str = "paper") -> Stack:
    """The :class:`Stack` named ``controller`` in ``profile`` (or ``controller`` itself if it
    is a Stack)."""
    if isinstance(controller, Stack):
        return controller
    if not isinstance(controller, str):
        raise TypeError(f"controller must be a stack name (quadmrac controllers) or a Stack, "
                        f"got {type(controller).__name__} {controller!r:.60}")
    if not isinstance(profile, str):
        raise TypeError(f"profile must be one of {', '.join(PROFILES)}, got "
                        f"{type(profile).__name__} {profile!r:.60}")
    if profile not in STACKS_BY_PROFILE:
        raise UnknownControllerError(
            f"unknown profile '{profile}': allowed are {', '.join(PROFILES)}")
    table = STACKS_BY_PROFILE[profile]
    if controller not in table:
        everywhere = sorted({s.name for s in _TABLE})
        if controller in everywhere:
            have = [p for p in PROFILES if controller in STACKS_BY_PROFILE[p]]
            raise UnknownControllerError(
                f"controller '{controller}' has no '{profile}' profile yet (it has: "
                f"{', '.join(have)}); in '{profile}' allowed are {', '.join(table)}")
        raise UnknownControllerError(
            f"unknown controller '{controller}': allowed are {', '.join(everywhere)}")
    return table[controller]
