"""Calls by address (sim/calls.py): a call through a call table is the direct call, a row made
for other argument types is refused, and one flight loop flies every stack."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit, typeof, types

from quadmrac import QuadrotorParams, load_scenario, simulate
from quadmrac.control.law import make_law
from quadmrac.sim import loop
from quadmrac.sim.calls import CallTableError, address, call_at, call_if_any, digest, table


@njit(cache=False)
def _tick(law, x, ref, out):
    if x[0] > 1e9:
        raise ValueError("x[0] too large")
    for i in range(out.shape[0]):
        out[i] = law.cfg[i] * x[i] + ref[i]
    law.state[0] += 1.0


@njit(cache=False)
def _returns(law, x, ref, out):
    return out[0]


@njit(cache=False, _nrt=False)
def _caller(calls, row, law, x, ref, out, n):
    for k in range(n):
        call_at(calls, row, (law, x, ref[k % ref.shape[0]], out))


def _args():
    law = make_law(1, 2, np.arange(4.0) + 1.0, np.zeros(2))
    return law, np.array([1.0, 2.0, 3.0, 4.0]), np.arange(12.0).reshape(3, 4), np.zeros(4)


def _sig(law, x, ref, out):
    return (typeof(law), typeof(x), typeof(ref).copy(ndim=1), typeof(out))


def test_a_call_by_address_is_the_direct_call():
    law, x, ref, out = _args()
    calls = table([None, (_tick, _sig(law, x, ref, out))])
    _caller(calls, 1, law, x, ref, out, 5)  # rows 0, 1, 2, 0, 1 of ref; the last: row 1
    assert out.tolist() == [1.0 * 1 + 4, 2.0 * 2 + 5, 3.0 * 3 + 6, 4.0 * 4 + 7]
    assert law.state[0] == 5.0  # the callee's writes stay


def test_the_callees_exception_reaches_the_caller():
    law, x, ref, out = _args()
    calls = table([(_tick, _sig(law, x, ref, out))])
    x[0] = 2e9
    with pytest.raises(ValueError, match="x\\[0\\] too large"):
        _caller(calls, 0, law, x, ref, out, 1)


def test_a_row_for_other_argument_types_or_no_row_is_refused():
    law, x, ref, out = _args()
    other = (typeof(law), typeof(x), typeof(ref).copy(ndim=1, layout="A"), typeof(out))
    assert digest(other) != digest(_sig(law, x, ref, out))
    calls = table([(_tick, other)])
    with pytest.raises(CallTableError, match="other argument types"):
        _caller(calls, 0, law, x, ref, out, 1)
    with pytest.raises(CallTableError, match="no row"):
        _caller(calls, 1, law, x, ref, out, 1)
    assert out.tolist() == [0.0] * 4  # nothing was called


def test_only_a_compiled_function_that_returns_nothing_is_called_by_address():
    law, x, ref, out = _args()
    with pytest.raises(TypeError, match="must return nothing"):
        address(_returns, _sig(law, x, ref, out))
    with pytest.raises(TypeError, match="not a compiled function"):
        address(lambda *a: None, _sig(law, x, ref, out))
    addr, dig = address(_tick, _sig(law, x, ref, out))
    assert addr > 0 and dig == digest(_sig(law, x, ref, out)) > 0
    assert types.none(*_sig(law, x, ref, out)).args in _tick.overloads


def test_one_flight_loop_flies_every_stack_with_and_without_sensors():
    from quadmrac.campaign.suite import load_suite

    quick = load_suite("quick").scenarios
    ideal, vio = quick[("ideal", "helical")][0], quick[("vio", "helical")][0]
    assert ideal.sensing is None and vio.sensing is not None
    fly = loop.kernels()[0]
    for stack in ("lqr", "mrac", "se3"):
        for sc in (ideal, vio):
            log = simulate(sc, stack, duration=0.3, profile="tuned")
            assert log.diverged_reason == "" and log.state.shape[0] > 10
    assert loop.kernels() is loop.kernels("any stack", None, False)
    assert len(fly.overloads) == 1  # one compiled loop for three stacks, sensed or not


def test_a_call_table_is_made_once_per_function_and_argument_kind():
    from types import SimpleNamespace

    from quadmrac.sim.step import CALL_POSITION_TICK, call_table

    law, x, ref, out = _args()
    spec = SimpleNamespace(tick=_tick, log_into=None)
    a = call_table(spec, None, law, law, ref)
    assert call_table(spec, None, law, law, ref.copy()) is a  # the same kinds: reused
    view = np.arange(24.0).reshape(3, 8)[:, ::2]  # rows of another layout: another type
    b = call_table(spec, None, law, law, view)
    assert b is not a and b[CALL_POSITION_TICK, 1] != a[CALL_POSITION_TICK, 1]
    assert b[CALL_POSITION_TICK, 1] == digest((typeof(law), types.float64[::1],
                                               typeof(view).copy(ndim=1), types.float64[::1]))


@njit(cache=False, _nrt=False)
def _caller_optional(calls, row, law, x, ref, out):
    call_if_any(calls, row, (law, x, ref[0], out))


def test_an_empty_row_raises_where_a_call_is_required_and_calls_nothing_for_a_log():
    law, x, ref, out = _args()
    calls = np.zeros((2, 2), dtype=np.int64)
    with pytest.raises(CallTableError, match="empty call table row"):
        _caller(calls, 0, law, x, ref, out, 1)
    _caller_optional(calls, 1, law, x, ref, out)
    assert out.tolist() == [0.0] * 4
    with pytest.raises(CallTableError, match="no row"):  # a table of another width
        _caller(np.zeros((4, 3), dtype=np.int64), 0, law, x, ref, out, 1)
    flat = table([(_tick, _sig(law, x, ref, out))]).ravel()  # the gym's flat form
    _caller(np.ascontiguousarray(flat), 0, law, x, ref, out, 1)
    assert out.tolist() == [1.0 + 0, 4.0 + 1, 9.0 + 2, 16.0 + 3]


def test_a_shipped_law_loaded_from_the_disk_cache_has_an_address():
    from quadmrac.control import lqr

    law = lqr.POSITION.build(QuadrotorParams(), 0.01, np.zeros(13), None)
    sig = (typeof(law), types.float64[::1], types.float64[::1], types.float64[::1])
    addr, dig = address(lqr.POSITION.tick, sig)
    assert addr > 0 and dig == digest(sig)


def test_a_batch_flies_a_law_with_read_only_arrays_as_one_flight(monkeypatch):
    """The batch's call table is made for what the batch passes (its stacked, writable
    copies), not for the first flight's own arrays (here a read-only cfg)."""
    from quadmrac import simulate_batch
    from quadmrac.sim import simulate as S

    prepare = S._prepare

    def read_only(*a, **k):
        prep = prepare(*a, **k)
        prep["pos_law"].cfg.flags.writeable = False
        return prep

    monkeypatch.setattr(S, "_prepare", read_only)
    sc = load_scenario("helical")
    one = simulate(sc, "lqr", duration=0.5, profile="tuned")
    many = simulate_batch([sc, sc], "lqr", duration=0.5, profile="tuned")
    assert np.array_equal(one.state, many[0].state) and np.array_equal(one.state, many[1].state)


