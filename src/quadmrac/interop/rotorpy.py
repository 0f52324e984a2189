"""RotorPy 3 interop: a quadmrac stack as a RotorPy controller, RotorPy's vehicles as parameters.

RotorPy (https://github.com/spencerfolk/rotorpy, 3.0) simulates multirotors with its own
vehicle dictionaries (``quad_params``), trajectories and wind. This module is the glue, written
once (docs/rotorpy.md has every convention with its source):

- :func:`params_from_rotorpy` maps a ``quad_params`` dict to :class:`QuadrotorParams` (the
  nominal model the laws are built from), refusing in one line what has no equivalent here;
- :func:`state_from_rotorpy` / :func:`reference_from_flat` convert RotorPy's state dict
  (quaternion scalar-last ``[i, j, k, w]``) and flat output into this package's state
  ``x = [p, v, q (scalar first), w]`` and reference row (``REF_*`` of
  :mod:`quadmrac.control.law`);
- :class:`QuadmracController` is RotorPy's controller interface
  ``update(t, state, flat_output) -> dict`` around any stack and profile: it builds the laws
  once (at the first call, from the first state), ticks them at their own rates on RotorPy's
  simulated time exactly as :mod:`quadmrac.sim.loop` does (position law, then attitude law,
  then the allocation of eq. 18, outputs held in between) and returns the motor speeds in
  RotorPy's rotor order with the thrust, moments and attitude.

The conventions agree where it matters: both worlds are z up (RotorPy's weight is
``[0, 0, -m g]``), both quaternions rotate body to world, both rates are body rates, thrust is
along body z. Only the quaternion's storage order and the rotors' numbering differ. RotorPy
itself is needed only for the default vehicle (its Hummingbird) and to fly; this module
imports it on that use only.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import numpy as np

from ..numba_cache import njit
from ..control import law as L
from ..control import se3
from ..control.stacks import Stack, get_stack
from ..model.params import RPM_TO_RAD_S, ParameterError, QuadrotorParams
from ..model.plant import N_STATE
from ..sim import calls, loop, step
from ..sim.step import DIVERGENCE_REASONS, allocate, command
from ..world.world import make_world

# quadmrac's X layout (quadmrac.model.plant): rotor i at body (sign x * l, sign y * l), and the
# sign of its reaction torque about body z (RotorPy's rotor_directions: M_z = dir k_m W^2)
OUR_QUADRANTS = ((-1, 1), (-1, -1), (1, -1), (1, 1))
OUR_DIRECTIONS = (-1, 1, -1, 1)
LAYOUT_TOL = 1e-9  # relative: |x| = |y| = l on every arm
ROTORPY_G = 9.81  # RotorPy's Multirotor hard-codes g


def _fail(key: str, why: str):
    raise ValueError(f"quad_params['{key}'] {why}")


def _number(qp: Mapping, key: str, low: str = "> 0", default=None) -> float:
    if key not in qp:
        if default is not None:
            return float(default)
        raise ValueError(f"quad_params: missing key '{key}' (RotorPy's vehicle dict has it)")
    v = qp[key]
    low_txt = f" {low}" if low else ""
    try:
        f = float(v)
    except (TypeError, ValueError):
        _fail(key, f"must be a number{low_txt}, got {v!r}")
    if isinstance(v, bool) or not math.isfinite(f) or (low == "> 0" and f <= 0) \
            or (low == ">= 0" and f < 0):
        _fail(key, f"must be a finite number{low_txt}, got {v!r}")
    return f


def _floats(v) -> np.ndarray | None:
    """``v`` as a flat float array, or None if it holds something other than numbers."""
    try:
        a = np.asarray(v)
    except (TypeError, ValueError):  # ragged
        return None
    return a.astype(float).ravel() if a.dtype.kind in "iuf" else None


def rotor_layout(quad_params: Mapping) -> tuple[float, np.ndarray]:
    """(l, order): the moment arm l [m] of RotorPy's rotors and ``order``, the index in
    RotorPy's rotor order (the order of ``rotor_pos``' keys, as RotorPy reads it) of this
    package's rotor i. ValueError (one line naming the key) unless the vehicle is a symmetric X
    with four rotors spinning as quadmrac's (``OUR_QUADRANTS``, ``OUR_DIRECTIONS``)."""
    if not isinstance(quad_params, Mapping):
        raise ValueError(f"quad_params must be a dict (RotorPy's vehicle parameters), got "
                         f"{type(quad_params).__name__}")
    n = quad_params.get("num_rotors")
    if n != 4:
        _fail("num_rotors", f"must be 4 (quadmrac flies quadrotors), got {n!r}")
    pos = quad_params.get("rotor_pos")
    if not isinstance(pos, Mapping) or len(pos) != 4:
        _fail("rotor_pos", "must be a dict of 4 rotor positions (RotorPy's 'r1'..'r4')")
    names = list(pos)
    xy = []
    for name in names:
        r = _floats(pos[name])
        if r is None or r.shape != (3,) or not np.all(np.isfinite(r)):
            _fail("rotor_pos", f"rotor '{name}' must be a finite 3-vector [m], got {pos[name]!r}")
        xy.append(r[:2])
    xy = np.array(xy)
    arm = float(abs(xy[0, 0]))
    if not arm > 0 or np.any(np.abs(np.abs(xy) - arm) > LAYOUT_TOL * arm):
        _fail("rotor_pos", f"must be a symmetric X (|x| = |y| equal on all four arms), got "
              f"{np.round(xy, 6).tolist()}")
    raw = quad_params.get("rotor_directions", ())
    dirs = _floats(raw)
    if dirs is None or dirs.shape != (4,):
        _fail("rotor_directions", f"must have 4 values (+1 or -1), got {raw!r}")
    order = np.empty(4, dtype=np.int64)
    seen = set()
    for k, (x, y) in enumerate(np.sign(xy)):
        i = OUR_QUADRANTS.index((int(x), int(y)))
        where = f"({'+' if x > 0 else '-'}x, {'+' if y > 0 else '-'}y)"
        if i in seen:
            _fail("rotor_pos", f"has two rotors at {where}: one per quadrant needed")
        seen.add(i)
        order[i] = k
        if dirs[k] != OUR_DIRECTIONS[i]:
            _fail("rotor_directions", f"of rotor '{names[k]}' at {where} must be "
                  f"{OUR_DIRECTIONS[i]:+d} (quadmrac's spin pattern, docs/rotorpy.md), got "
                  f"{dirs[k]:g}")
    return arm, order


