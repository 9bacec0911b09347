"""``solve(prob, alg, ...)``: the one driver loop every algorithm shares.

It asks the algorithm's stepper for each saved time in turn, stops exactly at preset times,
hands located events to their callbacks and restarts the stepper from the changed state, feeds
every saved sample to the observers while the integration runs, and keeps the samples saved so
far whatever goes wrong.
"""

from __future__ import annotations

import contextlib
import copy
import difflib
import functools
import math
import time
from collections.abc import Generator, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import Interrupted, ObserverError, ScenarioError
from .algorithm import Algorithm, EventFunction
from .callbacks import (
    ContinuousCallback,
    DiscreteCallback,
    Integrator,
    PresetTimeCallback,
    SavingCallback,
    TerminateSteadyState,
    VectorContinuousCallback,
    flatten,
)
from .delivery import Delivery
from .interrupt import StopRequest
from .keywords import OPTION_ALIASES, SOLVE_KEYWORDS, TOLERANCE_ALIASES, tolerance_names
from .problem import ODEProblem, remake
from .progress import phase
from .progress import progress_bar as _progress_bar
from .registry import get_algorithm
from .retcode import ReturnCode, failure_code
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
    tstops: Iterable[float] | None = None,
    save_idxs: Any = None,
    save_everystep: bool | None = None,
    **alg_options: Any,
) -> Solution:
    """Integrate ``prob`` with ``alg`` (an :class:`Algorithm`, a registered solver's name, or
    None for the default ``"cvode-adams"``).

    - ``saveat``: a spacing in s (samples at t0, t0+Δ, ..., t1) or explicit times; None saves
      t0 and t1 only (unless ``save_everystep``).
    - ``callback``: added to the problem's own callbacks.
    - ``rtol``, ``atol``: tolerances; ``atol`` may be one value per component. They default to
      the problem's ``kwargs`` and then to 1e-6 and 1e-9. Julia's ``reltol`` and ``abstol``
      are the same (giving both names of one is a TypeError).
    - ``tstops``: times (s) in (t0, t1] the integrator steps exactly onto, without saving
      there (unless a sample is asked for there); e.g. where the right-hand side jumps.
    - ``save_idxs``: an index, a list of indices or a slice: the solution's ``u`` keeps only
      those components (observers still see whole states).
    - ``save_everystep``: True saves the state after every internal step of the integrator
      too (with ``saveat``, both), and t0; granplug's default is False (Julia's is True when
      ``saveat`` is empty): a crystal's solve takes thousands of steps of a large state, and
      every caller here asks for the samples it wants.
    - Julia's ``maxiters`` (the algorithm's ``max_num_steps``), ``dtmax`` (``max_step``)
      and ``dt`` (the first step tried, ``first_step``; ``dt`` itself for an algorithm that
      declares it, a fixed-step method) are taken where the algorithm has that option.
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

    The problem's ``kwargs`` may hold any of these keywords too (the call's own win).
    ``save_everystep``, a :class:`~granplug.ode.DiscreteCallback`, a
    :class:`~granplug.ode.TerminateSteadyState` or a :class:`~granplug.ode.SavingCallback`
    without ``saveat`` make the solve step one internal step at a time in Python (as
    :func:`~granplug.ode.init` does); otherwise the driver asks the stepper for each saved
    time, in compiled batches where it can. An unknown keyword is an
    :class:`UnknownKeywordError` naming the nearest accepted ones.

    A failure of the integrator returns a solution with an unsuccessful ``retcode``
    (``"MaxIters"``, ``"DtLessThanMin"``, ``"ConvergenceFailure"``, ``"Unstable"`` or
    ``"Failure"``: a :class:`~granplug.ode.ReturnCode`) holding every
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
    plan = _plan(
        prob,
        alg,
        dict(
            saveat=saveat,
            callback=callback,
            rtol=rtol,
            atol=atol,
            save_samples=save_samples,
            dense=dense,
            tstops=tstops,
            save_idxs=save_idxs,
            save_everystep=save_everystep,
        ),
        alg_options,
    )
    own_stop = stop is None
    if own_stop:
        stop = StopRequest.install()
    try:
        return _exhaust(
            _drive(
                plan,
                list(observers),
                stop=stop,
                progress=progress,
                observer_thread=observer_thread,
            )
        )
    finally:
        if own_stop:
            stop.restore()


# solve keywords that a problem's kwargs may hold (the others belong to the call)
_PROBLEM_KEYWORDS = ("saveat", "callback", "dense", "tstops", "save_idxs", "save_everystep")


class UnknownKeywordError(ScenarioError, TypeError):
    """``solve`` (or ``init``) got a keyword that neither it nor the algorithm takes; the
    message names the nearest accepted ones."""


def _plan(
    prob: ODEProblem, alg: Any, given: dict, alg_options: dict, step_mode: bool = False
) -> _Plan:
    """Everything a run needs, checked, and the stepper made: shared by solve and init
    (``step_mode``: step one internal step at a time whatever the callbacks)."""
    opts = {**prob.kwargs}
    for name in _PROBLEM_KEYWORDS:  # the call's own value wins over the problem's
        if name in opts:
            value = opts.pop(name)
            if name == "callback":
                given["callback"] = [value, given["callback"]]
            elif given[name] is None or (name == "dense" and given[name] is False):
                given[name] = value
    opts = tolerance_names(opts, "the problem's kwargs")
    call = tolerance_names(dict(alg_options), "solve")
    for name in ("rtol", "atol"):
        if name in call:
            if given[name] is not None:
                raise TypeError(f"solve got both {name} and {_alias_of(name)}: give one")
            given[name] = call.pop(name)
    alg_options = call
    if given["rtol"] is not None:
        opts["rtol"] = given["rtol"]
    if given["atol"] is not None:
        opts["atol"] = given["atol"]
    rtol_v = float(opts.pop("rtol", 1e-6))
    atol_v = opts.pop("atol", 1e-9)
    _check_tolerances(rtol_v, atol_v)
    cls = get_algorithm(alg or "cvode-adams") if isinstance(alg, str) or alg is None else None
    # an algorithm that declares no options (a duck-typed one) gets them as they are
    declared = getattr(cls or type(alg), "options", None)
    if declared is not None:
        opts = _option_names(opts, declared, cls or alg)
        alg_options = _option_names(alg_options, declared, cls or alg)
    if cls is not None:
        alg = cls(**{**opts, **alg_options})
    elif alg_options or opts:
        alg = type(alg)(**{**alg.opts, **opts, **alg_options})

    t0, t1 = prob.tspan
    times = _sample_times(given["saveat"], t0, t1)
    save_everystep = bool(given["save_everystep"])
    callbacks = flatten(prob.callback) + flatten(given["callback"])
    steady = [cb.discrete(prob) for cb in callbacks if isinstance(cb, TerminateSteadyState)]
    callbacks = [cb for cb in callbacks if not isinstance(cb, TerminateSteadyState)] + steady
    presets = sorted(
        {
            (t, i)
            for i, cb in enumerate(callbacks)
            if isinstance(cb, PresetTimeCallback)
            for t in cb.times
            if t0 < t <= t1
        }
        | {
            (t, i)
            for i, cb in enumerate(callbacks)
            if isinstance(cb, SavingCallback) and cb.saveat is not None
            for t in cb.saveat
            if t0 < t <= t1
        }
        | {(t, -1) for t in _tstop_times(given["tstops"], t0, t1)}
    )
    continuous, events = _event_function(callbacks)
    discrete = [cb for cb in callbacks if isinstance(cb, DiscreteCallback)]
    every_step = [cb for cb in callbacks if isinstance(cb, SavingCallback) and cb.saveat is None]
    step_mode = step_mode or save_everystep or bool(discrete) or bool(every_step)
    save_idxs = given["save_idxs"]
    if save_idxs is not None:
        try:
            np.zeros(prob.u0.size)[save_idxs]
        except (IndexError, TypeError, ValueError):
            raise ValueError(
                f"save_idxs must index the state's {prob.u0.size} components, got {save_idxs!r}"
            ) from None

    # callbacks may change the parameters (a wall freezes): work on a copy, so that solving a
    # problem twice gives the same answer; the copy used is ``solution.p``
    p = copy.deepcopy(prob.p)
    run_prob = prob if p is prob.p else _with_p(prob, p)
    n = prob.u0.size
    save_samples = given["save_samples"]
    rows = len(times) + (1 if save_everystep else 0)
    store = np.empty((rows if save_samples else 1, n))
    store.fill(0.0)  # touch the pages in one sweep: faulting them row by row is ~10x slower
    saved_t: list[float] = []
    record = _Recorder(store, saved_t, save_samples)
    sol = Solution(t=np.zeros(0), u=np.zeros((0, n)), prob=prob, alg=alg.name, p=p)
    sol.save_idxs = save_idxs
    sol.segments.append((t0, copy.deepcopy(p) if callbacks else p))

    wall0 = time.perf_counter()
    stepper = alg.stepper(run_prob, rtol=rtol_v, atol=atol_v, events=events)
    if given["dense"]:
        if not callable(getattr(stepper, "keep_dense", None)) or (
            step_mode and not getattr(stepper, "steps_with_dense", True)
        ):
            _close(stepper)
            how = " when it steps one step at a time" if step_mode else ""
            raise ValueError(
                f"{alg.name} cannot keep its dense output{how}: solve with dense=False and "
                "save at the times wanted (saveat), or use cvode-adams, cvode-bdf or a "
                "scipy-* solver"
            )
        stepper.keep_dense()
    return _Plan(
        sol=sol,
        stepper=stepper,
        record=record,
        times=times,
        presets=presets,
        callbacks=callbacks,
        continuous=continuous,
        discrete=discrete,
        every_step=every_step,
        step_mode=step_mode,
        save_everystep=save_everystep,
        wall0=wall0,
    )


@dataclass
class _Plan:
    """A run made ready by :func:`_plan`: its solution (filled as it goes), stepper, store,
    saved times, preset times ((t, callback index), -1 for a bare tstop), callbacks, the
    continuous callbacks' components, the callbacks checked after every step, and whether
    it steps one internal step at a time."""

    sol: Solution
    stepper: Any
    record: _Recorder
    times: np.ndarray
    presets: list
    callbacks: list
    continuous: list
    discrete: list
    every_step: list
    step_mode: bool
    save_everystep: bool
    wall0: float


def _alias_of(name: str) -> str:
    return next(k for k, v in TOLERANCE_ALIASES.items() if v == name)


def _option_names(opts: dict, declared: dict, alg: Any) -> dict:
    """``opts`` with Julia's option names (maxiters, dtmax, dt) under the algorithm's, and
    an :class:`UnknownKeywordError` for a name neither knows."""
    out: dict = {}
    name = getattr(alg, "name", "") or type(alg).__name__
    for key, value in opts.items():
        if key in OPTION_ALIASES:
            target = "dt" if key == "dt" and "dt" in declared else OPTION_ALIASES[key]
            if target not in declared:
                raise UnknownKeywordError(
                    f"{name} has no option for Julia's {key} ({target}); its options: "
                    f"{', '.join(sorted(declared)) or 'none'}",
                    key=key,
                )
            if target in opts and target != key:
                raise TypeError(f"solve got both {target} and {key}: give one")
            out[target] = value
        elif key in declared:
            out[key] = value
        else:
            accepted = [*SOLVE_KEYWORDS, *TOLERANCE_ALIASES, *OPTION_ALIASES, *declared]
            near = difflib.get_close_matches(key, accepted, n=3, cutoff=0.5)
            if key.lower() in ("abstol", "reltol"):
                near = [TOLERANCE_ALIASES[key.lower()], key.lower()]
            hint = f"; did you mean {' or '.join(near)}?" if near else ""
            raise UnknownKeywordError(
                f"solve with {name} got an unknown keyword {key!r}{hint} (accepted: solve's "
                f"{', '.join(SOLVE_KEYWORDS)}; Julia's "
                f"{', '.join([*TOLERANCE_ALIASES, *OPTION_ALIASES])}; {name}'s "
                f"{', '.join(sorted(declared)) or 'none'})",
                key=key,
            )
    return out


def _tstop_times(tstops: Any, t0: float, t1: float) -> list[float]:
    """The given tstops in (t0, t1], checked (finite numbers in [t0, t1])."""
    if tstops is None:
        return []
    ts = np.atleast_1d(np.asarray(list(tstops) if isinstance(tstops, Iterator) else tstops))
    ts = ts.astype(float)
    if not np.all(np.isfinite(ts)):
        raise ValueError("tstops must be finite numbers: got NaN or infinity")
    if ts.size and (ts.min() < t0 or ts.max() > t1):
        raise ValueError(f"tstops must lie in [{t0}, {t1}]")
    return [float(t) for t in ts if t > t0]


def _exhaust(run: Generator) -> Any:
    """Run the driver's generator to its end; its return value."""
    try:
        while True:
            next(run)
    except StopIteration as done:
        return done.value


