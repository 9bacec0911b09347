"""``solve(prob, alg, ...)``: the one driver loop every algorithm shares.

It asks the algorithm's stepper for each saved time in turn, stops exactly at preset times,
hands located events to their callbacks and restarts the stepper from the changed state, feeds
every saved sample to the observers while the integration runs, and keeps the samples saved so
far whatever goes wrong.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import math
import time
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np

from ..errors import Interrupted, ObserverError
from .algorithm import Algorithm, EventFunction
from .callbacks import (
    ContinuousCallback,
    Integrator,
    PresetTimeCallback,
    VectorContinuousCallback,
    flatten,
)
from .delivery import Delivery
from .interrupt import StopRequest
from .problem import ODEProblem, remake
from .progress import phase
from .progress import progress_bar as _progress_bar
from .registry import get_algorithm
from .solution import Event, Solution


# Other kinds of problem solve through functions registered for their type:
# ``@solve.register(EnsembleProblem)`` (granplug.ode.ensemble).
@functools.singledispatch
def solve(
    prob: ODEProblem,
    alg: Algorithm | str | None = None,
    *,
    saveat: float | Iterable[float] | None = None,
    callback: Any = None,
    rtol: float | None = None,
    atol: float | np.ndarray | None = None,
    observers: Iterable[Any] = (),
    save_samples: bool = True,
    progress: bool | str = "auto",
    dense: bool = False,
    observer_thread: bool = True,
    stop: StopRequest | None = None,
    **alg_options: Any,
) -> Solution:
    """Integrate ``prob`` with ``alg`` (an :class:`Algorithm`, a registered solver's name, or
    None for the default ``"cvode-adams"``).

    - ``saveat``: a spacing in s (samples at t0, t0+Δ, ..., t1) or explicit times; None saves
      t0 and t1 only.
    - ``callback``: added to the problem's own callbacks.
    - ``rtol``, ``atol``: tolerances; ``atol`` may be one value per component. They default to
      the problem's ``kwargs`` and then to 1e-6 and 1e-9.
    - ``observers``: objects with any of ``on_start(prob)``, ``on_sample(t, u)``,
      ``on_samples(ts, us)``, ``on_event(event)``, ``on_finish(solution)``, called during the
      run; ``u`` and ``us`` are only valid during the call (copy them to keep them). An
      observer with ``on_samples`` gets every sample through it, in batches (times ``ts`` (k,)
      in s, states ``us`` (k, n)): a whole batch when the stepper saves samples in compiled
      batches (the native CVODE), else one sample at a time. One without it gets
      ``on_sample`` once per sample, in order: simple observers need only that.
    - ``save_samples``: False keeps only the last sample in the solution (observers still see
      every one), so memory does not grow with the run's length.
    - ``progress``: a progress bar over simulated time; "auto" shows it when a run lasts over
      two seconds.
    - ``dense``: keep the integrator's own interpolant of every step (``solution.dense``, a
      :class:`~granplug.ode.dense.DenseOutput`), so that ``solution(t)`` is as accurate at
      any time as a sample saved there. Memory grows with the number of steps (a few
      state-sized rows per step: see :mod:`granplug.ode.dense`). Refused (ValueError) by an
      algorithm that cannot give its interpolant (``sksundae-*``).
    - ``observer_thread``: with compiled sample batches (the native CVODE), the observers get
      each batch on one worker thread while the integrator computes the next, so their work
      and the integration share the cores (:mod:`granplug.ode.delivery`); every observer still
      sees every sample and event in order, one call at a time, and ``on_start`` and
      ``on_finish`` run in the caller's thread. False calls them in the caller's thread, in
      turn with the integrator.

    - ``stop``: a :class:`~granplug.ode.interrupt.StopRequest` the caller installed and will
      restore, for signals to be handled alike over the caller's own writing after the solve;
      by default the solve installs one for itself.

    A failure of the integrator returns a solution with ``retcode == "Failure"`` holding every
    sample saved so far; a failing observer raises :class:`~granplug.errors.ObserverError`
    carrying that partial solution. Any other exception raised during the run (by a Python
    right-hand side or a callback's ``affect``) comes out as it is, with the partial solution
    as its ``solution`` attribute. Whatever ends the run, every observer whose ``on_start``
    ran gets ``on_finish``. In the main thread, SIGINT (Ctrl-C) or SIGTERM stops the run at
    the next sample (at the latest when the compiled batch in progress ends, the last one
    included): the observers finish as after a failure, and
    :class:`~granplug.errors.Interrupted` is raised carrying the solution so far
    (``retcode == "Interrupted"``); a signal while the observers write their files lets them
    finish, then raises it too. A second signal aborts at once.
    """
    opts = {**prob.kwargs}
    if rtol is not None:
        opts["rtol"] = rtol
    if atol is not None:
        opts["atol"] = atol
    rtol_v = float(opts.pop("rtol", 1e-6))
    atol_v = opts.pop("atol", 1e-9)
    _check_tolerances(rtol_v, atol_v)
    if isinstance(alg, str) or alg is None:
        alg = get_algorithm(alg or "cvode-adams")(**{**opts, **alg_options})
    elif alg_options or opts:
        alg = type(alg)(**{**alg.opts, **opts, **alg_options})

    t0, t1 = prob.tspan
    times = _sample_times(saveat, t0, t1)
    callbacks = flatten(prob.callback) + flatten(callback)
    presets = sorted(
        {
            (t, i)
            for i, cb in enumerate(callbacks)
            if isinstance(cb, PresetTimeCallback)
            for t in cb.times
            if t0 < t <= t1
        }
    )
    continuous, events = _event_function(callbacks)

    # callbacks may change the parameters (a wall freezes): work on a copy, so that solving a
    # problem twice gives the same answer; the copy used is ``solution.p``
    p = copy.deepcopy(prob.p)
    run_prob = prob if p is prob.p else _with_p(prob, p)
    observers = list(observers)
    n = prob.u0.size
    store = np.empty((len(times) if save_samples else 1, n))
    store.fill(0.0)  # touch the pages in one sweep: faulting them row by row is ~10x slower
    saved_t: list[float] = []
    record = _Recorder(store, saved_t, save_samples)
    sol = Solution(t=np.zeros(0), u=np.zeros((0, n)), prob=prob, alg=alg.name, p=p)
    sol.segments.append((t0, copy.deepcopy(p) if callbacks else p))

    wall0 = time.perf_counter()
    stepper = alg.stepper(run_prob, rtol=rtol_v, atol=atol_v, events=events)
    if dense:
        if not callable(getattr(stepper, "keep_dense", None)):
            _close(stepper)
            raise ValueError(
                f"{alg.name} cannot keep its dense output: solve with dense=False and save "
                "at the times wanted (saveat), or use cvode-adams, cvode-bdf or a scipy-* solver"
            )
        stepper.keep_dense()
    own_stop = stop is None
    if own_stop:
        stop = StopRequest.install()
    try:
        return _drive(
            sol,
            stepper,
            record,
            observers,
            times,
            (presets, callbacks, continuous),
            wall0=wall0,
            stop=stop,
            progress=progress,
            observer_thread=observer_thread,
        )
    finally:
        if own_stop:
            stop.restore()


def _drive(
    sol: Solution,
    stepper: Any,
    record: _Recorder,
    observers: list,
    times: np.ndarray,
    callbacks: tuple[list, list, list],
    *,
    wall0: float,
    stop: StopRequest,
    progress: bool | str,
    observer_thread: bool,
) -> Solution:
    """The driver loop of :func:`solve`, from the observers' start to their finish.
    ``callbacks`` are the preset times (time, callback index), the callbacks and the
    continuous callbacks' components."""
    prob, p = sol.prob, sol.p
    presets, callbacks, continuous = callbacks
    t0, t1 = prob.tspan
    n = prob.u0.size
    started: list = []  # the observers whose on_start ran: those that get on_finish
    deliver: Delivery | None = None
    bar = None
    t = t0
    retcode, message = "Success", ""
    try:
        for obs in observers:
            _call(obs, "on_start", prob, sol=sol)
            started.append(obs)
        stepper.reset(t0, prob.u0)
        batch = _Batch.make(stepper, n)
        threaded = observer_thread and batch is not None and bool(observers)
        if threaded:
            batch.buffers = 2  # the observers read one block while the integrator fills the other
        deliver = Delivery(observers, record, sol, threaded=threaded)
        bar = _progress_bar(progress, t0, t1, getattr(prob, "time_unit", None))
        i = 0
        if len(times) and times[0] == t0:
            record.save(t0, prob.u0)
            i = 1
            deliver.sample(t0, prob.u0)
        j = 0  # next preset
        last_root: dict[int, float] = {}
        root_tol = 1e-10 * (t1 - t0)
        while t < t1:
            if stop:  # SIGINT or SIGTERM: end here, at a sample, as after a failure
                break
            tstop = presets[j][0] if j < len(presets) else t1
            if batch is not None and i < len(times) and times[i] <= tstop:
                # the samples up to the next stop, in one compiled loop (no Python per sample)
                end = min(int(np.searchsorted(times, tstop, side="right")), i + batch.rows)
                out = record.block(end - i, batch)
                k, res = stepper.advance_batch(times, i, end, tstop, batch.t, out)
                if k:
                    # read before the turn, after which batch.t is the other block
                    reached = float(batch.t[k - 1])
                    record.save_block(batch.t[:k], out[:k])
                    deliver.samples(batch.t[:k], out[:k])
                    batch.turn()
                    i += k
                    if bar is not None:
                        bar.update(reached)
            else:
                tout = min(times[i], tstop) if i < len(times) else tstop
                res = stepper.advance(tout, tstop)
            if res.status == "fail":
                retcode, message = "Failure", res.message
                t = max(t, float(res.t))  # where the integrator gave up
                break
            t = res.t
            if res.status == "root":
                # after a restart at an event, the same zero can be found again a rounding
                # error later: that is not a new crossing
                fresh = [k for k in res.roots if t - last_root.get(k, -np.inf) > root_tol]
                if not fresh:
                    continue
                integ = Integrator(t=t, u=np.array(res.u), p=p)
                for k in fresh:
                    last_root[k] = t
                    cb, comp = continuous[k]
                    integ.info = {}
                    before = integ.u.copy()
                    if isinstance(cb, VectorContinuousCallback):
                        cb.affect(integ, comp)
                    else:
                        cb.affect(integ)
                    _event(
                        sol, deliver, Event(t, cb.name, comp, integ.info, before, integ.u.copy())
                    )
                if integ.terminated:
                    record.save(t, integ.u)
                    retcode = "Terminated"
                    break
                stepper.reset(t, integ.u)
                sol.segments.append((t, copy.deepcopy(p)))
                continue
            if i < len(times) and t >= times[i]:
                record.save(t, res.u)
                deliver.sample(t, res.u)
                i += 1
                if bar is not None:
                    bar.update(t)
            if j < len(presets) and t >= presets[j][0]:
                integ = Integrator(t=t, u=np.array(res.u), p=p)
                while j < len(presets) and presets[j][0] <= t:
                    cb = callbacks[presets[j][1]]
                    integ.info = {}
                    before = integ.u.copy()
                    cb.affect(integ)
                    _event(sol, deliver, Event(t, cb.name, 0, integ.info, before, integ.u.copy()))
                    j += 1
                stepper.reset(t, integ.u)
                sol.segments.append((t, copy.deepcopy(p)))
        deliver.drain()  # the observers have seen every sample before they finish
    except BaseException as err:
        # whatever raised (an observer, the user's right-hand side or callback, a signal's
        # KeyboardInterrupt outside granplug's handling): the observers still finish (a
        # recording closes and says the run failed), and the exception carries the solution
        if deliver is not None:
            if not isinstance(err, ObserverError):
                # the observers see every sample the solution keeps (one that fails on them
                # ends the solution there, and the first error is still the one raised)
                with contextlib.suppress(Exception):
                    deliver.drain()
            deliver.close()
        if bar is not None:
            bar.close(t)
        failed = "Interrupted" if isinstance(err, KeyboardInterrupt) else "Failure"
        why = str(err) if isinstance(err, ObserverError) else f"{type(err).__name__}: {err}"
        _finish(sol, record, stepper, wall0, failed, why, t)
        _close(stepper)
        for obs in started:  # the first error is the one reported
            with contextlib.suppress(Exception):
                _call(obs, "on_finish", sol, sol=sol)
        with contextlib.suppress(AttributeError, TypeError):  # an exception without __dict__
            err.solution = sol
        if stop and not isinstance(err, KeyboardInterrupt):
            # asked to stop as well: said so, for a caller that would carry on after a failure
            stop.honoured = True
            sol.retcode, sol.message = "Interrupted", f"interrupted by {stop.name}; {why}"
            raise Interrupted(stop.signum, solution=sol) from err
        if stop:
            stop.honoured = True
        raise
    deliver.close()
    if bar is not None:
        bar.close(t)  # the bar ends where the run did
    if stop:
        # asked to stop, in the middle or during the last batch: said so, never dropped
        was = f" (the solver had failed: {message})" if retcode == "Failure" else ""
        retcode, message = "Interrupted", f"interrupted by {stop.name}{was}"
    _finish(sol, record, stepper, wall0, retcode, message, t)
    _close(stepper)
    stopped_before = bool(stop)
    failure: ObserverError | None = None
    # the observers' pictures and files: a phase line, not seconds of silence after the bar.
    # A signal now lets every observer finish its files; a second one aborts.
    with phase("writing the observers' outputs", bool(bar and bar.shown and observers)):
        for obs in observers:
            try:
                _call(obs, "on_finish", sol, sol=sol)
            except ObserverError as err:
                failure = failure or err
    if stop and not stopped_before:
        sol.retcode = "Interrupted"
        sol.message = (
            f"interrupted by {stop.name} after the integration ended, while the observers "
            "wrote their files (each finished)"
        )
    if failure is not None:
        if sol.retcode == "Interrupted":
            sol.message += f"; {failure}"
        else:
            sol.retcode, sol.message = "Failure", str(failure)
    if stop:
        stop.honoured = True
        raise Interrupted(stop.signum, solution=sol, writing=not stopped_before) from failure
    if failure is not None:
        raise failure
    return sol


def _with_p(prob: ODEProblem, p: Any) -> ODEProblem:
    return remake(prob, p=p)


class _Recorder:
    def __init__(self, store: np.ndarray, saved_t: list[float], keep: bool):
        self.store, self.saved_t, self.keep = store, saved_t, keep
        self.count = 0

    def save(self, t: float, u: np.ndarray) -> None:
        if self.keep:
            if self.count == len(self.store):  # a terminal event adds one last sample
                self.store = np.concatenate([self.store, u[None, :]])
            else:
                self.store[self.count] = u
            self.saved_t.append(t)
        else:
            self.store[0] = u
            self.saved_t[:] = [t]
        self.count += 1

    def block(self, rows: int, batch: _Batch) -> np.ndarray:
        """Where the next ``rows`` samples go: straight into the store when it keeps them."""
        if self.keep and self.count + rows <= len(self.store):
            return self.store[self.count : self.count + rows]
        return batch.u[:rows]

    def save_block(self, ts: np.ndarray, us: np.ndarray) -> None:
        """Record samples ``us`` at times ``ts`` written by :meth:`block`'s array."""
        if self.keep:
            if not np.shares_memory(us, self.store):
                for t, u in zip(ts, us, strict=True):
                    self.save(float(t), u)
                return
            self.saved_t.extend(ts.tolist())
        else:
            self.store[0] = us[-1]
            self.saved_t[:] = [float(ts[-1])]
        self.count += len(ts)

    def truncate(self, drop: int, t: float, u: np.ndarray) -> None:
        """Forget the last ``drop`` samples; ``(t, u)`` is then the last one kept."""
        if drop:
            self.count -= drop
            if self.keep:
                del self.saved_t[-drop:]
            else:
                self.store[0] = u
                self.saved_t[:] = [t]

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        k = len(self.saved_t)
        return np.asarray(self.saved_t), self.store[:k]


def _finish(sol, record, stepper, wall0, retcode, message, t) -> None:
    sol.t, sol.u = record.arrays()
    sol.retcode, sol.message, sol.t_reached = retcode, message, float(t)
    dense_output = getattr(stepper, "dense_output", None)
    sol.dense = dense_output() if dense_output is not None else None
    if sol.dense is not None:
        sol.dense.t_end = float(t)
    sol.stats = {
        **stepper.stats(),
        "samples": record.count,
        "events": len(sol.events),
        "wall_time": time.perf_counter() - wall0,
    }


class _Batch:
    """Scratch rows for a stepper that saves samples in compiled batches
    (``advance_batch``): at most 256 samples, and at most 64 MB, per batch. With
    ``buffers = 2`` (observers on a worker thread) :meth:`turn` alternates two blocks, so the
    integrator fills one while the observers read the other."""

    ROWS, BYTES = 256, 64 * 2**20

    def __init__(self, rows: int, n: int):
        self.rows = rows
        self.buffers = 1
        self._n = n
        self._t: list[np.ndarray] = [np.empty(rows)]
        self._u: list[np.ndarray | None] = [None]
        self._current = 0

    @property
    def t(self) -> np.ndarray:
        return self._t[self._current]

    @property
    def u(self) -> np.ndarray:
        if self._u[self._current] is None:  # only used when the samples are not all kept
            self._u[self._current] = np.empty((self.rows, self._n))
        return self._u[self._current]

    def turn(self) -> None:
        """Switch to the next block (after handing the current one to the observers)."""
        if self.buffers > 1:
            while len(self._t) < self.buffers:
                self._t.append(np.empty(self.rows))
                self._u.append(None)
            self._current = (self._current + 1) % self.buffers

    @classmethod
    def make(cls, stepper, n: int) -> _Batch | None:
        # only where the stepper's callbacks are compiled: with Python ones, batching saves
        # nothing and would deliver samples later than they are computed
        if not callable(getattr(stepper, "advance_batch", None)) or not stepper.batches:
            return None
        return cls(max(1, min(cls.ROWS, cls.BYTES // (8 * n))), n)


def _close(stepper) -> None:
    # a stepper holding foreign memory (the native CVODE) frees it now, not at collection
    close = getattr(stepper, "close", None)
    if close is not None:
        close()


def _event(sol, deliver: Delivery, event: Event) -> None:
    sol.events.append(event)
    deliver.event(event)


def _call(obs, method, *args, sol, record=None) -> None:
    fn = getattr(obs, method, None)
    if fn is None:
        return
    try:
        fn(*args)
    except Exception as exc:  # noqa: BLE001 - re-raised with the observer's name
        name = getattr(obs, "name", None) or type(obs).__name__
        if record is not None:
            sol.t, sol.u = record.arrays()
        raise ObserverError(name, exc, solution=sol) from exc


def _check_tolerances(rtol: float, atol: float | np.ndarray) -> None:
    """Tolerances must be finite numbers ≥ 0 (a NaN would pass every comparison in CVODE and
    come back as a failure in its words)."""
    if not (math.isfinite(rtol) and rtol >= 0):
        raise ValueError(f"rtol must be a finite number ≥ 0, got {rtol!r}")
    a = np.asarray(atol, dtype=float)
    if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
        bad = a if a.ndim == 0 else a[~(np.isfinite(a) & (a >= 0))][0]
        raise ValueError(f"atol must hold finite numbers ≥ 0, got {float(bad)!r}")


def _sample_times(saveat, t0: float, t1: float) -> np.ndarray:
    if saveat is None:
        return np.array([t0, t1])
    if np.ndim(saveat) == 0 and not isinstance(saveat, Iterator):
        dt = float(saveat)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"saveat spacing must be a finite time > 0, got {saveat!r}")
        n = int(np.floor((t1 - t0) / dt * (1 + 1e-12))) + 1
        times = t0 + dt * np.arange(n)
        if t1 - times[-1] > 1e-9 * dt:
            times = np.append(times, t1)
        return times
    # an array as it is (a list of it would be a Python float per sample), any other iterable
    # read once
    given = saveat if isinstance(saveat, np.ndarray | list | tuple) else np.fromiter(saveat, float)
    times = np.unique(np.asarray(given, dtype=float))
    if not np.all(np.isfinite(times)):
        raise ValueError("saveat times must be finite numbers: got NaN or infinity")
    if times.size and (times[0] < t0 or times[-1] > t1):
        raise ValueError(f"saveat times must lie in [{t0}, {t1}]")
    return times


def _event_function(callbacks: list) -> tuple[list, EventFunction | None]:
    """Map the continuous callbacks onto one vector of conditions, component k -> (cb, comp)."""
    slots: list[tuple[Any, int]] = []
    dirs: list[int] = []
    parts: list[tuple[Any, int, int]] = []
    for cb in callbacks:
        if isinstance(cb, ContinuousCallback):
            parts.append((cb, len(slots), 1))
            slots.append((cb, 0))
            dirs.append(cb.direction)
        elif isinstance(cb, VectorContinuousCallback):
            parts.append((cb, len(slots), cb.n))
            slots.extend((cb, k) for k in range(cb.n))
            dirs.extend(cb.directions())
    if not slots:
        return slots, None
    # one compiled condition can serve CVODE directly; several would need a compiled
    # dispatcher over them, and then the Python g below is used
    native = parts[0][0].native if len(parts) == 1 else None

    def g(t, u, out, p):
        for cb, start, width in parts:
            if width == 1 and isinstance(cb, ContinuousCallback):
                out[start] = cb.condition(t, u, p)
            else:
                cb.condition(out[start : start + width], t, u, p)

    conditions = tuple(
        (cb.condition, width, isinstance(cb, VectorContinuousCallback)) for cb, _, width in parts
    )
    return slots, EventFunction(g, tuple(dirs), native, conditions)