def rotor_drag(quad_params: Mapping, m: float, k_eta: float) -> tuple[float, float]:
    """The linear drag [N s/m] (horizontal, vertical) of RotorPy's rotor drag at hover.

    RotorPy's rotor i makes H_i = -W_i diag(k_d, k_d, k_z) v_i (its airspeed in the body frame,
    ``Multirotor.compute_body_wrench``): linear in the airspeed, with a coefficient
    proportional to the rotor speed. At the hover speed W_h = sqrt(m g / (4 k_eta)) the four
    rotors make the linear drag 4 W_h k_d per horizontal body axis and 4 W_h k_z along body z
    (the world axes at small tilts), which the laws' Cd models (0 without k_d, k_z)."""
    w_h = math.sqrt(m * ROTORPY_G / (4.0 * k_eta))
    k_d = _number(quad_params, "k_d", ">= 0", default=0.0)
    k_z = _number(quad_params, "k_z", ">= 0", default=0.0)
    return 4.0 * w_h * k_d, 4.0 * w_h * k_z


def params_from_rotorpy(quad_params: Mapping, **overrides) -> QuadrotorParams:
    """The :class:`QuadrotorParams` of a RotorPy ``quad_params`` dict (e.g.
    ``rotorpy.vehicles.hummingbird_params.quad_params``), for the laws' nominal model.

    mass -> m; Ixx, Iyy, Izz -> Jxx, Jyy, Jzz (Ixy, Ixz, Iyz must be 0); the X arm |x| = |y| of
    rotor_pos -> l; k_eta -> b; k_m -> d; rotor_speed_max -> rated_rpm (rotor_speed_min must
    be 0, as this package's allocation); rotor_radius -> R; g = 9.81 (RotorPy's); the rotor
    drag k_d, k_z -> the linear drag Cdx = Cdy = 4 W_h k_d, Cdz = 4 W_h k_z at the hover rotor
    speed W_h (:func:`rotor_drag`; drag on when either is > 0). RotorPy's other aerodynamics
    (quadratic body-frame drag c_D*, translational lift k_h, flapping k_flap), its motor lag
    tau_m and noise have no counterpart in the nominal model: ground effect off, Ca = 0,
    Jp = 0, model "rigid_body" (RotorPy's dynamics have w x J w). The laws then assume the
    rotor drag of a ``Multirotor`` with ``aero=True`` (its default); with ``aero=False`` pass
    ``Cdx=0, Cdy=0, Cdz=0`` as overrides. ``overrides`` change fields afterwards (``with_``). ValueError in
    one line naming the key for what cannot be mapped (docs/rotorpy.md)."""
    if not isinstance(quad_params, Mapping):
        raise ValueError(f"quad_params must be a dict (RotorPy's vehicle parameters), got "
                         f"{type(quad_params).__name__}")
    m = _number(quad_params, "mass")
    jxx, jyy, jzz = (_number(quad_params, k) for k in ("Ixx", "Iyy", "Izz"))
    for k in ("Ixy", "Ixz", "Iyz"):
        if _number(quad_params, k, "", default=0.0) != 0.0:
            _fail(k, f"must be 0 (quadmrac's laws take a diagonal inertia), got "
                  f"{quad_params[k]!r}")
    arm, _ = rotor_layout(quad_params)
    b = _number(quad_params, "k_eta")
    d = _number(quad_params, "k_m")
    w_min = _number(quad_params, "rotor_speed_min", ">= 0", default=0.0)
    if w_min != 0.0:
        _fail("rotor_speed_min", f"must be 0 (quadmrac's allocation limits rotor speeds to "
              f"[0, W_max]), got {quad_params['rotor_speed_min']!r}")
    w_max = _number(quad_params, "rotor_speed_max")
    cd_xy, cd_z = rotor_drag(quad_params, m, b)
    fields = {"m": m, "g": ROTORPY_G, "Jxx": jxx, "Jyy": jyy, "Jzz": jzz, "l": arm, "b": b,
              "d": d, "Jp": 0.0, "Cdx": cd_xy, "Cdy": cd_xy, "Cdz": cd_z, "Cap": 0.0,
              "Caq": 0.0, "Car": 0.0, "rated_rpm": w_max / RPM_TO_RAD_S, "model": "rigid_body",
              "drag": cd_xy > 0.0 or cd_z > 0.0, "ground_effect": False}
    if "rotor_radius" in quad_params:
        fields["R"] = _number(quad_params, "rotor_radius")
    try:
        params = QuadrotorParams(**fields)
    except ParameterError as e:  # name RotorPy's key of the field
        m = re.match(r"parameter '(\w+)' (.*)", str(e))
        if m and m.group(1) in _ROTORPY_KEY:
            _fail(_ROTORPY_KEY[m.group(1)], m.group(2))
        raise ValueError(f"quad_params: {e}") from None
    try:
        return params.with_(**overrides)
    except ParameterError as e:
        raise ValueError(f"overrides: {e}") from None