def _drive(
    plan: _Plan,
    observers: list,
    *,
    stop: StopRequest,
    progress: bool | str,
    observer_thread: bool,
    live: Any = None,
) -> Generator[None, None, Solution]:
    """The driver loop of :func:`solve` and :func:`~granplug.ode.init`, from the observers'
    start to their finish: a generator, which returns the solution. Stepping one step at a
    time with ``live`` (an :class:`~granplug.ode.integrator.ODEIntegrator`), it pauses after
    each step (``yield``) and then takes the integrator's requests (a new state, termination)
    before the next."""
    sol, stepper, record, times = plan.sol, plan.stepper, plan.record, plan.times
    presets, callbacks, continuous = plan.presets, plan.callbacks, plan.continuous
    step_mode = plan.step_mode
    prob, p = sol.prob, sol.p
    t0, t1 = prob.tspan
    n = prob.u0.size
    started: list = []  # the observers whose on_start ran: those that get on_finish
    deliver: Delivery | None = None
    bar = None
    t = t0
    retcode, message = ReturnCode.Success, ""
    try:
        for obs in observers:
            _call(obs, "on_start", prob, sol=sol)
            started.append(obs)
        stepper.reset(t0, prob.u0)
        batch = None if step_mode else _Batch.make(stepper, n)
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
        elif plan.save_everystep:
            record.save(t0, prob.u0)
            deliver.sample(t0, prob.u0)
        one_step = interpolate = None
        if step_mode:
            one_step = getattr(stepper, "step", None)
            interpolate = getattr(stepper, "interpolate", None)
            if interpolate is None and i < len(times):
                # no interpolant: the integrator stops at every saved time instead
                extra = {(float(ts), -1) for ts in times[i:]} - set(presets)
                presets[:] = sorted(set(presets) | extra)
        for cb in callbacks:
            if isinstance(cb, SavingCallback) and (cb.save_start or t0 in (cb.saveat or ())):
                cb.save(t0, prob.u0, p)
        u_now = prob.u0
        j = 0  # next preset
        last_root: dict[int, float] = {}
        root_tol = 1e-10 * (t1 - t0)
        paused = False
        while t < t1:
            if live is not None:
                if paused:  # after each step: the caller's turn
                    live._pause(t, u_now, record)
                    yield
                paused = True
                if live._terminate_now:
                    retcode = ReturnCode.Terminated
                    _save_last(record, t, u_now)
                    break
                if live._new_u is not None:
                    u_now, live._new_u = live._new_u, None
                    stepper.reset(t, u_now)
                    sol.segments.append((t, copy.deepcopy(p)))
            if stop:  # SIGINT or SIGTERM: end here, at a sample, as after a failure
                break
            tstop = presets[j][0] if j < len(presets) else t1
            if step_mode:
                if one_step is not None:
                    res = one_step(tstop)
                else:  # a stepper without one-step mode: a step is one advance
                    res = stepper.advance(min(times[i], tstop) if i < len(times) else tstop, tstop)
            elif batch is not None and i < len(times) and times[i] <= tstop:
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
                retcode, message = failure_code(res.message, res.u), res.message
                t = max(t, float(res.t))  # where the integrator gave up
                break
            t = res.t
            u_now = res.u
            if step_mode and interpolate is not None:
                # the samples asked for within this step, from the step's interpolant
                while i < len(times) and times[i] <= t:
                    ts = float(times[i])
                    u_s = res.u if ts == t else interpolate(ts)
                    record.save(ts, u_s)
                    deliver.sample(ts, u_s)
                    i += 1
                    if bar is not None:
                        bar.update(ts)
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
                    cb.fire(integ, comp)
                    index = cb.event_index(comp)
                    _event(
                        sol, deliver, Event(t, cb.name, index, integ.info, before, integ.u.copy())
                    )
                if integ.terminated:
                    record.save(t, integ.u)
                    retcode = ReturnCode.Terminated
                    break
                stepper.reset(t, integ.u)
                u_now = integ.u
                sol.segments.append((t, copy.deepcopy(p)))
                continue
            if not step_mode or interpolate is None:
                if i < len(times) and t >= times[i]:
                    record.save(t, res.u)
                    deliver.sample(t, res.u)
                    i += 1
                    if bar is not None:
                        bar.update(t)
            if step_mode and plan.save_everystep and (not record.count or _last_t(record) != t):
                record.save(t, res.u)
                deliver.sample(t, res.u)
                if bar is not None:
                    bar.update(t)
            if j < len(presets) and t >= presets[j][0]:
                integ = None
                while j < len(presets) and presets[j][0] <= t:
                    k = presets[j][1]
                    j += 1
                    if k < 0:  # a bare tstop
                        continue
                    cb = callbacks[k]
                    if isinstance(cb, SavingCallback):
                        cb.save(t, res.u if integ is None else integ.u, p)
                        continue
                    if integ is None:
                        integ = Integrator(t=t, u=np.array(res.u), p=p)
                    integ.info = {}
                    before = integ.u.copy()
                    cb.affect(integ)
                    _event(sol, deliver, Event(t, cb.name, 0, integ.info, before, integ.u.copy()))
                if integ is not None:
                    stepper.reset(t, integ.u)
                    u_now = integ.u
                    sol.segments.append((t, copy.deepcopy(p)))
            if step_mode:
                for cb in plan.every_step:
                    cb.save(t, u_now, p)
                if plan.discrete:
                    u_now, ended = _discrete(plan, deliver, t, u_now)
                    if ended:
                        _save_last(record, t, u_now)
                        retcode = ReturnCode.Terminated
                        break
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
        failed = (
            ReturnCode.Interrupted if isinstance(err, KeyboardInterrupt) else ReturnCode.Failure
        )
        why = str(err) if isinstance(err, ObserverError) else f"{type(err).__name__}: {err}"
        _finish(sol, record, stepper, plan.wall0, failed, why, t)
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
        was = "" if retcode.successful else f" (the solver had failed: {message})"
        retcode, message = ReturnCode.Interrupted, f"interrupted by {stop.name}{was}"
    _finish(sol, record, stepper, plan.wall0, retcode, message, t)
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


