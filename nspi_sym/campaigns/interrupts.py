"""Ctrl-C and SIGTERM during a campaign: never cut a write in half, never lose the request.

:class:`Interrupts` replaces the SIGINT and SIGTERM handlers while a campaign runs. Outside a
held section a signal raises ``KeyboardInterrupt`` at once (the trial in progress is abandoned;
finished trials are on disk). Inside :meth:`Interrupts.held` (storing a trial, writing
campaign.json or summary.json) the signal is only recorded and raised when the section ends.
Python runs signal handlers in the main thread whichever OS thread received the signal, so
this holds in a process with sampler threads too (blocking the signal with ``pthread_sigmask``
would not: another thread would take it). A ``KeyboardInterrupt`` swallowed where Python cannot
propagate it (a finaliser, a callback) is raised again at the next :meth:`check`, so a request
is never lost.
"""

from __future__ import annotations

import contextlib
import signal
import threading


class Interrupts:
    """Context manager owning SIGINT/SIGTERM for a campaign (see the module docstring)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested: int | None = None
        self._depth = 0
        self._old: dict = {}

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()

    def _handler(self, signum, frame) -> None:
        self.requested = signum
        if self._depth == 0:
            raise KeyboardInterrupt

    def check(self) -> None:
        """Raise ``KeyboardInterrupt`` if an interrupt was requested (and perhaps swallowed)."""
        if self.requested is not None:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def held(self, check: bool = True):
        """A section no interrupt cuts; a request made meanwhile is raised at its end (``check``)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if check and self._depth == 0:
            self.check()