# the RotorPy key each QuadrotorParams field comes from (params_from_rotorpy)
_ROTORPY_KEY = {"m": "mass", "Jxx": "Ixx", "Jyy": "Iyy", "Jzz": "Izz", "l": "rotor_pos",
                "b": "k_eta", "d": "k_m", "rated_rpm": "rotor_speed_max", "R": "rotor_radius"}


# ----- state and reference ----------------------------------------------------------------------

def state_from_rotorpy(state: Mapping) -> np.ndarray:
    """This package's state x (13) from RotorPy's state dict: x, v (world, z up), q
    ``[i, j, k, w]`` (body to world) -> ``[w, i, j, k]``, w (body rates)."""
    x = np.empty(N_STATE)
    for key, a, n in (("x", 0, 3), ("v", 3, 3), ("w", 10, 3)):
        x[a:a + n] = np.asarray(state[key], dtype=float).ravel()
    q = np.asarray(state["q"], dtype=float).ravel()
    x[6] = q[3]
    x[7:10] = q[0:3]
    return x


def reference_from_flat(flat_output: Mapping, out: np.ndarray | None = None) -> np.ndarray:
    """The reference row (``REF_WIDTH`` = 15) of a RotorPy flat output: x, x_dot, x_ddot,
    x_dddot (jerk), yaw, yaw_dot, yaw_ddot; x_dddot, yaw_dot and yaw_ddot default to 0 when a
    trajectory leaves them out; x_ddddot (snap) is not read (no law takes it)."""
    ref = np.zeros(L.REF_WIDTH) if out is None else out
    ref[L.REF_P:L.REF_P + 3] = flat_output["x"]
    ref[L.REF_V:L.REF_V + 3] = flat_output["x_dot"]
    ref[L.REF_A:L.REF_A + 3] = flat_output["x_ddot"]
    ref[L.REF_J:L.REF_J + 3] = flat_output.get("x_dddot", 0.0)
    ref[L.REF_YAW] = flat_output["yaw"]
    ref[L.REF_YAW_RATE] = flat_output.get("yaw_dot", 0.0)
    ref[L.REF_YAW_ACC] = flat_output.get("yaw_ddot", 0.0)
    return ref


