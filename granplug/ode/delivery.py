"""Handing samples and events to the observers, in order: in the driver's thread, or on one
worker thread beside the integrator.

With compiled sample batches (the native CVODE) the integrator holds no GIL while it computes
a batch, so the observers' work on one batch (energies, front maxima, a recording's columns)
can run on a second core while the integrator computes the next: :class:`Delivery` with
``threaded=True``. Every observer still sees every sample and event in order, from one thread
at a time (the worker), and ``on_start``/``on_finish`` stay in the caller's thread. At most one
batch waits for the observers: the driver waits for batch n−1 to be delivered before it hands
over batch n, so memory does not grow and a batch's rows are not reused while an observer
reads them (the driver alternates two scratch blocks; see ``solve._Batch``).

A failing observer stops the run as if the samples were delivered in the driver's thread: the
solution ends at the sample (``on_sample``) or batch (``on_samples``) it failed on, whatever the
integrator computed after it, and :class:`~granplug.errors.ObserverError` names it.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from ..errors import ObserverError


class _Failure:
    """An observer's exception, and where the solution it leaves ends: ``keep`` samples, the
    last one ``(t, u)`` (needed when only the last sample is kept)."""

    def __init__(self, name: str, exc: BaseException, keep: int, t: float, u: np.ndarray):
        self.name, self.exc, self.keep, self.t, self.u = name, exc, keep, t, u


def _name(obs: Any) -> str:
    return getattr(obs, "name", None) or type(obs).__name__


class Delivery:
    """Calls the observers' ``on_samples``/``on_sample``/``on_event`` for the driver.

    ``record`` is the driver's store of saved samples (its ``count`` the number saved; its
    ``truncate(drop, t, u)`` and ``arrays()`` used on a failure) and ``sol`` the solution
    being built, which an :class:`ObserverError` carries."""

    def __init__(self, observers: list, record: Any, sol: Any, threaded: bool = False):
        self.observers = observers
        self.batch_observers = [o for o in observers if getattr(o, "on_samples", None)]
        self.single = [
            o
            for o in observers
            if not getattr(o, "on_samples", None) and getattr(o, "on_sample", None)
        ]
        self.event_observers = [o for o in observers if getattr(o, "on_event", None)]
        self.record, self.sol = record, sol
        self.threaded = threaded and bool(observers)
        self._pool = (
            ThreadPoolExecutor(1, thread_name_prefix="granplug-observers")
            if self.threaded
            else None
        )
        self._pending: Future | None = None
        self._failure: _Failure | None = None

    # --- what the driver hands over -------------------------------------------------------
    def samples(self, ts: np.ndarray, us: np.ndarray) -> None:
        """A batch ``us`` (k, n) at times ``ts`` (k,), just saved (``record.count`` counts it).
        Threaded, the arrays must stay untouched until the next call of this object."""
        if not (self.batch_observers or self.single):
            return
        self._run(self._samples, ts, us, self.record.count)

    def sample(self, t: float, u: np.ndarray) -> None:
        """One sample, just saved; ``u`` is copied when delivered later."""
        if not (self.batch_observers or self.single):
            return
        if self.threaded:
            u = np.array(u)
        self._run(self._samples, np.array([t]), u[None, :], self.record.count)

    def event(self, event: Any) -> None:
        """A callback fired (the event holds copies of the state)."""
        if self.event_observers:
            self._run(self._event, event, self.record.count)

    def drain(self) -> None:
        """Wait until every observer has had everything handed over; raise the
        :class:`ObserverError` of an observer that failed."""
        if self._pending is not None:
            self._pending.result()
            self._pending = None
        self._raise()

    def close(self) -> None:
        """Stop the worker thread (what it was given is finished, nothing more is started)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            self._pending = None

    # --- the work ---------------------------------------------------------------------------
    def _run(self, fn: Callable, *args: Any) -> None:
        if self._pool is None:
            fn(*args)
            self._raise()
            return
        # one batch at a time waits for the observers: hand this one over once the last is done
        previous, self._pending = self._pending, None
        if previous is not None:
            previous.result()
        self._raise()
        self._pending = self._pool.submit(fn, *args)

    def _samples(self, ts: np.ndarray, us: np.ndarray, end: int) -> None:
        if self._failure is not None:
            return
        for obs in self.batch_observers:
            try:
                obs.on_samples(ts, us)
            except Exception as exc:  # noqa: BLE001 - re-raised as ObserverError
                self._failure = _Failure(_name(obs), exc, end, float(ts[-1]), np.array(us[-1]))
                return
        if not self.single:
            return
        k = len(ts)
        for m in range(k):
            t, u = float(ts[m]), us[m]
            for obs in self.single:
                try:
                    obs.on_sample(t, u)
                except Exception as exc:  # noqa: BLE001
                    # as if sampled one by one: the solution ends at the sample that failed
                    self._failure = _Failure(_name(obs), exc, end - (k - m - 1), t, np.array(u))
                    return

    def _event(self, event: Any, end: int) -> None:
        if self._failure is not None:
            return
        for obs in self.event_observers:
            try:
                obs.on_event(event)
            except Exception as exc:  # noqa: BLE001
                self._failure = _Failure(_name(obs), exc, end, float(event.t), event.u_after)
                return

    def _raise(self) -> None:
        failure = self._failure
        if failure is None:
            return
        record, sol = self.record, self.sol
        if record.count > failure.keep:
            record.truncate(record.count - failure.keep, failure.t, failure.u)
        sol.t, sol.u = record.arrays()
        raise ObserverError(failure.name, failure.exc, solution=sol) from failure.exc
