"""Callbacks as values (DifferentialEquations.jl's): events found by the integrator's root
finding, actions at preset times, conditions checked after every step (``DiscreteCallback``,
``SavingCallback``, ``TerminateSteadyState``). An ``affect`` receives the :class:`Integrator`
and may change ``integrator.u`` and ``integrator.p``; the integration then restarts from
there."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Integrator:
    """What an ``affect`` sees at an event: time ``t`` (s), a writable state ``u`` and the
    parameters ``p``. ``terminate()`` ends the integration after this event."""

    t: float
    u: np.ndarray
    p: Any
    terminated: bool = False
    info: dict = field(default_factory=dict)
    # u_modified(): whether the affect changed the state (None: see whether u changed)
    modified: bool | None = None

    def terminate(self) -> None:
        self.terminated = True

    def u_modified(self, modified: bool = True) -> None:
        """Say whether the affect changed the state (Julia's ``u_modified!``): after a
        :class:`DiscreteCallback` the integrator restarts only then. Without it, a restart
        follows when ``u`` changed; an affect that changes only ``p`` calls
        ``u_modified(True)``. Continuous and preset callbacks always restart."""
        self.modified = bool(modified)


class _Same:
    """A callback's ``affect_neg`` when not given: the one ``affect`` for both directions.
    One instance, which pickles and copies as itself (a problem's callbacks go to Dask
    workers, and solve deep-copies them)."""

    def __reduce__(self) -> str:
        return "_SAME"

    def __repr__(self) -> str:
        return "<same as affect>"


_SAME = _Same()


class _Crossings:
    """What the continuous callbacks share about ``affect_neg`` (Julia's ``affect_neg!``):
    given, ``affect`` runs on upcrossings and ``affect_neg`` on downcrossings."""

    affect: Any
    affect_neg: Any
    direction: Any

    def _check_split(self) -> None:
        if self.split and self.direction != 0:
            raise ValueError(
                "give either direction or affect_neg: with affect_neg, affect runs on "
                "upcrossings and affect_neg on downcrossings"
            )

    @property
    def split(self) -> bool:
        """Whether up- and downcrossings have affects of their own (``affect_neg`` given)."""
        return self.affect_neg is not _SAME

    def _sides(self) -> list[int]:
        """The directions looked for when split: +1 (affect), -1 (affect_neg), each given."""
        return [d for d, fn in ((1, self.affect), (-1, self.affect_neg)) if fn is not None]


@dataclass(frozen=True)
class ContinuousCallback(_Crossings):
    """Fires where ``condition(t, u, p)`` crosses zero: ``direction`` −1 only when it falls,
    +1 only when it rises, 0 both. The crossing time is located by the integrator.

    ``affect_neg`` (Julia's ``affect_neg!``): given, ``affect`` runs where the condition
    rises through zero (an upcrossing) and ``affect_neg`` where it falls (a downcrossing);
    either may be None, for nothing that way. The event's ``index`` is then 0 for an
    upcrossing and 1 for a downcrossing. ``direction`` must then be 0: it is the other way of
    saying which crossings count.

    ``native`` optionally gives the same condition as a compiled CVODE root function (a
    :class:`granplug.ode.native.Condition`): the native CVODE then locates the crossing with
    no Python per evaluation. It must compute exactly what ``condition`` does. (With
    ``affect_neg`` the condition is called from Python.)"""

    condition: Callable[[float, np.ndarray, Any], float]
    affect: Callable[[Integrator], None] | None
    direction: int = 0
    name: str = "event"
    native: Any = None  # the condition compiled (granplug.ode.native.Condition), optional
    affect_neg: Any = field(default=_SAME, repr=False)

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"direction must be -1, 0 or 1, got {self.direction!r}")
        self._check_split()

    def slots(self) -> list[int]:
        """The directions of this callback's root components: one component, or two (the
        condition rising, then falling) when ``affect_neg`` is given; a crossing with no
        affect is not looked for."""
        return self._sides() if self.split else [self.direction]

    def fire(self, integrator: Integrator, comp: int) -> None:
        """Run the affect of root component ``comp`` (of :meth:`slots`)."""
        if not self.split:
            if self.affect is not None:
                self.affect(integrator)
            return
        up = self.slots()[comp] == 1
        fn = self.affect if up else self.affect_neg
        integrator.info.setdefault("crossing", "up" if up else "down")
        fn(integrator)

    def event_index(self, comp: int) -> int:
        """The ``Event.index`` of component ``comp``: 0, or 0 up / 1 down when split."""
        return 0 if not self.split else (0 if self.slots()[comp] == 1 else 1)


@dataclass(frozen=True)
class VectorContinuousCallback(_Crossings):
    """``n`` conditions at once: ``condition(out, t, u, p)`` fills ``out`` (n,); when component
    ``k`` crosses zero, ``affect(integrator, k)`` runs. ``direction`` is one int or n ints.
    ``native``: as for :class:`ContinuousCallback`, the n conditions compiled.

    ``affect_neg`` (Julia's ``affect_neg!``): given, ``affect(integrator, k)`` runs where
    component k rises through zero and ``affect_neg(integrator, k)`` where it falls; either may
    be None; ``direction`` must then be 0. The event's ``index`` is k either way, and its
    ``info["crossing"]`` says "up" or "down"."""

    condition: Callable[[np.ndarray, float, np.ndarray, Any], None]
    affect: Callable[[Integrator, int], None] | None
    n: int
    direction: int | tuple[int, ...] = 0
    name: str = "event"
    native: Any = None  # the condition compiled (granplug.ode.native.Condition), optional
    affect_neg: Any = field(default=_SAME, repr=False)

    def __post_init__(self) -> None:
        self._check_split()

    def directions(self) -> list[int]:
        """The direction of each root component: n of them, or n per side when split (the
        rising components first)."""
        if self.split:
            return [d for d in self._sides() for _ in range(self.n)]
        d = self.direction
        dirs = [d] * self.n if isinstance(d, int) else list(d)
        if len(dirs) != self.n or any(x not in (-1, 0, 1) for x in dirs):
            raise ValueError(f"direction must be -1, 0 or 1 for each of {self.n} conditions")
        return dirs

    def evaluate(self, out: np.ndarray, t: float, u: np.ndarray, p: Any) -> None:
        """Fill ``out`` (one value per root component) with the conditions."""
        self.condition(out[: self.n], t, u, p)
        for side in range(1, len(out) // self.n):
            out[side * self.n : (side + 1) * self.n] = out[: self.n]

    def fire(self, integrator: Integrator, comp: int) -> None:
        """Run the affect of root component ``comp``."""
        if not self.split:
            if self.affect is not None:
                self.affect(integrator, comp)
            return
        up = self._sides()[comp // self.n] == 1
        integrator.info.setdefault("crossing", "up" if up else "down")
        (self.affect if up else self.affect_neg)(integrator, comp % self.n)

    def event_index(self, comp: int) -> int:
        """The ``Event.index`` of root component ``comp``: the condition's k."""
        return comp % self.n


@dataclass(frozen=True)
class PresetTimeCallback:
    """Runs ``affect(integrator)`` at each of ``times`` (s); the integrator stops exactly there."""

    times: tuple[float, ...]
    affect: Callable[[Integrator], None]
    name: str = "preset"

    def __post_init__(self) -> None:
        times = sorted(float(t) for t in np.atleast_1d(self.times))
        object.__setattr__(self, "times", tuple(times))


@dataclass(frozen=True)
class CallbackSet:
    """Several callbacks used together."""

    callbacks: tuple = ()

    def __init__(self, *callbacks: Any):
        object.__setattr__(self, "callbacks", tuple(callbacks))

    def flatten(self) -> list:
        out: list = []
        for cb in self.callbacks:
            out.extend(flatten(cb))
        return out


@dataclass(frozen=True)
class DiscreteCallback:
    """Checks ``condition(t, u, p)`` after every integrator step (as Julia does) and runs
    ``affect(integrator)`` when it is true; the integration then restarts from the changed
    state. Its presence makes :func:`~granplug.ode.solve` step one internal step at a time
    (what a step is: :mod:`granplug.ode.integrator`). The condition is not checked at t0.

    Julia's condition is ``condition(u, t, integrator)``; granplug's takes ``(t, u, p)`` as
    its other conditions do."""

    condition: Callable[[float, np.ndarray, Any], bool]
    affect: Callable[[Integrator], None]
    name: str = "discrete"


@dataclass
class SavedValues:
    """What a :class:`SavingCallback` saved: the times ``t`` (s) and the values ``saveval``
    its ``save_func`` returned there, in order (Julia's ``SavedValues``)."""

    t: list[float] = field(default_factory=list)
    saveval: list[Any] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t)


@dataclass(frozen=True)
class SavingCallback:
    """Saves ``save_func(t, u, p)`` into ``saved_values`` (a :class:`SavedValues`) at t0
    (``save_start``) and then at each of ``saveat`` (s), or, without ``saveat``, after every
    integrator step. The integrator stops exactly at each ``saveat`` time (they are
    ``tstops``: the value is computed from the state there, not interpolated as in Julia).
    ``save_func`` must return a new object (a copy), not a view of ``u``.

    Without ``saveat`` the solve steps one internal step at a time, as for a
    :class:`DiscreteCallback`. Julia's ``save_func`` is ``save_func(u, t, integrator)``."""

    save_func: Callable[[float, np.ndarray, Any], Any]
    saved_values: SavedValues
    saveat: Any = None
    save_start: bool = True
    name: str = "saving"

    def __post_init__(self) -> None:
        if self.saveat is not None:
            times = tuple(sorted(float(t) for t in np.atleast_1d(self.saveat)))
            object.__setattr__(self, "saveat", times)

    def save(self, t: float, u: np.ndarray, p: Any) -> None:
        self.saved_values.t.append(float(t))
        self.saved_values.saveval.append(self.save_func(t, u, p))


@dataclass(frozen=True)
class TerminateSteadyState:
    """Ends the solve (``retcode == "Terminated"``) after the first step where every
    component of du/dt is within ``abstol`` of 0 or within ``reltol`` times the component
    of ``u`` (Julia's default test, ``allDerivPass``), and ``t ≥ min_t`` when given.
    ``abstol`` and ``reltol`` may be one value per component. Checked after every integrator
    step, as a :class:`DiscreteCallback`; du/dt is the problem's right-hand side there."""

    abstol: Any = 1e-8
    reltol: Any = 1e-6
    min_t: float | None = None
    name: str = "steady-state"

    def discrete(self, prob: Any) -> DiscreteCallback:
        """This test as a :class:`DiscreteCallback` on ``prob``'s right-hand side."""
        du = np.empty(prob.u0.size)
        abstol, reltol, min_t = self.abstol, self.reltol, self.min_t
        f = prob.f

        def steady(t, u, p):
            if min_t is not None and t < min_t:
                return False
            f(t, u, du, p)
            a = np.abs(du)
            return bool(np.all((a <= abstol) | (a <= reltol * np.abs(u))))

        def stop(integrator):
            integrator.terminate()

        return DiscreteCallback(steady, stop, name=self.name)


STEP_CALLBACKS = (DiscreteCallback, SavingCallback, TerminateSteadyState)


def flatten(callback: Any) -> list:
    """Every callback in ``callback`` (None, one callback, or nested sets), as a flat list."""
    if callback is None:
        return []
    if isinstance(callback, CallbackSet):
        return callback.flatten()
    if isinstance(
        callback,
        (ContinuousCallback, VectorContinuousCallback, PresetTimeCallback, *STEP_CALLBACKS),
    ):
        return [callback]
    if isinstance(callback, list | tuple):
        return [c for cb in callback for c in flatten(cb)]
    raise TypeError(f"not a callback: {callback!r}")
