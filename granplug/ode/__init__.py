"""An ODE layer in the style of DifferentialEquations.jl: problems, callbacks, solve, solutions,
ensembles.

``ODEProblem(f, u0, tspan, p)`` holds the maths, ``solve(prob, alg, saveat=..., callback=...)``
picks how, and the :class:`Solution` holds ``t``, ``u``, statistics, events and ``sol(t)``.
``EnsembleProblem`` runs many solves serially, on threads or on Dask. Algorithms are looked up
by name in :mod:`granplug.ode.registry`, which whoever provides them fills; the CVODE binding
(:mod:`~granplug.ode.sundials`, :mod:`~granplug.ode.native`) and its stepper
(:mod:`~granplug.ode.cvode`) live here too. The layer imports nothing of granplug above it.
"""

from .algorithm import Algorithm, Stepper, StepResult
from .callbacks import (
    CallbackSet,
    ContinuousCallback,
    Integrator,
    PresetTimeCallback,
    VectorContinuousCallback,
)
from .ensemble import (
    EnsembleAlgorithm,
    EnsembleDask,
    EnsembleProblem,
    EnsembleSerial,
    EnsembleSolution,
    EnsembleThreads,
    TrajectoryFailure,
    solve_ensemble,
)
from .problem import ODEFunction, ODEProblem, remake
from .registry import get_algorithm, register_algorithm, use_algorithms
from .solution import Event, Solution
from .solve import solve

__all__ = [
    "Algorithm",
    "CallbackSet",
    "ContinuousCallback",
    "EnsembleAlgorithm",
    "EnsembleDask",
    "EnsembleProblem",
    "EnsembleSerial",
    "EnsembleSolution",
    "EnsembleThreads",
    "Event",
    "Integrator",
    "ODEFunction",
    "ODEProblem",
    "PresetTimeCallback",
    "Solution",
    "StepResult",
    "Stepper",
    "TrajectoryFailure",
    "VectorContinuousCallback",
    "get_algorithm",
    "register_algorithm",
    "remake",
    "solve",
    "solve_ensemble",
    "use_algorithms",
]
