"""``ODEProblem`` and ``ODEFunction``: the equations, the initial state, the time span and the
parameters, checked when they are made."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .keywords import OPTION_ALIASES, SOLVE_KEYWORDS, TOLERANCE_ALIASES, tolerance_names


@dataclass(frozen=True)
class ODEFunction:
    """The right-hand side ``f(t, u, du, p)``, filling ``du`` in place, and optionally its
    Jacobian–vector product ``jvp(t, u, du, v, jv, p)`` filling ``jv = (∂f/∂u)·v``.

    Both may be numba-compiled functions: an algorithm then calls them with no Python in
    between (the native CVODE does for parameters that are a numba StructRef, a number, None,
    an array or a tuple of those: :mod:`granplug.ode.boxed`). ``pack(p)``, if given, turns
    the problem's parameters into the object ``f`` and ``jvp`` actually take (sharing memory
    with ``p``), once per solve rather than per call.

    ``jac(t, u, du, values, p)``, if given, fills the nonzero values of ∂f/∂u in the order of
    ``jac_prototype``, a scipy CSC sparsity pattern (for sparse direct linear solvers).

    ``native``, if given, is ``f`` and ``jvp`` as compiled CVODE callbacks
    (:class:`granplug.ode.native.Callbacks`, e.g. cached on disk with the kernels); the native
    CVODE otherwise compiles them itself from ``f`` and ``jvp`` when they are numba functions.
    """

    f: Callable
    jvp: Callable | None = None
    pack: Callable | None = None
    jac: Callable | None = None
    jac_prototype: Any = None
    native: Any = None

    def packed(self, p: Any) -> Any:
        """What ``f`` and ``jvp`` take for parameters ``p``."""
        return self.pack(p) if self.pack is not None else p

    def __call__(self, t: float, u: np.ndarray, du: np.ndarray, p: Any) -> None:
        self.f(t, u, du, self.packed(p))


@dataclass(frozen=True)
class ODEProblem:
    """du/dt = f(t, u, p) on ``tspan = (t0, t1)`` from ``u0``.

    ``callback`` (a callback or a :class:`~granplug.ode.CallbackSet`) belongs to the problem, as
    in Julia; ``kwargs`` are default keyword arguments of :func:`~granplug.ode.solve` (e.g.
    per-component ``atol``) that a call to ``solve`` may override.

    ``time_unit`` says how a progress bar shows the problem's time: ``(name, factor)`` shows
    t·factor followed by ``name`` (a crystal's problem, in seconds, says ``("ms", 1e3)``); a
    string is a name with factor 1; None (the default) shows the bare numbers.
    """

    f: ODEFunction | Callable
    u0: np.ndarray
    tspan: tuple[float, float]
    p: Any = None
    callback: Any = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    # tolerances(problem) -> {"rtol": ..., "atol": ...}: how ``kwargs``' default tolerances
    # were made, so that remake can make them again for a new tspan or u0 (None: kept as given)
    tolerances: Callable[[ODEProblem], dict[str, Any]] | None = field(
        default=None, repr=False, compare=False
    )
    time_unit: tuple[str, float] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.f, ODEFunction):
            if not callable(self.f):
                raise TypeError(f"f must be callable f(t, u, du, p), got {self.f!r}")
            object.__setattr__(self, "f", ODEFunction(self.f))
        u0 = np.array(self.u0, dtype=float)
        if u0.ndim != 1 or u0.size == 0:
            raise ValueError(f"u0 must be a non-empty 1-D array, got shape {u0.shape}")
        if not np.all(np.isfinite(u0)):
            raise ValueError("u0 holds non-finite values")
        object.__setattr__(self, "u0", u0)
        try:
            t0, t1 = (float(x) for x in self.tspan)
        except (TypeError, ValueError):
            raise ValueError(f"tspan must be (t0, t1), got {self.tspan!r}") from None
        if not t1 > t0:
            raise ValueError(f"tspan must have t1 > t0, got {self.tspan!r}")
        object.__setattr__(self, "tspan", (t0, t1))
        object.__setattr__(self, "time_unit", _time_unit(self.time_unit))

    def __repr__(self) -> str:
        """One line: the size of the state, the span, what the parameters and callbacks are,
        never their arrays."""
        f = self.f.f if isinstance(self.f, ODEFunction) else self.f
        name = getattr(f, "__name__", None)
        parts = [f"f={name or type(f).__name__}", f"n={self.u0.size}"]
        parts.append(f"tspan=({self.tspan[0]:.6g}, {self.tspan[1]:.6g})")
        if self.time_unit is not None:
            parts.append(f"time_unit={self.time_unit!r}")
        if self.p is not None:
            p = self.p
            shape = getattr(p, "shape", None)
            parts.append(f"p={type(p).__name__}" + (f" of shape {tuple(shape)}" if shape else ""))
        if self.callback is not None:
            parts.append(f"callback={type(self.callback).__name__}")
        if self.kwargs:
            parts.append(f"kwargs={sorted(self.kwargs)}")
        return f"ODEProblem({', '.join(parts)})"


def _time_unit(unit: Any) -> tuple[str, float] | None:
    """``ODEProblem.time_unit`` as (name, factor), checked."""
    if unit is None:
        return None
    if isinstance(unit, str):
        return (unit, 1.0)
    try:
        name, factor = unit
        factor = float(factor)
    except (TypeError, ValueError):
        raise ValueError(f"time_unit must be a name or (name, factor), got {unit!r}") from None
    if not isinstance(name, str) or not (np.isfinite(factor) and factor > 0):
        raise ValueError(
            f"time_unit must be (name, factor) with a positive finite factor, got {unit!r}"
        )
    return (name, factor)


def remake(prob: Any, **changes: Any) -> Any:
    """A copy of ``prob`` with some of ``f``, ``u0``, ``tspan``, ``p``, ``callback`` or
    ``kwargs`` replaced; nothing is rebuilt or recompiled. Another kind of problem with a
    ``remake`` method of its own (a :class:`~granplug.ScenarioProblem`:
    ``remake(prob, overrides={"strikers.0.v0": 0.8})``) is handed to it.

    A problem that says how its default tolerances were made (``tolerances``, as
    :meth:`granplug.physics.system.System.ode_problem` does: they depend on the span and the
    strike speed) gets them made again when ``tspan`` or ``u0`` change, unless ``kwargs`` is
    given too; its other ``kwargs`` are kept. Without ``tolerances`` they are kept as they
    were.

    Any keyword of :func:`~granplug.ode.solve` (``saveat``, ``tstops``, ``abstol``, ``reltol``,
    ``maxiters``, ``dtmax``, ``dt``, ...; not ``callback``, a field) given to ``remake``
    goes into the copy's ``kwargs``, replacing an entry there of the same meaning (``abstol``
    replaces ``atol``), as Julia's ``remake(prob; kwargs...)`` does."""
    if not isinstance(prob, ODEProblem):
        own = getattr(prob, "remake", None)
        if callable(own):
            return own(**changes)
        raise TypeError(
            f"remake takes an ODEProblem or a problem with its own remake, not {prob!r}"
        )
    fields = {f.name for f in dataclasses.fields(ODEProblem)}
    # solve's keywords (Julia's names too: remake(prob, abstol=1e-10)) go into kwargs
    solving = set(SOLVE_KEYWORDS) | set(TOLERANCE_ALIASES) | set(OPTION_ALIASES)
    keywords = {k: changes.pop(k) for k in list(changes) if k not in fields and k in solving}
    unknown = set(changes) - fields
    if unknown:
        raise TypeError(
            f"remake got unknown fields {sorted(unknown)} (fields: {', '.join(sorted(fields))}; "
            f"or any keyword of solve)"
        )
    new = dataclasses.replace(prob, **changes)
    redo = ("tspan" in changes or "u0" in changes) and "kwargs" not in changes
    if redo and new.tolerances is not None:
        new = dataclasses.replace(new, kwargs={**prob.kwargs, **new.tolerances(new)})
    if keywords:
        keywords = tolerance_names(keywords, "remake")
        kept = {k: v for k, v in new.kwargs.items() if TOLERANCE_ALIASES.get(k, k) not in keywords}
        new = dataclasses.replace(new, kwargs={**kept, **keywords})
    return new
