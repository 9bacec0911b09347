"""Callbacks as values (DifferentialEquations.jl's): events found by the integrator's root
finding, and actions at preset times. An ``affect`` receives the :class:`Integrator` and may
change ``integrator.u`` and ``integrator.p``; the integration then restarts from there."""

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

    def terminate(self) -> None:
        self.terminated = True


@dataclass(frozen=True)
class ContinuousCallback:
    """Fires where ``condition(t, u, p)`` crosses zero: ``direction`` −1 only when it falls,
    +1 only when it rises, 0 both. The crossing time is located by the integrator.

    ``native`` optionally gives the same condition as a compiled CVODE root function (a
    :class:`granplug.ode.native.Condition`): the native CVODE then locates the crossing with
    no Python per evaluation. It must compute exactly what ``condition`` does."""

    condition: Callable[[float, np.ndarray, Any], float]
    affect: Callable[[Integrator], None]
    direction: int = 0
    name: str = "event"
    native: Any = None  # the condition compiled (granplug.ode.native.Condition), optional

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"direction must be -1, 0 or 1, got {self.direction!r}")


@dataclass(frozen=True)
class VectorContinuousCallback:
    """``n`` conditions at once: ``condition(out, t, u, p)`` fills ``out`` (n,); when component
    ``k`` crosses zero, ``affect(integrator, k)`` runs. ``direction`` is one int or n ints.
    ``native``: as for :class:`ContinuousCallback`, the n conditions compiled."""

    condition: Callable[[np.ndarray, float, np.ndarray, Any], None]
    affect: Callable[[Integrator, int], None]
    n: int
    direction: int | tuple[int, ...] = 0
    name: str = "event"
    native: Any = None  # the condition compiled (granplug.ode.native.Condition), optional

    def directions(self) -> list[int]:
        d = self.direction
        dirs = [d] * self.n if isinstance(d, int) else list(d)
        if len(dirs) != self.n or any(x not in (-1, 0, 1) for x in dirs):
            raise ValueError(f"direction must be -1, 0 or 1 for each of {self.n} conditions")
        return dirs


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


def flatten(callback: Any) -> list:
    """Every callback in ``callback`` (None, one callback, or nested sets), as a flat list."""
    if callback is None:
        return []
    if isinstance(callback, CallbackSet):
        return callback.flatten()
    if isinstance(callback, ContinuousCallback | VectorContinuousCallback | PresetTimeCallback):
        return [callback]
    if isinstance(callback, list | tuple):
        return [c for cb in callback for c in flatten(cb)]
    raise TypeError(f"not a callback: {callback!r}")
