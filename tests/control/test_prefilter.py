"""The tuned position laws' reference prefilter (control/prefilter.py) against its analytic
behaviour: transparent on a smooth path, the exact critically damped solution inside its
limits, the velocity and acceleration limits on a jump, no overshoot."""

import numpy as np
import pytest

from quadmrac.control import mrac, prefilter, tuned
from quadmrac.control.law import REF_A, REF_J, REF_P, REF_V, REF_WIDTH
from quadmrac.control.levels import C_PF
from quadmrac.model.params import QuadrotorParams
from quadmrac.world.trajectories import Helical

P = QuadrotorParams()
H = 0.01  # the tuned position law's tick at 100 Hz
CFG = tuned.level_cfg(P, H, "position")  # shipped: starts at the vehicle's state
CFG_PATH = CFG.copy()
CFG_PATH[C_PF + 8] = 0.0  # starts at the path's first sample
V_MAX, A_MAX, K = tuned.PREFILTER_V_MAX, tuned.PREFILTER_A_MAX, tuned.PREFILTER_GAIN
WN = 2.0 * K


def _run(refs, start=None, cfg=CFG_PATH, x=None):
    """Filtered samples (n, REF_WIDTH) of reference rows ``refs``; ``start``: [p_f, v_f] to
    start from instead of the first sample (or the vehicle's state ``x``, 13, with ``cfg``'s
    start flag)."""
    pst = prefilter.state_block()
    if start is not None:
        pst[:6], pst[6] = start, 1.0
    wk = np.zeros(prefilter.N_PF_WORK)
    x = np.zeros(13) if x is None else x
    return np.array([prefilter.step(cfg, pst, x, r, H, wk).copy() for r in refs])


def _rows(pos, vel=None, acc=None):
    n = len(pos)
    out = np.zeros((n, REF_WIDTH))
    out[:, REF_P:REF_P + 3] = pos
    if vel is not None:
        out[:, REF_V:REF_V + 3] = vel
        out[:, REF_A:REF_A + 3] = acc
    return out


def test_shipped_limits_keep_a_step_from_overshooting():
    # the linear region's peak deceleration from the velocity limit is wn v_max / e
    assert K <= np.e * A_MAX / (2.0 * V_MAX)
    assert CFG[C_PF:C_PF + 4].tolist() == [V_MAX, A_MAX, K, 4.0 * K]
    assert CFG[C_PF + 8] == (1.0 if tuned.PREFILTER_FROM_VEHICLE else 0.0)
    assert not prefilter.on(mrac.level_cfg(P, H, "position"))  # the paper's laws: none


def test_a_smooth_path_passes_unchanged():
    t = np.arange(0.0, 20.0, H)
    s = Helical().sample(t)
    refs = _rows(s.pos, s.vel, s.acc)
    refs[:, REF_J:REF_J + 3] = s.jerk
    f = _run(refs)
    # all the filter sees is the path's Taylor residual over a tick: in the velocity snap h^3 / 6
    # per tick (the helix' snap is 1 m/s^4), a force of snap h^2 / 6 that holds the offset at
    # snap h^2 / (6 wn^2) = 1.04e-6 m (a little less: the snap turns at 1 rad/s)
    bound = H * H / (6.0 * WN * WN)
    assert 0.9 * bound < np.max(np.abs(f[:, REF_P:REF_P + 3] - s.pos)) <= bound
    assert np.max(np.abs(f[:, REF_V:REF_V + 3] - s.vel)) < 2 * WN * bound
    assert np.max(np.abs(f[:, REF_A:REF_A + 3] - s.acc)) < 2 * WN * WN * bound
    np.testing.assert_array_equal(f[:, 12:], refs[:, 12:])  # yaw passes as it is


def test_inside_the_limits_the_offset_is_the_critically_damped_solution():
    d0 = 0.01  # 1 cm: k d0 and 4 k^2 d0 well inside v_max and a_max
    t = np.arange(0.0, 3.0, H)
    f = _run(_rows(np.zeros((t.size, 3))), start=[d0, 0, 0, 0, 0, 0])
    e = np.exp(-WN * t)
    np.testing.assert_allclose(f[:, REF_P], d0 * (1.0 + WN * t) * e, rtol=0, atol=1e-14)
    np.testing.assert_allclose(f[:, REF_V], -d0 * WN * WN * t * e, rtol=0, atol=1e-13)
    np.testing.assert_allclose(f[:, REF_A], d0 * WN * WN * (WN * t - 1.0) * e, rtol=0, atol=1e-12)
    assert np.all(f[:, REF_P] > 0.0)  # no overshoot from rest
    assert np.all(f[:, REF_P + 1:REF_P + 3] == 0.0)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (1.0, -1.0, 0.5)])