def _quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Scalar-last unit quaternion [i, j, k, w] of a rotation matrix (RotorPy's storage)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat()


# ----- the controller ---------------------------------------------------------------------------

def _hummingbird() -> dict:
    try:
        from rotorpy.vehicles.hummingbird_params import quad_params
    except ImportError:
        raise ImportError("quad_params not given and RotorPy is not installed: pip install "
                          "'quadmrac[rotorpy]', or pass a quad_params dict") from None
    return quad_params


class QuadmracController:
    """A quadmrac stack as a RotorPy 3 controller: ``update(t, state, flat_output) -> dict``.

    ``stack``: a stack name (``quadmrac controllers``) or a :class:`Stack`; ``profile``:
    ``"tuned"`` (default) or ``"paper"``; ``quad_params``: RotorPy's vehicle dict (default:
    RotorPy's Hummingbird), which fixes the rotor order of the output and, unless ``params``
    is given, the laws' nominal model (:func:`params_from_rotorpy`); ``weights``: a folder or
    a ``load_weights`` dict for neural stacks (default: the shipped networks);
    ``position_rate_hz`` / ``attitude_rate_hz``: the laws' rates on simulated time unless a law
    has its own period (l1, indi: 1 kHz; RNN-STR: its networks' sample time), as a scenario's
    ``[rates]``.

    RotorPy calls ``update`` every simulation step. The position law ticks at t0, t0 + T_pos,
    ... (t0: the first call's t), the attitude law every T_att, outputs held in between, as in
    :mod:`quadmrac.sim.loop`; the simulation step should divide each period (otherwise a law
    ticks at the first call after each due time), and a call that skips a tick is refused
    (raise RotorPy's ``sim_rate``). A call with t earlier than the last starts
    a new flight (the laws are built again from that state); :meth:`reset` does the same.

    Returned keys: ``cmd_motor_speeds`` [rad/s] and ``cmd_motor_thrusts`` [N] in RotorPy's rotor
    order (the laws' allocation, limited to [0, W_max]; fly ``Multirotor(...,
    control_abstraction='cmd_motor_speeds')``, its default), ``cmd_thrust`` [N] and
    ``cmd_moment`` [N m] (the laws' U1 and [U2, U3, U4], for ``'cmd_ctbm'``), ``cmd_q``
    ``[i, j, k, w]`` (the desired attitude of a stack that has one, NaN otherwise).
    """

    def __init__(self, stack, profile: str = "tuned", quad_params: Mapping | None = None,
                 params: QuadrotorParams | None = None, weights=None,
                 position_rate_hz: float = 100.0, attitude_rate_hz: float = 200.0):
        from ..sim.prepare import networks as _networks
        from ..sim.prepare import period as _period

        self.stack: Stack = get_stack(stack, profile)
        self.quad_params = _hummingbird() if quad_params is None else quad_params
        self.params = params_from_rotorpy(self.quad_params) if params is None else params
        if not isinstance(self.params, QuadrotorParams):
            raise ValueError(f"params must be a QuadrotorParams, got {type(self.params).__name__}")
        _, self.rotor_order = rotor_layout(self.quad_params)
        self.k_eta = _number(self.quad_params, "k_eta")
        for name, rate in (("position_rate_hz", position_rate_hz),
                           ("attitude_rate_hz", attitude_rate_hz)):
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) \
                    or not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be a finite number > 0 [Hz], got {rate!r}")
        self.networks = _networks(self.stack, weights)
        pos, att = self.stack.position, self.stack.attitude
        self.position_period = _period(pos, position_rate_hz, self.networks)
        self.attitude_period = (_period(att, attitude_rate_hz, self.networks)
                                if att is not None else None)
        self._controller = controller()  # every stack's (the laws: by address, _start)
        self._p_nom = self.params.to_array()
        self._world = make_world(self._p_nom)  # no world here: RotorPy's is the world
        self._last = (att or pos).output
        self.position_law = self.attitude_law = None
        self.reset()

    def reset(self) -> None:
        """Forget the flight: the next :meth:`update` builds the laws again from its state."""
        self.position_law = self.attitude_law = None
        self._t0 = self._t_last = None
        self._k_pos = self._k_att = -1
        self._pcmd = np.zeros(L.CMD_WIDTH)
        self._pcmd[L.CMD_QD] = 1.0
        self._acmd = np.zeros(4)
        self._u = np.zeros(4)
        self._w = np.zeros(4)
        self._ref = np.zeros(L.REF_WIDTH)
        self._xm = np.zeros(N_STATE)

    def _start(self, t: float, x: np.ndarray) -> None:
        self.reset()
        pos, att = self.stack.position, self.stack.attitude
        self.position_law = pos.build(self.params, self.position_period, x.copy(), self.networks)
        if att is not None:
            self.attitude_law = att.build(self.params, self.attitude_period, x.copy(),
                                          self.networks)
        self._att_or_none = self.attitude_law or L.make_law(-1, self.position_law.output, (), ())
        self._call_table()
        self._t0 = self._t_last = t
        loop.announce(self._controller, "the RotorPy controller (every stack's)", loop.LOOP_TIME)

    def _call_table(self) -> None:
        """The laws' call table (sim.step.call_table), for this process."""
        loop.announce_parts(self.stack, False)
        self._calls = step.call_table(self.stack.position, self.stack.attitude,
                                      self.position_law, self._att_or_none,
                                      np.zeros((1, L.REF_WIDTH)))
        self._calls_token = calls.TOKEN

    def _due(self, t: float, period: float, last: int, what: str) -> tuple[bool, int]:
        k = math.floor((t - self._t0) / period + 1e-6)
        if k > last + 1:
            raise ValueError(f"update called every {t - self._t_last:g} s, longer than the "
                             f"{what} law's period {period:g} s: the simulation step must divide "
                             f"it (raise RotorPy's sim_rate)")
        return k > last, k

    def update(self, t: float, state: Mapping, flat_output: Mapping) -> dict:
        """One call of RotorPy's simulation loop: the laws that are due tick, the others hold."""
        x = state_from_rotorpy(state)
        t = float(t)
        if self.position_law is None or t < self._t_last:
            self._start(t, x)
        pos_due, k = self._due(t, self.position_period, self._k_pos, "position")
        if pos_due:
            self._k_pos = k
            reference_from_flat(flat_output, self._ref)
        att_due = False
        if self.attitude_law is not None:
            att_due, k = self._due(t, self.attitude_period, self._k_att, "attitude")
            if att_due:
                self._k_att = k
        if self._calls_token != calls.TOKEN:  # the call table's addresses are this process'
            self._call_table()
        if pos_due or att_due:  # the loop's command and allocation (sim.step; achieved U into pcmd)
            status = self._controller(self._world, self.position_law, self._att_or_none,
                                      pos_due, att_due, self._last, x, self._xm, self._ref,
                                      self._pcmd, self._acmd, self._u, self._w, self._p_nom,
                                      self._calls)
            if status != 0:
                raise RuntimeError(f"stack '{self.stack.name}': {DIVERGENCE_REASONS[status]}")
        self._t_last = t
        return self._outputs()

    def _desired_quaternion(self) -> np.ndarray:
        if self.stack.position.output == L.OUT_ATTITUDE:
            q = self._pcmd[L.CMD_QD:L.CMD_QD + 4]
            return np.array([q[1], q[2], q[3], q[0]])
        if self.position_law.id == se3.SE3_ID:  # the se3 law keeps its R_d (row major)
            return _quat_from_matrix(self.position_law.work[se3.W_RD:se3.W_RD + 9].reshape(3, 3))
        return np.full(4, np.nan)

    def _outputs(self) -> dict:
        speeds = np.empty(4)
        speeds[self.rotor_order] = self._w
        return {"cmd_motor_speeds": speeds,
                "cmd_motor_thrusts": self.k_eta * speeds ** 2,
                "cmd_thrust": float(self._u[0]),
                "cmd_moment": self._u[1:4].copy(),
                "cmd_q": self._desired_quaternion()}


