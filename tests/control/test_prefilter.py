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
CFG_PATH[C_PF + prefilter.START] = 0.0  # starts at the path's first sample
V_MAX, A_MAX, K = tuned.PREFILTER_V_MAX, tuned.PREFILTER_A_MAX, tuned.PREFILTER_GAIN
WN = 2.0 * K
ENTRY = tuned.prefilter_entry(P)  # the entry's factor on both limits
LEAD = np.asarray(tuned.lead())  # [s] per axis: the acceleration taken that far ahead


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
    assert CFG[C_PF + prefilter.START] == (1.0 if tuned.PREFILTER_FROM_VEHICLE else 0.0)
    # the entry scales both limits: the same ratio, so the entry does not overshoot either
    assert CFG[C_PF + prefilter.ENTRY] == ENTRY > 1.0
    assert CFG[C_PF + prefilter.LEAD:C_PF + prefilter.LEAD + 3].tolist() == LEAD.tolist()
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
    # the acceleration is the path's taken LEAD ahead (x, y: the attitude lag; z: none)
    lead_acc = s.acc + LEAD * s.jerk
    assert np.max(np.abs(f[:, REF_A:REF_A + 3] - lead_acc)) < 2 * WN * WN * bound
    assert np.max(np.abs(f[:, REF_A] - s.acc[:, 0])) > 0.9 * LEAD[0]  # |j_x| = 1 m/s^3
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


def _helix_start(extra_jump_at=None):
    t = np.arange(0.0, 8.0, H)
    s = Helical().sample(t)
    pos = s.pos.copy()
    if extra_jump_at is not None:
        pos[t >= extra_jump_at, 0] += 1.0
    refs = _rows(pos, s.vel, s.acc)
    refs[:, REF_J:REF_J + 3] = s.jerk
    x = np.zeros(13)
    x[:3], x[6] = s.pos[0], 1.0
    pst = prefilter.state_block()
    wk = np.zeros(prefilter.N_PF_WORK)
    f, phase = [], []
    for r in refs:
        f.append(prefilter.step(CFG, pst, x, r, H, wk).copy())
        phase.append(pst[6])
    f = np.array(f)
    rel = f[:, REF_A:REF_A + 3] - s.acc - LEAD * s.jerk  # the offset's acceleration
    return t, s, pos, f, rel, np.array(phase)


def test_the_shipped_filter_enters_a_moving_path_from_the_vehicle_at_rest():
    """The helix start (issue 18): the vehicle at rest at p(0) under a path at 1.41 m/s. The
    first sample is the vehicle's state; the filter joins the path with its limits times the
    entry factor (relative acceleration <= ENTRY a_max: 0.3 of the vehicle's horizontal
    acceleration at the tilt limit), its offset just over v0^2 / (2 ENTRY a_max), and ends
    on it."""
    assert tuned.PREFILTER_FROM_VEHICLE and CFG[C_PF + prefilter.START] == 1.0
    t, s, pos, f, rel, phase = _helix_start()
    np.testing.assert_array_equal(f[0, REF_P:REF_P + 3], s.pos[0])
    np.testing.assert_array_equal(f[0, REF_V:REF_V + 3], 0.0)
    a_rel = np.linalg.norm(rel, axis=1)
    assert np.max(a_rel) <= ENTRY * A_MAX * (1 + 1e-9)
    assert np.min(a_rel[:20]) > 0.999 * ENTRY * A_MAX  # the entry's limit, not the jumps'
    v0 = np.linalg.norm(s.vel[0])
    gap = np.max(np.linalg.norm(f[:, REF_P:REF_P + 3] - s.pos, axis=1))
    # the offset's speed v0 stopped at ENTRY a_max: at least v0^2 / (2 ENTRY a_max) = 19.6 cm
    # (the linear region alone would give v0 / (e wn) = 13 cm; the unscaled limits 50 cm)
    assert v0 ** 2 / (2 * ENTRY * A_MAX) < gap < 1.02 * v0 ** 2 / (2 * ENTRY * A_MAX)
    assert np.max(np.linalg.norm(f[:, REF_P:REF_P + 3] - s.pos, axis=1)[-100:]) < 1e-4
    # the entry ends (phase 2 -> 1) once, inside the unscaled limits' linear region
    end = np.argmax(phase == 1.0)
    assert phase[0] == 2.0 and np.all(phase[end:] == 1.0) and 0 < end < 100
    assert a_rel[end] <= A_MAX and np.max(a_rel[end:]) <= A_MAX * (1 + 1e-9)


def test_after_the_entry_a_jump_gets_the_unscaled_limits():
    t, s, pos, f, rel, phase = _helix_start(extra_jump_at=4.0)
    k0 = np.argmax(t >= 4.0)
    assert phase[k0 - 1] == 1.0
    a_rel = np.linalg.norm(rel, axis=1)
    assert a_rel[k0] == pytest.approx(A_MAX, rel=1e-9)
    assert np.max(a_rel[k0:]) <= A_MAX * (1 + 1e-9)
    v_rel = np.linalg.norm(f[:, REF_V:REF_V + 3] - s.vel, axis=1)
    assert np.max(v_rel[k0:]) <= V_MAX * (1 + 1e-6)


def test_started_at_the_path_there_is_no_entry():
    pst = prefilter.state_block()
    prefilter.step(CFG_PATH, pst, np.zeros(13), _rows(np.ones((1, 3)))[0], H,
                   np.zeros(prefilter.N_PF_WORK))
    assert pst[6] == 1.0


def test_bad_entry_or_lead_is_refused():
    with pytest.raises(ValueError, match="entry must be >= 1"):
        prefilter.cfg_block(H, 1.0, 2.0, 2.0, True, 0.5)
    with pytest.raises(ValueError, match="lead must be three times >= 0"):
        prefilter.cfg_block(H, 1.0, 2.0, 2.0, True, 2.0, (0.1, -0.1, 0.0))
