"""Dense output (``solve(..., dense=True)``): ``sol(t)`` from the integrator's own interpolant.

The facts checked: a solve that saved at the times asked (a second, independent solve);
CVODE's own samples, which its interpolant must reproduce; and the samples of a solve without
dense output, which keeping the interpolant must not change."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import hexagon_dict
from test_native_cvode import interior_problem

from granplug import solve
from granplug.app.scenario import scenario_from_dict
from granplug.ode.solution import InterpolationWarning

DENSE_ALGS = ["cvode-adams", "cvode-bdf", "scipy-rk45", "scipy-dop853", "scipy-lsoda"]


@pytest.fixture(scope="module")
def small_hexagon():
    return scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=4e-4)).build_system()


@pytest.fixture(scope="module")
def interior():
    return interior_problem(5, 1.5e-3, rtol=1e-9)


def _speed_error(system, got, want) -> float:
    return float(np.abs(system.velocity(got) - system.velocity(want)).max())


@pytest.mark.parametrize("alg", DENSE_ALGS)
def test_sol_from_dense_output_matches_a_solve_saved_at_those_times(small_hexagon, alg):
    system = small_hexagon
    prob = system.ode_problem((0.0, 2e-4), rtol=1e-9)
    sol = solve(prob, alg, dense=True, progress=False)  # keeps the samples t0 and t1 only
    assert list(sol.t) == [0.0, 2e-4]
    at = np.sort(np.random.default_rng(11).uniform(0.0, 2e-4, 25))
    direct = solve(prob, alg, saveat=at, progress=False)
    peak = np.abs(system.velocity(direct.u)).max()
    with warnings.catch_warnings():
        warnings.simplefilter("error", InterpolationWarning)  # nothing to warn about
        got = sol(at)
    assert _speed_error(system, got, direct.u) <= 1e-6 * peak
    # a scalar time gives one state
    np.testing.assert_allclose(sol(float(at[3])), got[3], rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("alg", ["cvode-adams", "cvode-bdf", "scipy-rk45", "scipy-dop853"])
def test_dense_output_is_the_integrators_own_interpolant_across_events(interior, alg):
    # the interior striker's six freezes restart the integrator: sol(t) must use the
    # interpolant of the stretch holding t, and keeping it must change nothing
    system, prob = interior
    at = np.sort(np.random.default_rng(3).uniform(1e-6, 1.5e-3, 20))
    dense = solve(prob, alg, dense=True, saveat=at, progress=False)
    plain = solve(prob, alg, saveat=at, progress=False)
    assert len(dense.events) == len(plain.events) == 6
    assert [e.t for e in dense.events] == [e.t for e in plain.events]
    np.testing.assert_array_equal(dense.u, plain.u)
    # at the saved times the interpolant gives the integrator's own samples
    scale = np.abs(dense.u).max(axis=0) + 1e-300
    assert np.max(np.abs(dense(at) - dense.u) / scale) <= 1e-12
    # at an event's time: the state before its affect (a sample saved there would hold it)
    first = dense.events[0]
    np.testing.assert_allclose(dense(first.t), first.u_before, rtol=0, atol=1e-12 * scale.max())


def test_dense_output_memory_is_a_few_state_rows_per_step(small_hexagon):
    system = small_hexagon
    prob = system.ode_problem((0.0, 2e-4), rtol=1e-8)
    sol = solve(prob, "cvode-adams", dense=True, progress=False)
    n, steps = prob.u0.size, sol.stats["steps"]
    assert sol.dense.steps == steps
    rows = sol.dense.z.shape[0]
    # q + 1 rows per step, q the step's order: 1 <= q <= 12 (Adams)
    assert 2 * steps <= rows <= 13 * steps
    assert sol.dense.nbytes == pytest.approx(8 * n * rows, rel=0.05)


def test_dense_output_refuses_times_outside_the_solve(small_hexagon):
    prob = small_hexagon.ode_problem((0.0, 1e-4))
    sol = solve(prob, dense=True, progress=False)
    with pytest.raises(ValueError, match="outside the solved range"):
        sol(1.5e-4)


@pytest.mark.parametrize("alg", ["sksundae-adams", "sksundae-bdf"])
def test_scikit_sundae_cannot_keep_dense_output_and_says_so(small_hexagon, alg):
    prob = small_hexagon.ode_problem((0.0, 1e-4))
    with pytest.raises(ValueError, match="cannot keep its dense output"):
        solve(prob, alg, dense=True, progress=False)
    # without it, sparse samples still warn (tests/test_native_cvode.py has the dense-grid case)
    sol = solve(prob, alg, progress=False)
    with pytest.warns(InterpolationWarning, match="dense=True"):
        sol(5e-5)


@pytest.mark.parametrize("alg", DENSE_ALGS)
def test_dense_output_of_a_python_problem_follows_the_exact_solution(alg):
    # plain Python RHS (CVODE calls it through ctypes callbacks from the compiled loop)
    def f(t, u, du, p):
        du[0] = u[1]
        du[1] = -u[0]

    from granplug import ODEProblem

    sol = solve(
        ODEProblem(f, [1.0, 0.0], (0.0, 10.0)),
        alg,
        dense=True,
        rtol=1e-10,
        atol=1e-12,
        progress=False,
    )
    ts = np.linspace(0.0, 10.0, 501)
    got = sol(ts)
    np.testing.assert_allclose(got[:, 0], np.cos(ts), rtol=0, atol=1e-7)
    np.testing.assert_allclose(got[:, 1], -np.sin(ts), rtol=0, atol=1e-7)