def _controller_py(world, pos_law, att_law, pos_due, att_due, last, x, xm, ref, pcmd, acmd, u, w,
                   p_nom, calls):
    status = command(world, False, 0, x, xm, pos_law, att_law, pos_due, att_due,
                     ref.reshape((1, ref.shape[0])), 0, pcmd, acmd, u, w, None, calls)
    allocate(last, p_nom, u, w, pcmd)
    return status


_CONTROLLERS: dict = {}


def controller(position=None, attitude=None):
    """The compiled command for RotorPy's calls, one for every stack (the arguments are kept
    for callers written against the per-stack controllers of before): the flight loop's
    (sim.step) tick of the laws that are due, routing and allocation, the laws called by
    address through the call table it is given (:func:`quadmrac.sim.step.call_table`),
    cached on disk as the loop is (:func:`quadmrac.sim.loop.kernels`)."""
    if not _CONTROLLERS:
        name, cache = loop.cache_name("_rotorpy", None, None, {})
        _CONTROLLERS[None] = njit(cache=cache)(loop._rebind(_controller_py, name))
    return _CONTROLLERS[None]


def se3_rotorpy_stack(quad_params: Mapping | None = None) -> Stack:
    """The ``se3-rotorpy`` law with the gains RotorPy's ``SE3Control`` uses for
    ``quad_params`` (kp_pos [6.5, 6.5, 15], kd_pos [4, 4, 9], its kp_att / kd_att or 310 / 57):
    through :class:`QuadmracController` it commands RotorPy's motor speeds (docs/rotorpy.md)."""
    qp = _hummingbird() if quad_params is None else quad_params
    gains = se3.Se3Gains(kp=(6.5, 6.5, 15.0), kd=(4.0, 4.0, 9.0),
                         kr=float(qp.get("kp_att", 310.0)), kw=float(qp.get("kd_att", 57.0)),
                         feedforward="rotorpy")
    law = se3.spec(gains, "se3-rotorpy-gains", "RotorPy 3's SE3Control, its gains")
    return Stack("se3-rotorpy-gains", law, None, law.description, "tuned")
