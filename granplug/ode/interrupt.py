"""Stopping a run cleanly on SIGINT (Ctrl-C) or SIGTERM.

While :func:`granplug.ode.solve` integrates in the main thread, the first of these signals only
asks the run to stop: the driver finishes at the next sample, with every sample so far, and
raises :class:`granplug.errors.Interrupted`. Nothing is raised inside the integrator's compiled
code or its callbacks. A second signal aborts at once, with the signal's default action.
"""

from __future__ import annotations

import os
import signal
import threading

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Set by the first SIGINT or SIGTERM between :meth:`install` and :meth:`restore`: true
    once a signal asked the run to stop, ``signum`` being that signal."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict = {}

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""

    @classmethod
    def install(cls) -> StopRequest:
        """Take over SIGINT and SIGTERM until :meth:`restore`. Outside the main thread, where
        Python cannot handle signals, nothing is taken over and the request never fires."""
        request = cls()
        if threading.current_thread() is threading.main_thread():
            request._previous = {s: signal.getsignal(s) for s in SIGNALS}
            for s in SIGNALS:
                signal.signal(s, request._handle)
        return request

    def restore(self) -> None:
        """Give SIGINT and SIGTERM back their previous handlers."""
        for s, h in self._previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        self._previous = {}

    def _handle(self, signum, frame) -> None:
        if self:  # the second signal: abort now, as if granplug had not been there
            for s in SIGNALS:
                signal.signal(s, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.signum = signum
