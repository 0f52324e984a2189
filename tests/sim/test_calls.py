"""Calls by address (sim/calls.py): a call through a call table is the direct call, a row made
for other argument types is refused, and one flight loop flies every stack."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit, typeof, types

from quadmrac import simulate
from quadmrac.control.law import make_law
from quadmrac.sim import loop
from quadmrac.sim.calls import CallTableError, address, call_at, digest, table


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
    out[:] = -1.0
    _caller(calls, 0, law, x, ref, out, 3)  # a row of zeros: nothing called
    assert out.tolist() == [-1.0] * 4 and law.state[0] == 5.0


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
