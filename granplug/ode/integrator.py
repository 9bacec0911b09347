"""The integrator interface (DifferentialEquations.jl's ``init``/``step!``): a solve made
ready and then advanced step by step under the caller's control.

``integ = init(prob, alg, **kw)`` takes :func:`~granplug.ode.solve`'s keywords. Then
``integ.step()`` (or ``step_(integ)``) advances it one step; ``for integ in integrator: ...``
steps until the end; ``integ.t``, ``integ.u`` are where it is; ``integ.set_u(u)`` changes the
state (the integrator restarts there); ``integ.add_tstop(t)`` adds a time to step exactly
onto; ``integ.terminate()`` ends it; ``integ.sol`` is the solution so far; ``integ.solve()``
runs to the end and returns the :class:`~granplug.ode.Solution`.

**What a step is.** One internal step of the integrator, for the algorithms that can step
once (the native CVODE in ``CV_ONE_STEP`` mode, the scipy solvers): a step ends where the
integrator's error control put it, or exactly at a tstop (a preset time, ``tstops``,
``add_tstop``, a ``SavingCallback``'s time, t1). A continuous callback's event inside a step
is handled within it (the step then ends at the event). Samples asked for with ``saveat``
are interpolated within each step, as ``solve`` saves them; a stepper without ``interpolate``
(``sksundae-*``) stops exactly at each of them instead. A stepper without a one-step mode
(no ``step(tstop)``) takes one advance to the next saved time or tstop per step. The
discrete callbacks (``DiscreteCallback``, ``TerminateSteadyState``) are checked after every
step.

The integrator runs the same driver loop as ``solve`` (:func:`granplug.ode.solve._drive`),
paused after every step, so that its samples, events and solution are the ones ``solve``
would make stepping one step at a time (``solve(..., save_everystep=True)``). It does not
install signal handlers; nothing in it runs between two calls of ``step``.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterator
from typing import Any

import numpy as np

from .interrupt import StopRequest
from .problem import ODEProblem
from .retcode import ReturnCode
from .solution import Solution


class ODEIntegrator:
    """A solve advanced step by step: made by :func:`init`. See the module's text."""

    def __init__(self, prob: ODEProblem, alg: Any = None, **kwargs: Any):
        from .solve import _drive, _plan

        observers = list(kwargs.pop("observers", ()))
        given = {
            name: kwargs.pop(name, None)
            for name in (
                "saveat",
                "callback",
                "rtol",
                "atol",
                "tstops",
                "save_idxs",
                "save_everystep",
            )
        }
        given["save_samples"] = kwargs.pop("save_samples", True)
        given["dense"] = kwargs.pop("dense", False)
        for refused in ("progress", "observer_thread", "stop"):
            if refused in kwargs:
                raise TypeError(f"init takes no {refused}: the caller drives the integrator")
        self._plan = _plan(prob, alg, given, kwargs, step_mode=True)
        self.prob = prob
        self.p = self._plan.sol.p
        self.t = prob.tspan[0]
        self.u = np.array(prob.u0)
        self._new_u: np.ndarray | None = None
        self._terminate_now = False
        self._done = False
        self._solution: Solution | None = None
        self._record = self._plan.record
        self._run = _drive(
            self._plan,
            observers,
            stop=StopRequest(),
            progress=False,
            observer_thread=False,
            live=self,
        )

    # --- the driver's side ---------------------------------------------------------------
    def _pause(self, t: float, u: np.ndarray, record: Any) -> None:
        self.t = float(t)
        self.u = np.array(u)

    # --- the caller's side ---------------------------------------------------------------
    @property
    def done(self) -> bool:
        """Whether the integration has ended (t1 reached, terminated, or failed)."""
        return self._done

    @property
    def retcode(self) -> ReturnCode:
        """``Default`` while stepping, then the solution's code."""
        return self._solution.retcode if self._solution is not None else ReturnCode.Default

    def step(self) -> ODEIntegrator:
        """Advance one step (see the module's text); nothing once :attr:`done`. Returns the
        integrator. An exception of the run (a right-hand side's, an observer's) comes out
        here, with the solution so far as its ``solution``, and ends the integrator."""
        if self._done:
            return self
        try:
            next(self._run)
        except StopIteration as end:
            self._end(end.value)
        except BaseException as err:
            self._end(getattr(err, "solution", None))
            raise
        return self

    def _end(self, sol: Solution | None) -> None:
        self._done = True
        self._solution = sol
        if sol is not None and len(sol.t):
            self.t = float(sol.t_reached)
            if sol.save_idxs is None:
                self.u = np.array(sol.u[-1])

    def __iter__(self) -> Iterator[ODEIntegrator]:
        """Step until the end, giving the integrator after each step."""
        while not self._done:
            self.step()
            yield self

    def solve(self) -> Solution:
        """Step to the end (Julia's ``solve!``) and return the solution."""
        while not self._done:
            self.step()
        return self.sol

    def set_u(self, u: Any) -> None:
        """Continue from state ``u`` at the current time (Julia's ``set_u!``): the
        integrator restarts there at the next step."""
        u = np.array(u, dtype=float)
        if u.shape != self.u.shape:
            raise ValueError(f"u must have shape {self.u.shape}, got {u.shape}")
        if self._done:
            raise RuntimeError("the integration has ended")
        self._new_u = u
        self.u = u.copy()

    def add_tstop(self, t: float) -> None:
        """Step exactly onto time ``t`` (s), later than the current time and within the
        span (Julia's ``add_tstop!``)."""
        t = float(t)
        t0, t1 = self.prob.tspan
        if not (self.t < t <= t1):
            raise ValueError(f"a tstop must lie in ({self.t:.6g}, {t1:.6g}], got {t!r}")
        entry = (t, -1)
        presets = self._plan.presets
        if entry not in presets:
            bisect.insort(presets, entry)

    def terminate(self) -> None:
        """End the integration here (Julia's ``terminate!``): the current state is the last
        sample, ``retcode == "Terminated"``, and the observers finish; no step is taken."""
        self._terminate_now = True
        self.step()

    @property
    def sol(self) -> Solution:
        """The solution so far: the samples saved up to the current step (after the end,
        the finished solution)."""
        if self._solution is not None:
            return self._solution
        sol = self._plan.sol
        t, u = self._record.arrays()
        sol.t, sol.u = t.copy(), u.copy()
        if sol.save_idxs is not None:
            sol.u = sol.u[:, sol.save_idxs]
        sol.t_reached = self.t
        return sol

    def close(self) -> None:
        """End the run now (its observers finish, the stepper's memory is freed)."""
        if not self._done:
            self._run.close()
            self._done = True

    def __repr__(self) -> str:
        return (
            f"ODEIntegrator(alg={self._plan.sol.alg!r}, t={self.t:.6g}, "
            f"retcode={str(self.retcode)!r})"
        )


def init(prob: ODEProblem, alg: Any = None, **kwargs: Any) -> ODEIntegrator:
    """A solve of ``prob`` with ``alg`` made ready to be stepped (Julia's ``init``): takes
    :func:`~granplug.ode.solve`'s keywords (but ``progress``, ``observer_thread`` and
    ``stop``). See :mod:`granplug.ode.integrator`."""
    return ODEIntegrator(prob, alg, **kwargs)


def step_(integ: ODEIntegrator) -> ODEIntegrator:
    """Julia's ``step!(integrator)``: one step."""
    return integ.step()


def set_u(integ: ODEIntegrator, u: Any) -> None:
    """Julia's ``set_u!(integrator, u)``."""
    integ.set_u(u)


def add_tstop(integ: ODEIntegrator, t: float) -> None:
    """Julia's ``add_tstop!(integrator, t)``."""
    integ.add_tstop(t)


def terminate(integ: ODEIntegrator) -> None:
    """Julia's ``terminate!(integrator)``."""
    integ.terminate()
