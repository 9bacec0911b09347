"""A third-party observer plugin with a fault, for the tests of how runs fail: its observer
raises where it is told to, or sends its own process SIGINT there (a real signal)."""

from __future__ import annotations

import os
import signal

from granplug import Observer, Option, hookimpl


class Faulty(Observer):
    """A third-party observer with a fault: it raises ``at`` its first call of that method,
    or (``signal``) sends this process SIGINT there instead."""

    name = "faulty"
    options = {
        "at": Option(str, "on_sample", "where it fails"),
        "signal": Option(bool, False, "send SIGINT instead of raising"),
    }

    def fail(self, where: str) -> None:
        if where != self.opts["at"] or getattr(self, "failed", False):
            return
        self.failed = True
        if self.opts["signal"]:
            os.kill(os.getpid(), signal.SIGINT)
        else:
            raise RuntimeError(f"broken in {where}")

    def on_start(self, system, problem):
        self.fail("on_start")

    def on_sample(self, t, state):
        self.fail("on_sample")

    def on_finish(self, solution):
        self.fail("on_finish")


class FaultyPlugin:
    @hookimpl
    def register_observers(self, register):
        register(Faulty)
