"""The ODE layer on its own: solver names from its own registry, and solve's dispatch on the
kind of problem, with nothing of the plugin manager in between."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granplug.app.plugins import get_plugins
from granplug.errors import UnknownNameError
from granplug.ode import (
    Algorithm,
    EnsembleProblem,
    ODEProblem,
    StepResult,
    register_algorithm,
    solve,
    use_algorithms,
)
from granplug.ode.registry import algorithms, get_algorithm


class Euler(Algorithm):
    """Forward Euler with a fixed step: small enough to write here, wrong enough to tell apart
    from any registered solver."""

    name = "test-euler"

    def stepper(self, prob, *, rtol, atol, events):
        return _Euler(prob)


class _Euler:
    def __init__(self, prob):
        self.f, self.p, self.h = prob.f.f, prob.p, 1e-3

    def reset(self, t, u):
        self.t, self.u = t, np.array(u, dtype=float)

    def advance(self, tout, tstop):
        du = np.empty_like(self.u)
        while self.t < min(tout, tstop) - 1e-12:
            h = min(self.h, min(tout, tstop) - self.t)
            self.f(self.t, self.u, du, self.p)
            self.u = self.u + h * du
            self.t += h
        return StepResult(self.t, self.u, "ok")

    def stats(self):
        return {}


def decay(t, u, du, p):
    du[0] = -u[0]


@pytest.fixture
def own_table():
    """The ODE layer's own table in use, the plugin manager's given back afterwards."""
    before = use_algorithms(None)
    yield algorithms()
    algorithms().remove(Euler.name)
    use_algorithms(before)


def test_the_ode_layer_looks_names_up_in_its_own_table(own_table):
    with pytest.raises(UnknownNameError, match="known solvers: \\(none\\)"):
        get_algorithm("cvode-adams")  # the plugins' solvers are not in the layer's own table
    register_algorithm(Euler)
    sol = solve(ODEProblem(decay, [1.0], (0.0, 1.0)), "test-euler", progress=False)
    # forward Euler with h = 1e-3 on u' = -u: (1 - h)^1000, not e^-1
    assert sol.u[-1][0] == pytest.approx((1 - 1e-3) ** 1000, rel=1e-9)
    assert abs(sol.u[-1][0] - math.exp(-1.0)) > 1e-4


def test_the_plugin_manager_hands_its_solvers_to_the_ode_layer():
    assert algorithms() is get_plugins().registries["solver"]
    assert get_algorithm("cvode-adams") is get_plugins().get("solver", "cvode-adams")


def test_solve_dispatches_on_the_kind_of_problem():
    class Doubled:  # a new kind of problem: solve it twice as long
        def __init__(self, prob):
            self.prob = prob

    @solve.register(Doubled)
    def _(prob, alg=None, **kwargs):
        t0, t1 = prob.prob.tspan
        return solve(ODEProblem(decay, prob.prob.u0, (t0, 2 * t1)), alg, **kwargs)

    sol = solve(Doubled(ODEProblem(decay, [1.0], (0.0, 1.0))), rtol=1e-10, atol=1e-12)
    assert sol.t[-1] == 2.0
    assert sol.u[-1][0] == pytest.approx(math.exp(-2.0), rel=1e-7)
    ensemble = solve(EnsembleProblem(ODEProblem(decay, [1.0], (0.0, 1.0))), trajectories=2)
    assert [s.u[-1][0] for s in ensemble] == pytest.approx([math.exp(-1.0)] * 2, rel=1e-5)
