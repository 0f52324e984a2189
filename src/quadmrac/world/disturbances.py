"""Uncertainties of section IV-C/D: a parameter schedule (matched) and force/torque signals
(unmatched).

Matched uncertainty (section IV-C)
----------------------------------
The paper varies the parameters "with time": J = 2 J0, Cd = (1 + 0.1 t) Cd0 on all three
translational drags, Ca = (1 + 0.01 t) Ca0 on all three rotational drags.
:class:`ParameterSchedule` does exactly that from ``start`` on (before it, nominal values).
Default ``start = 0``: the paper's t is the flight's own time and J = 2 J0 carries no switching
time, so the whole flight flies the changed vehicle. Note what that means at the end of the
two-minute survey: Cd = 13 Cd0 = 2.6 N s/m, i.e. 5.2 N of drag at 2 m/s, more than the weight.

Unmatched disturbances (section IV-D)
-------------------------------------
The paper applies d = sin(3t) (case 1) and d = sin(0.03t) (case 2) as "external disturbances
from the wind" without saying where they enter or in what unit. We read them as a world-frame
force d(t), in newtons, added on x, y and z: wind pushes on the airframe, i.e. on the
translational dynamics, and eq. 23 (the translational channels x, y, z after dynamic
inversion) is where an unknown force is "unmatched" for the position controllers; one newton
is about a fifth of the vehicle's weight (0.468 kg), a clearly visible disturbance. The same
signals can be applied as a body-frame torque instead, on any subset of axes, from a scenario.

A :class:`Disturbance` is a sum of components (:class:`Sine`, :class:`Step`, :class:`Bias`),
each with a target ("force": world frame, N; "torque": body frame, N m) and axes, and a
``signal(t) -> (n,)`` method; the disturbance sums them per target and axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model.params import N_PARAMS, P_CAP, P_CAQ, P_CAR, P_CDX, P_CDY, P_CDZ, P_JXX, P_JYY, P_JZZ

TARGETS = ("force", "torque")
AXES = ("x", "y", "z")
COMPONENT_TYPES = ("sine", "step", "bias")


class DisturbanceError(ValueError):
    """A bad disturbance or schedule setting. ``field`` is its dotted name (relative, e.g.
    ``components[0].axes``), ``reason`` what is allowed."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"field '{field}': {reason}")


def _number(field, value, lo=None, lo_open=False) -> float:
    what = "a finite number" if lo is None else f"a number {'>' if lo_open else '>='} {lo:g}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise DisturbanceError(field, f"must be {what}, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)):
        raise DisturbanceError(field, f"must be {what}, got {value!r}")
    return v


def _times(t) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times, got shape {t.shape}")
    return t


