"""Signals that end a run: SIGTERM as :class:`Terminated`, raised at once and again at the next
control period if the first raise was lost.

A Python signal handler runs between two bytecodes of whatever the main thread was doing. When
that is a finalizer or a weak-reference callback (``WeakValueDictionary._remove``, a ``__del__``),
an exception the handler raises is printed as "Exception ignored in ..." and dropped: the run goes
on driving the rig to its end. So the handler also records the request, and the control loop
(:class:`twin.run.loop.ControlLoop`) calls :func:`raise_if_terminated` every period: a lost
SIGTERM ends the run one period later, through the same unwinding (outputs zeroed, the run folder
closed, exit 143).

This module imports only the standard library (the loop may use it; it imports no simulator).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = [
    "Terminated",
    "handling_signal",
    "sigterm_as_interrupt",
    "raise_if_terminated",
]


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program was: it unwinds like Ctrl-C (outputs zeroed, the run
    folder closed) and the command line exits 143 (128 + 15) instead of 130."""


_pending = False
"""A SIGTERM was received and its :class:`Terminated` has not yet been seen by a control period."""


@contextmanager
def handling_signal(signum: int, handler: Any) -> Iterator[None]:
    """``handler`` for ``signum`` inside the block, the previous one after (no-op off the main
    thread, where Python cannot install handlers)."""
    try:
        previous = signal.signal(signum, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signum, previous)


def _raise_terminated(signum: int, frame: Any) -> None:
    global _pending
    _pending = True  # for raise_if_terminated, should this raise be dropped by a finalizer
    raise Terminated


def raise_if_terminated() -> None:
    """Raise :class:`Terminated` if a SIGTERM came and no control period has raised it since.

    Called by the loop once per period; a no-op (one global read) when no signal came.
    """
    global _pending
    if _pending:
        _pending = False
        raise Terminated


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Turn SIGTERM (``kill``) into :class:`Terminated` (a KeyboardInterrupt) so the run folder
    is closed cleanly and the outputs zeroed.

    A request whose raise was dropped and that no control period raised by the end of the block
    (it was lost outside the loop) is raised there, on the way out; a nested block (``reproduce``
    runs one per run) leaves a pending request to its caller, never clears it on entry.
    """
    global _pending
    try:
        with handling_signal(signal.SIGTERM, _raise_terminated):
            yield
    except Terminated:
        _pending = False  # delivered
        raise
    raise_if_terminated()
