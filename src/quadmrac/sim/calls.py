"""Calls by address: a compiled runner calls a law's tick, its log and the estimator through a
table of addresses it is given at run time, not by name.

Why: Numba compiles each function into a library of its own and, when a function calls
another by name, links the callee's code (with everything it calls) into the caller's library,
optimises it again and generates its machine code again. A flight loop calls the command,
which called each stack's two law ticks and the estimator: the EKF and the laws were generated
three times per stack (their own library, the command's, the loop's), and each stack had a
loop of its own (docs/benchmarks.md, "Compile"). Called by address, a callee is compiled once,
on its own (for the argument types its caller passes), and every caller only calls a pointer:
one flight loop and one command for every stack and every world, with or without the sensors.

A call table (:func:`table`) is an int64 array (N, 2) of rows (address, signature digest), or
those 2N numbers in a C-contiguous 1-d array (the gym's kernels carry it in their integer
configuration: a 31st argument would be ``*args`` to Numba's inliner); a row of zeros is
nothing to call (a level without a log, a flight without the estimator). :func:`call_at` (a
tick, the estimator: a row of zeros raises) and :func:`call_if_any` (a log: a row of zeros
calls nothing) check, at every call, the row's digest against the digest of the argument
types the call is compiled with, and raise :class:`CallTableError` on a difference (an address
taken for other types would call code with the wrong argument layout). The addresses are
this process's (and its forked children's): :data:`TOKEN` tells a runner that keeps a table
whether it was made here. The call is Numba's own
(its calling convention, as a direct call: exceptions propagate, the callee's reference
counting is its own), through a pointer; a direct call was not inlined either (the laws and
the estimator were compiled ``forceinline=False``).
"""

from __future__ import annotations

import hashlib
import uuid

import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


class CallTableError(RuntimeError):
    """A call table's row was made for other argument types than the call passes, or is
    missing or empty where a call is required."""


# this process's token: a call table's addresses are valid in the process that made it and in
# its forked children (which inherit the token too), never in another (a new import: a new
# token); runners that keep a table check it (gym.fleet, interop.rotorpy)
TOKEN = uuid.uuid4().hex


def digest(argtypes) -> int:
    """The digest of a tuple of Numba types (a positive int64): what a row and a call compare."""
    text = ", ".join(str(t) for t in argtypes)
    return int.from_bytes(hashlib.sha1(text.encode()).digest()[:8], "little") >> 1


def address(dispatcher, argtypes) -> tuple[int, int]:
    """(address, digest) of ``dispatcher`` compiled (or loaded from the disk cache) for
    ``argtypes`` (a tuple of Numba types). The function must return nothing."""
    argtypes = tuple(argtypes)
    if not hasattr(dispatcher, "get_compile_result"):
        raise TypeError(f"{dispatcher!r} is not a compiled function (numba.njit): a runner "
                        "calls a law's tick and log, and the estimator, by address")
    dispatcher.compile(argtypes)
    cres = dispatcher.overloads[argtypes]
    name = getattr(dispatcher, "__qualname__", repr(dispatcher))
    if cres.signature.return_type != types.none:
        raise TypeError(f"{name} returns {cres.signature.return_type}: a function called by "
                        "address must return nothing")
    addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
    if not addr:
        raise CallTableError(f"{name}: Numba gave no address for its code")
    return addr, digest(argtypes)


def table(rows) -> np.ndarray:
    """A call table from a list of (dispatcher, argtypes) or None (nothing to call)."""
    out = np.zeros((len(rows), 2), dtype=np.int64)
    for i, row in enumerate(rows):
        if row is not None:
            out[i] = address(*row)
    return out


def _caller(optional: bool):
    def call(typingctx, calls, i, args):
        if not (isinstance(args, types.BaseTuple) and isinstance(i, types.Integer)
                and isinstance(calls, types.Array) and calls.dtype == types.int64
                and calls.ndim in (1, 2) and calls.layout == "C"):
            return None
        argtys = tuple(args)
        want = digest(argtys)

        def codegen(context, builder, sig, llargs):
            table_ty = sig.args[0]
            ary = context.make_array(table_ty)(context, builder, llargs[0])
            i64 = context.get_value_type(types.int64)
            index = context.cast(builder, llargs[1], sig.args[1], types.int64)
            size = builder.extract_value(ary.shape, 0)  # entries: rows x 2, or a flat table's
            last = builder.add(builder.mul(index, i64(2)), i64(1))
            bad = builder.icmp_unsigned(">=", last, size if table_ty.ndim == 1 else
                                        builder.mul(size, i64(2)))
            if table_ty.ndim == 2:
                bad = builder.or_(bad, builder.icmp_signed(
                    "!=", builder.extract_value(ary.shape, 1), i64(2)))
            with builder.if_then(bad, likely=False):
                context.call_conv.return_user_exc(
                    builder, CallTableError, ("a call table has no row for this call",))
            row = builder.mul(index, i64(2))
            addr = builder.load(builder.gep(ary.data, [row]))
            dig = builder.load(builder.gep(ary.data, [builder.add(row, i64(1))]))
            if not optional:
                with builder.if_then(cgutils.is_null(builder, addr), likely=False):
                    context.call_conv.return_user_exc(
                        builder, CallTableError,
                        ("an empty call table row where a call is required",))
            with builder.if_then(cgutils.is_not_null(builder, addr)):
                with builder.if_then(builder.icmp_signed("!=", dig, i64(want)), likely=False):
                    context.call_conv.return_user_exc(
                        builder, CallTableError,
                        ("a call table row was made for other argument types than the call's",))
                fnty = context.call_conv.get_function_type(types.none, argtys)
                fn = builder.inttoptr(addr, fnty.as_pointer())
                values = cgutils.unpack_tuple(builder, llargs[2], len(argtys))
                status, _ = context.call_conv.call_function(builder, fn, types.none, argtys,
                                                            values)
                with cgutils.if_unlikely(builder, status.is_error):
                    context.call_conv.return_status_propagate(builder, status)
            return context.get_dummy_value()

        return types.none(calls, i, args), codegen

    call.__name__ = "call_if_any" if optional else "call_at"
    call.__doc__ = ("``calls[i]``'s function called with the tuple ``args`` (a row of zeros: "
                    + ("nothing is called" if optional else "CallTableError") + "); raises "
                    "CallTableError if the row was made for other argument types")
    return intrinsic(call)


call_at = _caller(False)  # a tick, the estimator: their row must be there
call_if_any = _caller(True)  # a log: a law may have none
