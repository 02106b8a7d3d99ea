"""SIGTERM handled as Ctrl-C, for the commands that run worker processes (``picking-cli collect``,
``picking-cli eval``, the benchmarks that call them): ``kill`` or a scheduler's stop then stops the workers
and keeps what is finished, instead of ending the parent alone and leaving its workers playing on with nobody
to take their episodes."""

from __future__ import annotations

import contextlib
import signal


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread where Ctrl-C's KeyboardInterrupt would be."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Inside the block SIGTERM raises :class:`Terminated`; outside it the handler before is back. In a thread
    other than the main one (where signals cannot be set) it does nothing."""
    try:
        previous = signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # not the main thread
        previous = None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
