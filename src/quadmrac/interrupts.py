"""An interrupt a command received, kept where its long loops can see it.

The commands' signal handlers (``quadmrac.cli`` for SIGINT and SIGTERM, the campaign engine's
for SIGTERM) raise KeyboardInterrupt wherever the main thread is. When that is inside a
garbage collector's callback or a ``__del__``, Python prints "Exception ignored" and goes on:
the interrupt is lost (seen: Ctrl-C during distributed's GC callback, and the bench ran to its
end). So a handler also records the signal here (:func:`record`), and the loops that write
results check it at each step (:func:`check`: the campaign engine, per batch written)."""

from __future__ import annotations

_PENDING: list = []


def record(signum: int) -> None:
    """Note that ``signum`` interrupted the command (called by a signal handler)."""
    _PENDING.append(signum)


def clear() -> None:
    """Forget a recorded interrupt (a command or a run starts)."""
    _PENDING.clear()


def check() -> None:
    """Raise KeyboardInterrupt if an interrupt was recorded (its raise may have been lost)."""
    if _PENDING:
        raise KeyboardInterrupt