# ----- matched: parameter schedule ----------------------------------------------------------
@dataclass(frozen=True)
class ParameterSchedule:
    """For t >= start: J = inertia_factor J0, Cd = (1 + drag_rate (t - start)) Cd0,
    Ca = (1 + rot_drag_rate (t - start)) Ca0; nominal before ``start``."""

    inertia_factor: float = 2.0
    drag_rate: float = 0.1  # [1/s]
    rot_drag_rate: float = 0.01  # [1/s]
    start: float = 0.0  # [s]

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia_factor",
                           _number("inertia_factor", self.inertia_factor, 0, lo_open=True))
        object.__setattr__(self, "drag_rate", _number("drag_rate", self.drag_rate, 0))
        object.__setattr__(self, "rot_drag_rate", _number("rot_drag_rate", self.rot_drag_rate, 0))
        object.__setattr__(self, "start", _number("start", self.start, 0))

    def factors(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inertia, drag, rotational drag) multipliers at times t, each (n,)."""
        t = _times(t)
        on = t >= self.start
        dt = np.where(on, t - self.start, 0.0)
        return (np.where(on, self.inertia_factor, 1.0), 1.0 + self.drag_rate * dt,
                1.0 + self.rot_drag_rate * dt)

    def params_at(self, p0: np.ndarray, t) -> np.ndarray:
        """The parameter arrays (n, N_PARAMS) at times t (n,), from the nominal array p0."""
        p0 = np.asarray(p0, dtype=float)
        if p0.shape != (N_PARAMS,):
            raise ValueError(f"p0 must have shape ({N_PARAMS},), got {p0.shape}")
        kj, kd, ka = self.factors(t)
        p = np.tile(p0, (kj.size, 1))
        p[:, [P_JXX, P_JYY, P_JZZ]] *= kj[:, None]
        p[:, [P_CDX, P_CDY, P_CDZ]] *= kd[:, None]
        p[:, [P_CAP, P_CAQ, P_CAR]] *= ka[:, None]
        return p

    def as_array(self) -> np.ndarray:
        """[inertia_factor, drag_rate, rot_drag_rate, start], for compiled code."""
        return np.array([self.inertia_factor, self.drag_rate, self.rot_drag_rate, self.start])

    def describe(self) -> dict:
        return {
            "type": "parameter_schedule", "inertia_factor": self.inertia_factor,
            "drag_rate": self.drag_rate, "rot_drag_rate": self.rot_drag_rate,
            "start": self.start,
            "law": "t >= start: J = inertia_factor J0, Cd = (1 + drag_rate (t - start)) Cd0, "
                   "Ca = (1 + rot_drag_rate (t - start)) Ca0",
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ParameterSchedule":
        if not isinstance(d, dict):
            raise DisturbanceError("", f"must be a table, got {d!r}")
        allowed = ("inertia_factor", "drag_rate", "rot_drag_rate", "start")
        for key in d:
            if key not in allowed:
                raise DisturbanceError(key, f"unknown key; allowed keys: {', '.join(allowed)}")
        return cls(**d)


# ----- unmatched: force / torque signals ----------------------------------------------------
def _check_target_axes(self) -> None:
    if self.target not in TARGETS:
        raise DisturbanceError("target", f"must be one of {', '.join(TARGETS)}, "
                               f"got {self.target!r}")
    axes = self.axes
    if isinstance(axes, str) or not isinstance(axes, (list, tuple)) or not axes:
        raise DisturbanceError("axes", f"must be a non-empty list of axis names from "
                               f"{', '.join(AXES)}, got {axes!r}")
    for a in axes:
        if a not in AXES:
            raise DisturbanceError("axes", f"unknown axis {a!r}; allowed: {', '.join(AXES)}")
    if len(set(axes)) != len(axes):
        raise DisturbanceError("axes", f"repeats an axis: {list(axes)!r}")
    object.__setattr__(self, "axes", tuple(axes))


def _fields(self, *names) -> None:
    for name in names:
        object.__setattr__(self, name, _number(name, getattr(self, name)))


@dataclass(frozen=True)
class Sine:
    """amplitude sin(frequency_rad_s t + phase)."""

    amplitude: float = 1.0
    frequency_rad_s: float = 1.0
    phase: float = 0.0
    target: str = "force"
    axes: tuple = AXES

    def __post_init__(self) -> None:
        _fields(self, "amplitude", "frequency_rad_s", "phase")
        _check_target_axes(self)

    def signal(self, t) -> np.ndarray:
        return self.amplitude * np.sin(self.frequency_rad_s * _times(t) + self.phase)

    def describe(self) -> dict:
        return {"type": "sine", "amplitude": self.amplitude,
                "frequency_rad_s": self.frequency_rad_s, "phase": self.phase,
                "target": self.target, "axes": list(self.axes)}


@dataclass(frozen=True)
class Step:
    """0 before ``time``, ``amplitude`` from ``time`` on."""

    amplitude: float = 1.0
    time: float = 0.0
    target: str = "force"
    axes: tuple = AXES

    def __post_init__(self) -> None:
        _fields(self, "amplitude", "time")
        _check_target_axes(self)

    def signal(self, t) -> np.ndarray:
        t = _times(t)
        return np.where(t >= self.time, self.amplitude, 0.0)

    def describe(self) -> dict:
        return {"type": "step", "amplitude": self.amplitude, "time": self.time,
                "target": self.target, "axes": list(self.axes)}


@dataclass(frozen=True)
class Bias:
    """A constant ``value``."""

    value: float = 0.0
    target: str = "force"
    axes: tuple = AXES

    def __post_init__(self) -> None:
        _fields(self, "value")
        _check_target_axes(self)

    def signal(self, t) -> np.ndarray:
        return np.full(_times(t).size, self.value)

    def describe(self) -> dict:
        return {"type": "bias", "value": self.value, "target": self.target,
                "axes": list(self.axes)}


_COMPONENTS = {"sine": Sine, "step": Step, "bias": Bias}
COMPONENT_KEYS = {
    "sine": ("type", "amplitude", "frequency_rad_s", "phase", "target", "axes"),
    "step": ("type", "amplitude", "time", "target", "axes"),
    "bias": ("type", "value", "target", "axes"),
}


class Disturbance:
    """A sum of force (world frame, N) and torque (body frame, N m) components."""

    def __init__(self, components) -> None:
        self.components = tuple(components)
        for i, c in enumerate(self.components):
            if not isinstance(c, (Sine, Step, Bias)):
                raise DisturbanceError(f"components[{i}]", f"must be a Sine, Step or Bias, "
                                       f"got {c!r}")

    def _sum(self, target: str, t) -> np.ndarray:
        t = _times(t)
        out = np.zeros((t.size, 3))
        for c in self.components:
            if c.target == target:
                v = c.signal(t)
                for a in c.axes:
                    out[:, AXES.index(a)] += v
        return out

    def force(self, t) -> np.ndarray:
        """World-frame force [N], (n, 3)."""
        return self._sum("force", t)

    def torque(self, t) -> np.ndarray:
        """Body-frame torque [N m], (n, 3)."""
        return self._sum("torque", t)

    def describe(self) -> dict:
        return {"type": "disturbance", "components": [c.describe() for c in self.components]}

    def __repr__(self) -> str:
        return f"Disturbance({list(self.components)!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Disturbance) and self.components == other.components

    def __hash__(self) -> int:
        return hash(self.components)

    @classmethod
    def from_dict(cls, d: dict) -> "Disturbance":
        """From the TOML form ``{"components": [{"type": "sine", "amplitude": 1.0, ...}]}``.
        Errors are :class:`DisturbanceError` with the dotted field, e.g.
        ``components[0].axes``."""
        if not isinstance(d, dict):
            raise DisturbanceError("", f"must be a table, got {d!r}")
        for key in d:
            if key != "components":
                raise DisturbanceError(key, "unknown key; allowed keys: components")
        comps = d.get("components", [])
        if not isinstance(comps, list):
            raise DisturbanceError("components", f"must be a list of tables, got {comps!r}")
        built = []
        for i, c in enumerate(comps):
            where = f"components[{i}]"
            if not isinstance(c, dict):
                raise DisturbanceError(where, f"must be a table, got {c!r}")
            kind = c.get("type")
            if kind not in _COMPONENTS:
                raise DisturbanceError(f"{where}.type", f"must be one of "
                                       f"{', '.join(COMPONENT_TYPES)}, got {kind!r}")
            for key in c:
                if key not in COMPONENT_KEYS[kind]:
                    raise DisturbanceError(f"{where}.{key}", f"unknown key for a {kind} "
                                           f"component; allowed keys: "
                                           f"{', '.join(COMPONENT_KEYS[kind])}")
            kwargs = {k: v for k, v in c.items() if k != "type"}
            try:
                built.append(_COMPONENTS[kind](**kwargs))
            except DisturbanceError as e:
                raise DisturbanceError(f"{where}.{e.field}", e.reason) from None
        return cls(built)


def paper_unmatched(case: int, amplitude: float = 1.0) -> Disturbance:
    """Section IV-D: case 1 d = sin(3t), case 2 d = sin(0.03t), a force [N] on x, y, z."""
    freq = {1: 3.0, 2: 0.03}
    if case not in freq:
        raise ValueError(f"case must be 1 or 2, got {case!r}")
    return Disturbance([Sine(amplitude, freq[case], 0.0, "force", AXES)])
