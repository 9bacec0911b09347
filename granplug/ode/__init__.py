"""An ODE layer in the style of DifferentialEquations.jl: problems, callbacks, solve, solutions.

``ODEProblem(f, u0, tspan, p)`` holds the maths, ``solve(prob, alg, saveat=..., callback=...)``
picks how, and the :class:`Solution` holds ``t``, ``u``, statistics, events and ``sol(t)``.
"""

from .algorithm import Algorithm, Stepper, StepResult
from .callbacks import (
    CallbackSet,
    ContinuousCallback,
    Integrator,
    PresetTimeCallback,
    VectorContinuousCallback,
)
from .problem import ODEFunction, ODEProblem, remake
from .solution import Event, Solution
from .solve import solve

__all__ = [
    "Algorithm",
    "CallbackSet",
    "ContinuousCallback",
    "Event",
    "Integrator",
    "ODEFunction",
    "ODEProblem",
    "PresetTimeCallback",
    "Solution",
    "StepResult",
    "Stepper",
    "VectorContinuousCallback",
    "remake",
    "solve",
]
