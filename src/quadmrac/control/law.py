"""The contract every control law follows, and the vectors the flight loop hands to laws.

A law is one module that owns its configuration, state and memory as flat float arrays of any
width, and describes itself with a :class:`LawSpec`:

- ``build(params, dt, x0, networks) -> Law``: the arrays for one flight (``dt``: the law's own
  tick period, ``x0``: the initial plant state, ``networks``: the dict of
  :func:`quadmrac.control.weights.load_weights` or None);
- ``tick(law, x, ref, out)``, compiled: one update at the law's rate. ``x`` is the plant state
  (13), ``ref`` what the level above hands down (the reference sample :data:`REF_WIDTH` for a
  position-level law; the command vector :data:`CMD_WIDTH` for an attitude-level law), ``out``
  the command vector it writes;
- ``log_names`` and a compiled ``log_into(law, row)`` writing ``len(log_names)`` values. Names
  ``ref_x, ref_y, ref_z`` (position) and ``ref_q1, ref_q2, ref_q3`` (attitude) are the law's
  reference-model outputs at its last tick; the FlightLog shows them as ``pos_ref`` / ``q_ref``;
  every other name is an adaptive or internal quantity (FlightLog ``adaptive``).

A law declares what it outputs (``output``):

- :data:`OUT_ATTITUDE`: ``out[0]`` = collective thrust U1 [N], ``out[1:5]`` = desired
  quaternion q_d, ``out[5:8]`` = desired body rates [rad/s] (0 if the law has none). An
  attitude law follows.
- :data:`OUT_MOMENTS`: ``out[0:4]`` = [U1, U2, U3, U4] (thrust and body moments); allocation
  (eq. 18, each rotor clipped on its own) follows.
- :data:`OUT_MOMENTS_PRIORITISED`: the same, and the prioritising allocation follows
  (:mod:`quadmrac.control.allocation`: roll/pitch first, collective adjusted, yaw last). The
  law that reaches the rotors chooses the allocation: the tuned profile's laws declare this
  one, the paper profile's keep eq. 18.
- :data:`OUT_ROTORS`: ``out[0:4]`` = the four rotor speeds [rad/s], applied as they are.

**The achieved U.** After every allocation the loop writes what the rotors make of the demand,
[U1, U2, U3, U4] = M W^2 of the allocated speeds (nominal parameters, out of ground effect,
before rotor faults), into ``CMD_UACH:CMD_UACH + 4`` of the position law's command vector
(the vector it writes as ``out`` and the attitude law reads as ``cmd``), and into
``CMD_LIMITED`` 1 if the allocation could not make the demand, else 0
(:func:`quadmrac.control.allocation.allocate_into`; called by the flight loop and by
:func:`quadmrac.sim.step.allocate` for the gym and RotorPy). A law reads there, at its next tick,
what its last command became (pseudo-control hedging, anti-windup); it never writes these
slots. A caller with a shorter command vector (``out.shape[0] < CMD_WIDTH``)
hands no achieved U back: laws check the width.

The loop sees :class:`Law` values only: one loop flies every stack and calls its two laws'
own tick and log functions by address (:func:`quadmrac.sim.loop.call_table`); ``docs/laws.md``
has the recipe of a new law.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

# the reference sample handed to position-level laws (one row of the flight's reference table)
REF_P, REF_V, REF_A, REF_J = 0, 3, 6, 9  # position, velocity, acceleration, jerk (3 each)
REF_YAW, REF_YAW_RATE, REF_YAW_ACC = 12, 13, 14
REF_WIDTH = 15

# the command vector a law writes
CMD_U1, CMD_QD, CMD_WD = 0, 1, 5
CMD_UACH = 8  # (4) the achieved [U1..U4] of the last allocation, written by the loop
CMD_LIMITED = 12  # 1 if that allocation could not make the demand (0: made, to round-off)
CMD_WIDTH = 13

OUT_ATTITUDE, OUT_MOMENTS, OUT_ROTORS, OUT_MOMENTS_PRIORITISED = 0, 1, 2, 3
OUTPUT_NAMES = {OUT_ATTITUDE: "thrust + desired attitude", OUT_MOMENTS: "thrust + body moments",
                OUT_ROTORS: "rotor speeds",
                OUT_MOMENTS_PRIORITISED: "thrust + body moments, prioritising allocation"}


def gives_moments(output: int) -> bool:
    """Whether a law with this ``output`` writes [U1..U4] for an allocation to follow."""
    return output == OUT_MOMENTS or output == OUT_MOMENTS_PRIORITISED


class Law(NamedTuple):
    """One law's arrays for one flight (a batch stacks them along a leading axis).

    ``cfg`` is read-only by convention (gains, discretised models, nominal parameters),
    ``state`` changes in flight (reference models, adaptive parameters, online weights,
    memories), ``work`` is scratch space (so that a tick allocates nothing), ``icfg`` holds
    integers (sizes, offsets, flags)."""

    id: int
    output: int
    cfg: np.ndarray
    icfg: np.ndarray
    state: np.ndarray
    work: np.ndarray


def make_law(law_id: int, output: int, cfg, state, work_size: int = 0, icfg=()) -> Law:
    """A :class:`Law` with contiguous float64 / int64 arrays (never empty: Numba needs a shape)."""
    def f(a):
        a = np.ascontiguousarray(a, dtype=float).ravel()
        return a if a.size else np.zeros(1)

    ic = np.ascontiguousarray(icfg, dtype=np.int64).ravel()
    return Law(int(law_id), int(output), f(cfg), ic if ic.size else np.zeros(1, np.int64),
               f(state), np.zeros(max(int(work_size), 1)))


@dataclass(frozen=True)
class LawSpec:
    """What a law module exports (see the module docstring).

    ``period``: None to run at the scenario's rate for its level, or a function of the
    networks dict returning the law's own tick period [s] (RNN-STR runs at its networks'
    sample time). ``neural``: whether ``build`` needs the trained networks. ``robust``: None
    for a law without adaptive parameters, or ``robust(law, r) -> Law``, the law with the
    robust modification ``r`` (:class:`quadmrac.control.robust.Robust`) in its cfg."""

    name: str
    id: int
    output: int
    build: Callable
    tick: Callable
    log_names: tuple = ()
    log_into: Callable | None = None
    description: str = ""
    neural: bool = False
    period: Callable | None = field(default=None, compare=False)
    robust: Callable | None = field(default=None, compare=False)


def axis_names(prefix_axes, names) -> tuple:
    """('x_kr', 'x_th_sdot', ..., 'z_th_1') for axes ('x', 'y', 'z') and names (kr, ...)."""
    return tuple(f"{a}_{n}" for a in prefix_axes for n in names)