def test_a_jump_is_followed_within_the_limits_and_without_overshoot(direction):
    u = np.asarray(direction) / np.linalg.norm(direction)
    amp = 3.0
    t = np.arange(0.0, 8.0, H)
    pos = np.where((t >= 0.5)[:, None], amp * u, 0.0)
    f = _run(_rows(pos))
    p, v, a = f[:, REF_P:REF_P + 3], f[:, REF_V:REF_V + 3], f[:, REF_A:REF_A + 3]
    s = p @ u  # along the jump
    np.testing.assert_allclose(p - np.outer(s, u), 0.0, atol=1e-12)  # on the line
    assert np.all(np.linalg.norm(v, axis=1) <= V_MAX * (1 + 1e-12))
    assert np.all(np.linalg.norm(a, axis=1) <= A_MAX * (1 + 1e-12))
    assert np.max(s) <= amp  # no overshoot
    assert np.all(np.diff(s) >= -1e-15)  # monotone
    # the first tick after the jump accelerates at a_max; the cruise reaches v_max
    k0 = np.argmax(t >= 0.5)
    assert np.linalg.norm(a[k0]) == pytest.approx(A_MAX, rel=1e-12)
    assert np.max(np.linalg.norm(v, axis=1)) == pytest.approx(V_MAX, rel=1e-6)
    # from the last tick outside the linear region on, the exact critically damped solution
    d, dv = s - amp, v @ u
    outside = np.nonzero(np.abs(K * d) > V_MAX)[0]
    j = outside[-1] + 1
    tt = t[j:] - t[j]
    ref = (d[j] + (dv[j] + WN * d[j]) * tt) * np.exp(-WN * tt)
    np.testing.assert_allclose(d[j:], ref, rtol=0, atol=1e-12)
    # with the velocity at its limit the tail starts at speed k |d| = wn |d| / 2 and its
    # deceleration peaks at wn v_max / e < a_max (at least 3 % of slack on the discrete grid)
    assert np.max(np.linalg.norm(a[j:], axis=1)) <= WN * V_MAX / np.e * 1.03
    assert abs(d[-1]) < 1e-4  # settled to 0.1 mm 7.5 s after a 3 m jump


def test_a_filter_started_off_the_path_starts_where_the_path_is():
    # not started, path start: the first sample is the path's own (a start off the path is
    # the plant's)
    f = _run(_rows(np.full((3, 3), 2.0)))
    np.testing.assert_array_equal(f[:, REF_P:REF_P + 3], 2.0)
    np.testing.assert_array_equal(f[:, REF_V:REF_A + 3], 0.0)


def test_the_shipped_filter_enters_a_moving_path_from_the_vehicle_at_rest():
    """The helix start (issue 18): the vehicle at rest at p(0) under a path at 1.41 m/s. The
    first sample is the vehicle's state; the filter joins the path within its limits
    (relative acceleration <= a_max) and ends on it."""
    assert tuned.PREFILTER_FROM_VEHICLE and CFG[C_PF + 8] == 1.0
    t = np.arange(0.0, 8.0, H)
    s = Helical().sample(t)
    refs = _rows(s.pos, s.vel, s.acc)
    refs[:, REF_J:REF_J + 3] = s.jerk
    x = np.zeros(13)
    x[:3], x[6] = s.pos[0], 1.0
    f = _run(refs, cfg=CFG, x=x)
    np.testing.assert_array_equal(f[0, REF_P:REF_P + 3], s.pos[0])
    np.testing.assert_array_equal(f[0, REF_V:REF_V + 3], 0.0)
    rel = f[:, REF_A:REF_A + 3] - s.acc
    assert np.max(np.linalg.norm(rel, axis=1)) <= A_MAX * (1 + 1e-9)
    assert np.max(np.linalg.norm(f[:, REF_P:REF_P + 3] - s.pos, axis=1)[-100:]) < 1e-4
    assert np.max(np.linalg.norm(rel, axis=1)[:10]) > 0.99 * A_MAX  # it was a jump
