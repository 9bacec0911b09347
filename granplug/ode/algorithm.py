"""What an integration algorithm provides: a :class:`Stepper` that advances to an output time,
stops at a hard stop time, and locates the zeros of the event functions. The shared driver in
:mod:`granplug.ode.solve` does the saving, callbacks, observers and progress bar."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from ..options import Option, resolve_options


@dataclass
class StepResult:
    """Where a stepper stopped: time ``t``, state ``u`` (a view the stepper may reuse),
    ``status`` ("ok" at the asked-for time, "root" at an event, "fail"), ``roots`` the event
    components that fired, and ``message``."""

    t: float
    u: np.ndarray
    status: str
    roots: tuple[int, ...] = ()
    message: str = ""


@dataclass(frozen=True)
class EventFunction:
    """All continuous conditions as one function ``g(t, u, out, p)`` with a direction each;
    ``native``, when every condition has a compiled form, is that form for CVODE.
    ``conditions`` are the callbacks' own conditions in order, each ``(condition, width,
    vector)``: ``condition(t, u, p)`` giving one component, or if ``vector``
    ``condition(out, t, u, p)`` filling ``width`` of them (a stepper may compile them)."""

    g: Callable[[float, np.ndarray, np.ndarray, Any], None]
    directions: tuple[int, ...]
    # the same conditions compiled (granplug.ode.native.Condition), or None
    native: Any = None
    conditions: tuple[tuple[Callable, int, bool], ...] = ()

    @property
    def n(self) -> int:
        return len(self.directions)


class Stepper(Protocol):
    def reset(self, t: float, u: np.ndarray) -> None:
        """(Re)start at ``(t, u)``, forgetting history (after an event changed the state)."""

    def advance(self, tout: float, tstop: float) -> StepResult:
        """Integrate towards ``tout`` without passing ``tstop``; stop early at an event."""

    def stats(self) -> dict:
        """Counts of work done so far."""

    # Optional, for solve(..., dense=True): keep_dense() before the first reset, and
    # dense_output() -> granplug.ode.dense.DenseOutput after the run (a new segment at each
    # reset). A stepper without them refuses dense output.
    #
    # Optional, for stepping one step at a time (granplug.ode.init, save_everystep, discrete
    # callbacks): step(tstop) -> StepResult, one internal step not past tstop ("ok" at its
    # end, "root", "fail"), and interpolate(t) -> the state at t within the last step. Without
    # step a step is one advance; without interpolate the saved times become stop times.


class Algorithm:
    """Base class of solver plugins: ``name``, ``options`` and :meth:`stepper`.

    An instance carries its settings (``CVODE_Adams(max_order=5)``); ``solve`` passes it the
    problem, tolerances and event function.
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}

    def __init__(self, **options: Any):
        self.opts = resolve_options(self.options, options, prefix=f"solver {self.name}")

    def stepper(
        self, prob: Any, *, rtol: float, atol: float | np.ndarray, events: EventFunction | None
    ) -> Stepper:
        raise NotImplementedError

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.opts.items())
        return f"{type(self).__name__}({args})"