def _discrete(plan: _Plan, deliver: Delivery, t: float, u: np.ndarray) -> tuple[Any, bool]:
    """The discrete callbacks after a step at ``(t, u)``: each whose condition holds runs its
    affect; the stepper restarts when one changed the state. Returns the state and whether
    one terminated the run."""
    sol, p = plan.sol, plan.sol.p
    integ = None
    for cb in plan.discrete:
        current = u if integ is None else integ.u
        if not cb.condition(t, current, p):
            continue
        if integ is None:
            integ = Integrator(t=t, u=np.array(u), p=p)
        integ.info = {}
        before = integ.u.copy()
        cb.affect(integ)
        _event(sol, deliver, Event(t, cb.name, 0, integ.info, before, integ.u.copy()))
    if integ is None:
        return u, False
    if integ.terminated:
        return integ.u, True
    changed = integ.modified if integ.modified is not None else not np.array_equal(integ.u, u)
    if changed:
        plan.stepper.reset(t, integ.u)
        sol.segments.append((t, copy.deepcopy(p)))
        return integ.u, False
    return u, False


def _last_t(record: _Recorder) -> float:
    return record.saved_t[-1] if record.saved_t else float("nan")


def _save_last(record: _Recorder, t: float, u: np.ndarray) -> None:
    """Save ``(t, u)`` as the last sample of a terminated run, unless saved there already."""
    if not record.count or _last_t(record) != t:
        record.save(t, u)


