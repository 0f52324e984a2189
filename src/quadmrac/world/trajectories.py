"""Desired trajectories: helical (section IV-A), survey (the "main trajectory", IV-B), hover, step.

Every trajectory samples a whole time array at once and returns a :class:`TrajectorySample`
of world-frame position, velocity, acceleration and jerk (z up) and the desired yaw, yaw rate
and yaw acceleration, all analytic; :meth:`TrajectorySample.table` lays them out as the rows
the control laws read. Outside its natural duration a bounded trajectory holds its first /
last point at rest.

The survey (aerial photography) trajectory
------------------------------------------
The paper fixes only the altitude (9 m), the speed (2 m/s) and the lateral overlap (20 %).
The rest is ours, chosen so the whole flight lasts about two minutes, and configurable:

* camera horizontal field of view ``fov_deg = 60``: footprint width ``w = 2 h tan(FOV/2)``
  = 10.39 m at 9 m; line spacing ``(1 - overlap) w`` = 8.31 m;
* a field of ``field_length x field_width = 40 m x 25 m`` with one corner at the take-off point
  (the origin); the lines run along x over the field's full length and are centred across its
  width, with as few lines as cover it (every point within ``w / 2`` of a line): 3 lines;
* take-off: vertical climb from the ground (z = 0, through the ground-effect region) to the
  altitude, a minimum-jerk quintic whose peak vertical speed is ``takeoff_speed = 2`` m/s
  (the paper's one quadrotor speed; 8.4 s, peak 0.73 m/s^2); then a hop to the first line.
  Landing is the same climb in reverse, after the return to the point above the origin;
* lines, the hops between lines and the return are straight rest-to-rest moves with a
  quintic-smoothstep speed ramp 0 -> ``speed`` over ``ramp_time = 2`` s, a cruise at
  ``speed``, and the mirror ramp down (peak acceleration 1.875 speed / ramp_time =
  1.9 m/s^2, about 11 deg of tilt). A move shorter than ``speed * ramp_time`` uses the two
  ramps only, at a lower peak speed. A plain minimum-jerk move at the same peak speed would
  take 1.875 D / speed, nearly twice as long on the 45 m return.

Every segment starts and ends at rest with zero acceleration, and each profile is C2 inside,
so the desired position is C2 everywhere (continuous velocity and acceleration) and its jerk
is finite everywhere: continuous along the ramp-cruise moves (the smoothstep's derivative
vanishes at both ends), with a finite jump at the start and end of the minimum-jerk climb and
landing (60 D / T^3 = 0.90 m/s^3 with the defaults), so no corner needs further smoothing. With the
defaults the flight lasts 123.8 s. Yaw is constant (``yaw = 0``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

TRAJECTORY_NAMES = ("helical", "survey", "hover", "step")
AXES = ("x", "y", "z")


class TrajectoryError(ValueError):
    """A bad trajectory name or option. ``field`` is the option's name, ``reason`` what is
    allowed; ``str()`` is one line naming both."""

    def __init__(self, field: str, reason: str, trajectory: str = "") -> None:
        self.field = field
        self.reason = reason
        self.trajectory = trajectory
        where = f"{trajectory} option" if trajectory else "trajectory option"
        super().__init__(f"{where} '{field}': {reason}")


class TrajectorySample(NamedTuple):
    pos: np.ndarray  # (n, 3) [m]
    vel: np.ndarray  # (n, 3) [m/s]
    acc: np.ndarray  # (n, 3) [m/s^2]
    yaw: np.ndarray  # (n,) [rad]
    yaw_rate: np.ndarray  # (n,) [rad/s]
    jerk: np.ndarray | None = None  # (n, 3) [m/s^3]; None: zero
    yaw_acc: np.ndarray | None = None  # (n,) [rad/s^2]; None: zero

    def table(self) -> np.ndarray:
        """The samples as the rows the control laws read (control/law.py's REF_* columns):
        [p (3), v (3), a (3), jerk (3), yaw, yaw rate, yaw acceleration], shape (n, 15)."""
        n = self.pos.shape[0]
        out = np.zeros((n, 15))
        out[:, 0:3], out[:, 3:6], out[:, 6:9] = self.pos, self.vel, self.acc
        if self.jerk is not None:
            out[:, 9:12] = self.jerk
        out[:, 12], out[:, 13] = self.yaw, self.yaw_rate
        if self.yaw_acc is not None:
            out[:, 14] = self.yaw_acc
        return out


# ----- option checks ------------------------------------------------------------------------
def _interval(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return "finite"


def _number(traj, name, value, lo=None, hi=None, lo_open=False, hi_open=False) -> float:
    what = "a number " + _interval(lo, hi, lo_open, hi_open)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TrajectoryError(name, f"must be {what}, got {value!r}", traj)
    v = float(value)
    bad = not math.isfinite(v)
    if lo is not None:
        bad = bad or (v <= lo if lo_open else v < lo)
    if hi is not None:
        bad = bad or (v >= hi if hi_open else v > hi)
    if bad:
        raise TrajectoryError(name, f"must be {what}, got {value!r}", traj)
    return v


def _vector3(traj, name, value) -> np.ndarray:
    ok = isinstance(value, (list, tuple, np.ndarray)) and len(value) == 3
    if ok:
        try:
            return np.array([_number(traj, name, v) for v in value], dtype=float)
        except TrajectoryError:
            pass
    raise TrajectoryError(name, f"must be a list of 3 finite numbers, got {value!r}", traj)


def _times(t) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times, got shape {t.shape}")
    return t


def _constant_yaw(n: int, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    return np.full(n, yaw), np.zeros(n)


def _sample(pos, vel, acc, jerk, yaw: float) -> "TrajectorySample":
    n = pos.shape[0]
    return TrajectorySample(pos, vel, acc, np.full(n, yaw), np.zeros(n), jerk, np.zeros(n))


# ----- base ---------------------------------------------------------------------------------
class Trajectory:
    """A desired trajectory: ``sample(t)`` for a time array, ``describe()`` for the report."""

    name: str = ""
    duration: float | None = None  # natural duration [s], None if unbounded

    def sample(self, t: np.ndarray) -> TrajectorySample:  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.describe().items() if k != "name")
        return f"{type(self).__name__}({opts})"


class Helical(Trajectory):
    """x = cos t, y = sin t, z = t, yaw constant (section IV-A); unbounded."""

    name = "helical"
    duration = None

    def __init__(self, yaw: float = -0.5) -> None:
        self.yaw = _number("helical", "yaw", yaw)

    def sample(self, t) -> TrajectorySample:
        t = _times(t)
        c, s = np.cos(t), np.sin(t)
        zero, one = np.zeros_like(t), np.ones_like(t)
        pos = np.stack([c, s, t], axis=1)
        vel = np.stack([-s, c, one], axis=1)
        acc = np.stack([-c, -s, zero], axis=1)
        jerk = np.stack([s, -c, zero], axis=1)
        return _sample(pos, vel, acc, jerk, self.yaw)

    def describe(self) -> dict:
        return {"name": self.name, "x": "cos t", "y": "sin t", "z": "t", "yaw": self.yaw}


class Hover(Trajectory):
    """Hold one position and heading."""

    name = "hover"
    duration = None

    def __init__(self, position=(0.0, 0.0, 1.0), yaw: float = 0.0) -> None:
        self.position = _vector3("hover", "position", position)
        self.yaw = _number("hover", "yaw", yaw)

    def sample(self, t) -> TrajectorySample:
        t = _times(t)
        pos = np.tile(self.position, (t.size, 1))
        z = np.zeros((t.size, 3))
        return _sample(pos, z, z.copy(), z.copy(), self.yaw)

    def describe(self) -> dict:
        return {"name": self.name, "position": self.position.tolist(), "yaw": self.yaw}


class Step(Trajectory):
    """A position step of ``amplitude`` metres along ``axis`` at ``t_step``, from ``start``.

    The desired position jumps (velocity, acceleration and jerk are reported as zero): the
    reference models of the controllers smooth it. For tests and tuning."""

    name = "step"
    duration = None

    def __init__(self, amplitude: float = 1.0, axis: str = "x", t_step: float = 1.0,
                 start=(0.0, 0.0, 1.0), yaw: float = 0.0) -> None:
        self.amplitude = _number("step", "amplitude", amplitude)
        if axis not in AXES:
            raise TrajectoryError("axis", f"must be one of {', '.join(AXES)}, got {axis!r}",
                                  "step")
        self.axis = axis
        self.t_step = _number("step", "t_step", t_step)
        self.start = _vector3("step", "start", start)
        self.yaw = _number("step", "yaw", yaw)

    def sample(self, t) -> TrajectorySample:
        t = _times(t)
        pos = np.tile(self.start, (t.size, 1))
        pos[t >= self.t_step, AXES.index(self.axis)] += self.amplitude
        z = np.zeros((t.size, 3))
        return _sample(pos, z, z.copy(), z.copy(), self.yaw)

    def describe(self) -> dict:
        return {"name": self.name, "amplitude": self.amplitude, "axis": self.axis,
                "t_step": self.t_step, "start": self.start.tolist(), "yaw": self.yaw}


# ----- rest-to-rest profiles (distance s along a straight segment) --------------------------
def _min_jerk(tau: np.ndarray, dist: float, dur: float):
    """Minimum-jerk quintic: s = D (10 tau^3 - 15 tau^4 + 6 tau^5), tau = t / T in [0, 1]."""
    t2, t3 = tau * tau, tau * tau * tau
    s = dist * (10 * t3 - 15 * t3 * tau + 6 * t3 * t2)
    sd = dist / dur * (30 * t2 - 60 * t3 + 30 * t2 * t2)
    sdd = dist / dur**2 * (60 * tau - 180 * t2 + 120 * t3)
    inside = (tau > 0.0) & (tau < 1.0)  # held at rest outside [0, T]
    sddd = np.where(inside, dist / dur**3 * (60 - 360 * tau + 360 * t2), 0.0)
    return s, sd, sdd, sddd


def _ramp_cruise(t: np.ndarray, speed: float, ramp: float, cruise: float):
    """Speed 0 -> V (quintic smoothstep over ``ramp`` s), V for ``cruise`` s, V -> 0 (mirror).

    smoothstep sigma(u) = 10u^3 - 15u^4 + 6u^5, its integral S(u) = 2.5u^4 - 3u^5 + u^6
    (S(1) = 1/2), so each ramp covers V ramp / 2 and the move covers V (ramp + cruise)."""
    def sig(u):
        return u**3 * (10 - 15 * u + 6 * u * u)

    def dsig(u):
        return 30 * u * u * (1 - u) ** 2

    def isig(u):
        return u**4 * (2.5 - 3 * u + u * u)

    def ddsig(u):
        return 60 * u * (1 - u) * (1 - 2 * u)

    s, sd, sdd, sddd = (np.empty_like(t) for _ in range(4))
    up = t < ramp
    mid = (~up) & (t < ramp + cruise)
    down = ~(up | mid)
    u = t[up] / ramp
    s[up], sd[up], sdd[up] = speed * ramp * isig(u), speed * sig(u), speed / ramp * dsig(u)
    sddd[up] = speed / ramp**2 * ddsig(u)
    tm = t[mid] - ramp
    s[mid], sd[mid], sdd[mid], sddd[mid] = speed * (ramp / 2 + tm), speed, 0.0, 0.0
    td = np.clip(t[down] - ramp - cruise, 0.0, ramp)
    u = td / ramp
    s[down] = speed * (ramp / 2 + cruise + td - ramp * isig(u))
    sd[down] = speed * (1.0 - sig(u))
    sdd[down] = -speed / ramp * dsig(u)
    sddd[down] = -speed / ramp**2 * ddsig(u)
    return s, sd, sdd, sddd


class _Segment:
    """A straight rest-to-rest move from ``p0`` to ``p1`` starting at ``t0``."""

    def __init__(self, kind, p0, p1, t0, *, peak_speed=None, speed=None, ramp=None):
        self.kind = kind  # "climb", "line", "hop", "return", "land"
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)
        d = self.p1 - self.p0
        self.dist = float(np.linalg.norm(d))
        self.u = d / self.dist if self.dist > 0 else np.zeros(3)
        self.t0 = t0
        if peak_speed is not None:  # minimum-jerk quintic; peak speed 1.875 D / T
            self.profile = "min_jerk"
            self.dur = 1.875 * self.dist / peak_speed
        else:  # ramp-cruise-ramp
            self.profile = "ramp_cruise"
            if self.dist >= speed * ramp:
                self.speed, self.cruise = speed, self.dist / speed - ramp
            else:
                self.speed, self.cruise = self.dist / ramp, 0.0
            self.ramp = ramp
            self.dur = 2 * ramp + self.cruise
        self.t1 = t0 + self.dur

    def evaluate(self, t_local: np.ndarray):
        if self.profile == "min_jerk":
            s, sd, sdd, sddd = _min_jerk(np.clip(t_local / self.dur, 0, 1), self.dist, self.dur)
        else:
            s, sd, sdd, sddd = _ramp_cruise(t_local, self.speed, self.ramp, self.cruise)
        return (self.p0 + s[:, None] * self.u, sd[:, None] * self.u, sdd[:, None] * self.u,
                sddd[:, None] * self.u)

    def describe(self) -> dict:
        return {"kind": self.kind, "t0": self.t0, "t1": self.t1,
                "start": self.p0.tolist(), "end": self.p1.tolist()}


class Survey(Trajectory):
    """The paper's main trajectory (aerial photography), see the module docstring.

    Attributes for tests and the report: ``footprint_width``, ``line_spacing``, ``lines``
    (list of (start, end) points, each a (3,) array, in flight order), ``segments``."""

    name = "survey"

    def __init__(self, altitude: float = 9.0, speed: float = 2.0, overlap: float = 0.2,
                 fov_deg: float = 60.0, field_length: float = 40.0, field_width: float = 25.0,
                 takeoff_speed: float = 2.0, ramp_time: float = 2.0, yaw: float = 0.0) -> None:
        n = "survey"
        self.altitude = _number(n, "altitude", altitude, lo=0, lo_open=True)
        self.speed = _number(n, "speed", speed, lo=0, lo_open=True)
        self.overlap = _number(n, "overlap", overlap, lo=0, hi=1, hi_open=True)
        self.fov_deg = _number(n, "fov_deg", fov_deg, lo=0, hi=180, lo_open=True, hi_open=True)
        self.field_length = _number(n, "field_length", field_length, lo=0, lo_open=True)
        self.field_width = _number(n, "field_width", field_width, lo=0, lo_open=True)
        self.takeoff_speed = _number(n, "takeoff_speed", takeoff_speed, lo=0, lo_open=True)
        self.ramp_time = _number(n, "ramp_time", ramp_time, lo=0, lo_open=True)
        self.yaw = _number(n, "yaw", yaw)

        h = self.altitude
        self.footprint_width = 2.0 * h * math.tan(math.radians(self.fov_deg) / 2.0)
        self.line_spacing = (1.0 - self.overlap) * self.footprint_width
        span = self.field_width - self.footprint_width  # what the lines' centres must span
        n_lines = 1 if span <= 0 else math.ceil(span / self.line_spacing - 1e-12) + 1
        if n_lines > 1000:
            raise TrajectoryError("field_width", f"needs {n_lines} lines (> 1000)", n)
        y0 = 0.5 * (self.field_width - (n_lines - 1) * self.line_spacing)
        self.lines = []
        for k in range(n_lines):
            y = y0 + k * self.line_spacing
            xs = (0.0, self.field_length) if k % 2 == 0 else (self.field_length, 0.0)
            self.lines.append((np.array([xs[0], y, h]), np.array([xs[1], y, h])))

        origin, top = np.zeros(3), np.array([0.0, 0.0, h])
        segs: list[_Segment] = []

        def add(kind, p0, p1, **kw):
            t0 = segs[-1].t1 if segs else 0.0
            if np.linalg.norm(np.asarray(p1) - np.asarray(p0)) > 1e-12:
                segs.append(_Segment(kind, p0, p1, t0, **kw))

        ramp = dict(speed=self.speed, ramp=self.ramp_time)
        add("climb", origin, top, peak_speed=self.takeoff_speed)
        add("hop", top, self.lines[0][0], **ramp)
        for k, (a, b) in enumerate(self.lines):
            if k:
                add("hop", self.lines[k - 1][1], a, **ramp)
            add("line", a, b, **ramp)
        add("return", self.lines[-1][1], top, **ramp)
        add("land", top, origin, peak_speed=self.takeoff_speed)
        self.segments = segs
        self._t0 = np.array([s.t0 for s in segs])
        self.duration = float(segs[-1].t1)

    def sample(self, t) -> TrajectorySample:
        t = _times(t)
        n = t.size
        pos, vel, acc, jerk = (np.zeros((n, 3)) for _ in range(4))
        tc = np.clip(t, 0.0, self.duration)
        idx = np.clip(np.searchsorted(self._t0, tc, side="right") - 1, 0, len(self.segments) - 1)
        for k in np.unique(idx):
            m = idx == k
            seg = self.segments[k]
            pos[m], vel[m], acc[m], jerk[m] = seg.evaluate(tc[m] - seg.t0)
        out = (t < 0.0) | (t > self.duration)  # hold at rest outside the flight
        vel[out], acc[out], jerk[out] = 0.0, 0.0, 0.0
        return _sample(pos, vel, acc, jerk, self.yaw)

    def describe(self) -> dict:
        return {
            "name": self.name, "altitude": self.altitude, "speed": self.speed,
            "overlap": self.overlap, "fov_deg": self.fov_deg,
            "field_length": self.field_length, "field_width": self.field_width,
            "takeoff_speed": self.takeoff_speed, "ramp_time": self.ramp_time, "yaw": self.yaw,
            "footprint_width": self.footprint_width, "line_spacing": self.line_spacing,
            "n_lines": len(self.lines), "line_y": [float(a[1]) for a, _ in self.lines],
            "duration": self.duration,
            "segments": [s.describe() for s in self.segments],
        }


# ----- factories ----------------------------------------------------------------------------
class Excitation(Trajectory):
    """A smooth random path: hover point + sums of sines per axis, faded in over ``fade`` s."""

    name = "excitation"

    def __init__(self, rng: np.random.Generator, centre=(0.0, 0.0, 6.0), amplitude=(6.0, 6.0, 3.0),
                 n_sines: int = 3, w_range=(0.1, 0.8), fade: float = 5.0):
        self.centre = np.asarray(centre, dtype=float)
        self.amp = rng.uniform(0.3, 1.0, (3, n_sines)) * np.asarray(amplitude)[:, None] / n_sines
        self.w = rng.uniform(*w_range, (3, n_sines))
        self.phi = rng.uniform(0, 2 * np.pi, (3, n_sines))
        self.fade = fade
        self.duration = None

    def sample(self, t) -> TrajectorySample:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        u = np.clip(t / self.fade, 0.0, 1.0)
        s = u**3 * (10 - 15 * u + 6 * u**2)  # quintic fade-in, C2
        ds = 30 * u**2 * (1 - u) ** 2 / self.fade
        dds = 60 * u * (1 - u) * (1 - 2 * u) / self.fade**2
        inside = (u > 0.0) & (u < 1.0)
        ddds = np.where(inside, 60 * (1 - 6 * u + 6 * u**2) / self.fade**3, 0.0)
        arg = self.w[None] * t[:, None, None] + self.phi[None]
        f = (self.amp[None] * (np.sin(arg) - np.sin(self.phi[None]))).sum(-1)
        df = (self.amp[None] * self.w[None] * np.cos(arg)).sum(-1)
        ddf = (-self.amp[None] * self.w[None] ** 2 * np.sin(arg)).sum(-1)
        dddf = (-self.amp[None] * self.w[None] ** 3 * np.cos(arg)).sum(-1)
        pos = self.centre + s[:, None] * f
        vel = ds[:, None] * f + s[:, None] * df
        acc = dds[:, None] * f + 2 * ds[:, None] * df + s[:, None] * ddf
        jerk = (ddds[:, None] * f + 3 * dds[:, None] * df + 3 * ds[:, None] * ddf
                + s[:, None] * dddf)
        return _sample(pos, vel, acc, jerk, 0.0)

    def describe(self) -> dict:
        return {"name": self.name, "centre": self.centre.tolist(), "amp": self.amp.tolist(),
                "w": self.w.tolist(), "phi": self.phi.tolist(), "fade": self.fade}


def helical(yaw: float = -0.5) -> Helical:
    return Helical(yaw=yaw)


def survey(altitude: float = 9.0, speed: float = 2.0, overlap: float = 0.2,
           fov_deg: float = 60.0, field_length: float = 40.0, field_width: float = 25.0,
           takeoff_speed: float = 2.0, ramp_time: float = 2.0, yaw: float = 0.0) -> Survey:
    return Survey(altitude=altitude, speed=speed, overlap=overlap, fov_deg=fov_deg,
                  field_length=field_length, field_width=field_width,
                  takeoff_speed=takeoff_speed, ramp_time=ramp_time, yaw=yaw)


def hover(position=(0.0, 0.0, 1.0), yaw: float = 0.0) -> Hover:
    return Hover(position=position, yaw=yaw)


def step(amplitude: float = 1.0, axis: str = "x", t_step: float = 1.0,
         start=(0.0, 0.0, 1.0), yaw: float = 0.0) -> Step:
    return Step(amplitude=amplitude, axis=axis, t_step=t_step, start=start, yaw=yaw)


_FACTORIES = {"helical": helical, "survey": survey, "hover": hover, "step": step}

# option name -> default, per trajectory (the allowed options, in order)
TRAJECTORY_OPTIONS: dict[str, dict] = {
    "helical": {"yaw": -0.5},
    "survey": {"altitude": 9.0, "speed": 2.0, "overlap": 0.2, "fov_deg": 60.0,
               "field_length": 40.0, "field_width": 25.0, "takeoff_speed": 2.0,
               "ramp_time": 2.0, "yaw": 0.0},
    "hover": {"position": (0.0, 0.0, 1.0), "yaw": 0.0},
    "step": {"amplitude": 1.0, "axis": "x", "t_step": 1.0, "start": (0.0, 0.0, 1.0),
             "yaw": 0.0},
}


def make_trajectory(name: str, options: dict | None = None) -> Trajectory:
    """Build a trajectory by name; raises :class:`TrajectoryError` (a ValueError) naming an
    unknown name or option and the allowed values, or an option's bad value."""
    if name not in _FACTORIES:
        raise TrajectoryError("name", f"unknown trajectory {name!r}; allowed: "
                              f"{', '.join(TRAJECTORY_NAMES)}")
    options = dict(options or {})
    allowed = TRAJECTORY_OPTIONS[name]
    for key in options:
        if key not in allowed:
            raise TrajectoryError(key, f"unknown option for trajectory {name!r}; allowed: "
                                  f"{', '.join(allowed) or '(none)'}", name)
    return _FACTORIES[name](**options)
