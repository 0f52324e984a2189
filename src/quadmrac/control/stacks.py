"""Controller stacks: the table of named stacks and the compiled dispatchers of the loop.

A stack is a position-level law and, when that law outputs a thrust and a desired attitude
(``OUT_ATTITUDE``), an attitude-level law; the cascade of the paper is

    position law (x, y, z) -> conversion (eq. 44-52) -> U1, q_d
    attitude law (q1, q2, q3) -> [U2, U3, U4] = J G(q)^-1 J^-1 V -> allocation (eq. 18)

Each law is a module behind the contract of :mod:`quadmrac.control.law`. The flight loop calls
:func:`position_tick` / :func:`attitude_tick` and :func:`position_log` / :func:`attitude_log`
with a :class:`~quadmrac.control.law.Law`; they branch on its integer id. A law that is not in
this table (a user's own, see ``docs/laws.md``) flies through a loop specialised for it
(:mod:`quadmrac.sim.loop`), with no edit here.
"""

from __future__ import annotations

from dataclasses import dataclass

from numba import njit

from . import lqr, mrac, nnmrac, rnnstr
from .law import OUT_ATTITUDE, LawSpec


@dataclass(frozen=True)
class Stack:
    """A named pair of laws. ``attitude`` is None when ``position`` outputs moments or rotor
    speeds itself."""

    name: str
    position: LawSpec
    attitude: LawSpec | None = None
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.position, LawSpec):
            raise TypeError(f"stack '{self.name}': position must be a LawSpec, got {self.position!r}")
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
        """Whether both laws are dispatched by this module's compiled dispatchers."""
        return all(BUILTIN_LAWS.get(law.id) is law.tick for law in self.laws)


_TABLE = (
    Stack("lqr", lqr.POSITION, lqr.ATTITUDE,
          "LQR position and attitude laws (eq. 56-69), Q = I, R = 1"),
    Stack("mrac", mrac.POSITION, mrac.ATTITUDE,
          "conventional MRAC (eq. 31-41) on x, y, z and q1, q2, q3, LQR k_x"),
    Stack("nnmrac-offline", nnmrac.OFFLINE, rnnstr.ATTITUDE,
          "FFNN-MRAC position (offline-trained, frozen) + RNN-STR attitude"),
    Stack("nnmrac-online", nnmrac.ONLINE, rnnstr.ATTITUDE,
          "FFNN-MRAC position updated online (eq. 54-55) + RNN-STR attitude"),
    # ablations (not in the paper's matrix): which half of a neural stack makes the difference
    Stack("nnmrac-online+mrac-att", nnmrac.ONLINE, mrac.ATTITUDE,
          "ablation: online FFNN-MRAC position + MRAC attitude"),
    Stack("mrac+rnnstr-att", mrac.POSITION, rnnstr.ATTITUDE,
          "ablation: MRAC position + RNN-STR attitude"),
)
STACKS = {s.name: s for s in _TABLE}

# id -> tick of every law the dispatchers below know (ids are unique per tick function)
BUILTIN_LAWS = {}
for _s in _TABLE:
    for _law in _s.laws:
        if BUILTIN_LAWS.setdefault(_law.id, _law.tick) is not _law.tick:
            raise RuntimeError(f"law id {_law.id} is used by two different ticks")


class UnknownControllerError(ValueError):
    pass


def get_stack(controller) -> Stack:
    """The :class:`Stack` named ``controller`` (or ``controller`` itself if it is a Stack)."""
    if isinstance(controller, Stack):
        return controller
    if controller not in STACKS:
        raise UnknownControllerError(
            f"unknown controller '{controller}': allowed are {', '.join(STACKS)}")
    return STACKS[controller]


# ----- the compiled dispatchers: one branch per law id -----------------------------------------
@njit(cache=True)
def position_tick(law, x, ref, out):
    if law.id == 0:
        lqr.position_tick(law, x, ref, out)
    elif law.id == 1:
        mrac.position_tick(law, x, ref, out)
    elif law.id == 2:
        nnmrac.position_tick(law, x, ref, out)


@njit(cache=True)
def attitude_tick(law, x, cmd, out):
    if law.id == 10:
        lqr.attitude_tick(law, x, cmd, out)
    elif law.id == 11:
        mrac.attitude_tick(law, x, cmd, out)
    elif law.id == 12:
        rnnstr.attitude_tick(law, x, cmd, out)


@njit(cache=True)
def position_log(law, row):
    if law.id == 0:
        mrac.log_reference(law, row)
    elif law.id == 1:
        mrac.log_levels(law, row)
    elif law.id == 2:
        nnmrac.log_into(law, row)


@njit(cache=True)
def attitude_log(law, row):
    if law.id == 10 or law.id == 12:
        mrac.log_reference(law, row)
    elif law.id == 11:
        mrac.log_levels(law, row)