def _with_p(prob: ODEProblem, p: Any) -> ODEProblem:
    return remake(prob, p=p)


class _Recorder:
    def __init__(self, store: np.ndarray, saved_t: list[float], keep: bool):
        self.store, self.saved_t, self.keep = store, saved_t, keep
        self.count = 0

    def save(self, t: float, u: np.ndarray) -> None:
        if self.keep:
            if self.count == len(self.store):
                # a terminal event adds one last sample, saving every step many: the store
                # doubles (and is cut to what it holds at the end)
                grown = np.empty((max(1, 2 * len(self.store)), self.store.shape[1]))
                grown[: self.count] = self.store[: self.count]
                self.store = grown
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
    if sol.save_idxs is not None:
        sol.u = np.array(sol.u[:, sol.save_idxs])  # a copy: the whole states are let go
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
    except ObserverError:  # another observer's failure it reports (the painter's pictures)
        raise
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
            # one component, or (affect_neg) one per direction that has an affect
            for comp, direction in enumerate(cb.slots()):
                parts.append((cb, len(slots), 1))
                slots.append((cb, comp))
                dirs.append(direction)
        elif isinstance(cb, VectorContinuousCallback):
            vdirs = cb.directions()  # n, or n per side with affect_neg
            parts.append((cb, len(slots), len(vdirs)))
            slots.extend((cb, k) for k in range(len(vdirs)))
            dirs.extend(vdirs)
    if not slots:
        return slots, None
    # one compiled condition can serve CVODE directly; several would need a compiled
    # dispatcher over them, and then the Python g below is used
    native = parts[0][0].native if len(parts) == 1 else None
    first = parts[0][0]
    if isinstance(first, VectorContinuousCallback) and len(slots) != first.n:
        native = None  # a vector condition doubled for affect_neg: the Python g copies it

    def g(t, u, out, p):
        for cb, start, width in parts:
            if width == 1 and isinstance(cb, ContinuousCallback):
                out[start] = cb.condition(t, u, p)
            elif cb.split:
                cb.evaluate(out[start : start + width], t, u, p)
            else:
                cb.condition(out[start : start + width], t, u, p)

    conditions = tuple(
        (cb.condition, width, isinstance(cb, VectorContinuousCallback)) for cb, _, width in parts
    )
    return slots, EventFunction(g, tuple(dirs), native, conditions)