def test_a_runner_remakes_its_call_table_for_another_process(monkeypatch):
    """A Gymnasium env keeps its call table (the addresses in its integer configuration); in
    another process (another TOKEN: a pickled env unpickled elsewhere) it makes it again
    before its next step, and flies on as the env that never moved."""
    pytest.importorskip("gymnasium")
    from quadmrac.gym import QuadmracTrackEnv
    from quadmrac.gym import kernels as K
    from quadmrac.sim import calls

    sc = load_scenario("helical").with_(duration=1.0)
    moved, stayed = (QuadmracTrackEnv(sc, inner="lqr", init_noise=0.0) for _ in range(2))
    for env in (moved, stayed):
        env.reset(seed=0)
        env.step(np.zeros(3))
    good = moved.fleet.icfg[K.I_CALLS:K.N_ICFG].copy()
    assert good[0] > 0 and good[1] > 0  # the position tick's address and digest
    monkeypatch.setattr(calls, "TOKEN", "another process")
    moved.fleet.icfg[K.I_CALLS:K.N_ICFG] = 12345  # what the old process's addresses are here
    for _ in range(5):
        moved.step(np.zeros(3))
        stayed.step(np.zeros(3))
    assert np.array_equal(moved.fleet.icfg[K.I_CALLS:K.N_ICFG], good)
    assert np.array_equal(moved.state, stayed.state)
