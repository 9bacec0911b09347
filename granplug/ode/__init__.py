"""An ODE layer in the style of DifferentialEquations.jl: problems, callbacks, solve, solutions,
ensembles.

``ODEProblem(f, u0, tspan, p)`` holds the maths, ``solve(prob, alg, saveat=..., callback=...)``
picks how, and the :class:`Solution` holds ``t``, ``u``, statistics, events and ``sol(t)``.
``init(prob, alg, ...)`` makes the same solve ready to be stepped by the caller
(:mod:`~granplug.ode.integrator`). ``EnsembleProblem`` runs many solves serially, on threads
or on Dask. Algorithms are looked up by name in :mod:`granplug.ode.registry`, which whoever
provides them fills; the CVODE binding (:mod:`~granplug.ode.sundials`,
:mod:`~granplug.ode.native`) and its stepper (:mod:`~granplug.ode.cvode`) live here too. The
layer imports nothing of granplug above it.
"""

from .algorithm import Algorithm, Stepper, StepResult
from .callbacks import (
    CallbackSet,
    ContinuousCallback,
    DiscreteCallback,
    Integrator,
    PresetTimeCallback,
    SavedValues,
    SavingCallback,
    TerminateSteadyState,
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
from .integrator import ODEIntegrator, add_tstop, init, set_u, step_, terminate
from .problem import ODEFunction, ODEProblem, remake
from .registry import get_algorithm, register_algorithm, use_algorithms
from .retcode import ReturnCode
from .solution import Event, Solution
from .solve import UnknownKeywordError, solve

__all__ = [
    "Algorithm",
    "CallbackSet",
    "ContinuousCallback",
    "DiscreteCallback",
    "EnsembleAlgorithm",
    "EnsembleDask",
    "EnsembleProblem",
    "EnsembleSerial",
    "EnsembleSolution",
    "EnsembleThreads",
    "Event",
    "Integrator",
    "ODEFunction",
    "ODEIntegrator",
    "ODEProblem",
    "PresetTimeCallback",
    "ReturnCode",
    "SavedValues",
    "SavingCallback",
    "Solution",
    "StepResult",
    "Stepper",
    "TerminateSteadyState",
    "TrajectoryFailure",
    "UnknownKeywordError",
    "VectorContinuousCallback",
    "add_tstop",
    "get_algorithm",
    "init",
    "register_algorithm",
    "remake",
    "set_u",
    "solve",
    "solve_ensemble",
    "step_",
    "terminate",
    "use_algorithms",
]
