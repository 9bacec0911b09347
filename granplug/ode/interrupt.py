"""Stopping a run cleanly on SIGINT (Ctrl-C) or SIGTERM.

While :func:`granplug.ode.solve` runs in the main thread, the first of these signals only asks
the run to stop: during the integration the driver finishes at the next sample (at the end of
the compiled batch in progress), with every sample so far; after it, the observers still
finish their files. Then :class:`granplug.errors.Interrupted` is raised. Nothing is raised
inside the integrator's compiled code, its callbacks or an observer's writing. A second signal
aborts at once, with the signal's default action, after the request's ``on_abort`` (if set)
has said what is left undone.

A caller that writes files of its own after the solve (the application's ``solution.npz`` and
``metrics.json``) installs one request before :func:`solve`, hands it over with
``solve(..., stop=request)`` and restores it once its writing is done, so that one request
covers the whole run.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Set by the first SIGINT or SIGTERM between :meth:`install` and :meth:`restore`: true
    once a signal asked the run to stop, ``signum`` being that signal. Whoever acts on it (by
    raising :class:`~granplug.errors.Interrupted`) sets ``honoured``; a signal that came too
    late for that is sent again when the handlers are restored, to whoever handles it then,
    so that no signal is dropped. ``on_abort(signum)``, if set, is called on the second
    signal, just before the process ends by it."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.honoured = False
        self.on_abort: Callable[[int], None] | None = None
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
        """Give SIGINT and SIGTERM back their previous handlers (and a signal no one acted on
        to the handler now in place)."""
        previous, self._previous = self._previous, {}
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        if previous and self and not self.honoured:
            self.honoured = True
            os.kill(os.getpid(), self.signum)

    def _handle(self, signum, frame) -> None:
        if not self:
            self.signum = signum
            return
        # the second signal: abort now, as if granplug had not been there
        for s in SIGNALS:
            signal.signal(s, signal.SIG_DFL)
        try:
            if self.on_abort is not None:
                self.on_abort(signum)
        finally:
            os.kill(os.getpid(), signum)
