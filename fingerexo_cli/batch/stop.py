"""Clean stops: Ctrl-C asks a batch to stop, the batch cancels, kills running cases and writes what finished."""

from __future__ import annotations

import contextlib
import signal
import threading


@contextlib.contextmanager
def ctrl_c_deferred():
    """Hold a Ctrl-C until the block is done (starting worker processes: a KeyboardInterrupt half-way
    through would leave a child started that the pool does not know), then deliver it. Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pending:
            signal.raise_signal(signal.SIGINT)


class StopOnSigint:
    """First Ctrl-C: ask the loop to stop (it cancels, kills running cases and flushes). Second:
    KeyboardInterrupt. Only in the main thread (where signal handlers can be set)."""

    def __init__(self):
        self.event = threading.Event()
        self._previous = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.event.is_set():
            raise KeyboardInterrupt
        self.event.set()

    def hold(self) -> None:
        """While flushing: further Ctrl-C only sets the flag."""
        if self._previous is not None:
            signal.signal(signal.SIGINT, lambda signum, frame: self.event.set())

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False
