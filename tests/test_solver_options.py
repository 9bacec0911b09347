"""The scikit-sundae CVODE solvers' own options, each on a struck crystal against the
independent model (tests/independent.py on DOP853 at rtol 1e-11) and by what it does to the
work: which J·v CVODE multiplies by (``jacobian``), the linear solvers, ``krylov_dim``,
``preconditioner``, ``max_nonlinear_iters``, ``sparse_threads`` and the sparse direct solver.

Every solver here is named through the two constants below, so that the file follows the
solvers when their names move.
"""

from __future__ import annotations

import numpy as np
import pytest
from independent import STEEL, field_error, hexagon, simulate

import granplug
from granplug.app.plugins import get_solver
from granplug.app.scenario import scenario_from_dict
from granplug.physics.jacobian import system_jacobian, with_sparse_jacobian

# scikit-sundae's CVODE (the options here are scikit-sundae's; cvode-adams/cvode-bdf are the
# native SUNDIALS binding, tested in tests/test_native_cvode.py)
SKSUNDAE_ADAMS = "sksundae-adams"
SKSUNDAE_BDF = "sksundae-bdf"

T_END = 3e-4
V0 = 0.4
TIMES = np.linspace(0.0, T_END, 7)
X, WALLS, TOP = hexagon(4)


def _scenario(**run) -> dict:
    return {
        "basin": {"shape": "hexagon", "size": 4},
        "strikers": [{"kind": "single", "edge": "top", "v0": V0}],
        "run": {"t_end": T_END, **run},
    }


@pytest.fixture(scope="module")
def reference():
    v, _, _ = simulate(
        X, [STEEL] * len(X), WALLS, TIMES, strikers=[dict(target=TOP, eta=(0.0, -1.0), v0=V0)]
    )
    return v


@pytest.fixture(scope="module")
def system():
    return scenario_from_dict(_scenario()).build_system()


def _solve(system, name, **opts):
    """granplug.solve at rtol 1e-8 with the solver ``name`` and ``opts``; returns the solution
    and the kernels' call counts (right-hand sides, J·v products)."""
    prob = system.ode_problem((0.0, T_END), rtol=1e-8)
    if opts.get("linear_solver") == "sparse":
        prob = with_sparse_jacobian(prob, system)
    sol = granplug.solve(prob, get_solver(name)(**opts), saveat=TIMES, progress=False)
    assert sol.retcode == "Success"
    return sol, int(sol.p.calls[0]), int(sol.p.calls[1])


@pytest.fixture
def cvode_kwargs(monkeypatch):
    """What granplug hands to scikit-sundae's CVODE, call by call (the plugin imports it
    from sksundae.cvode as it makes each solver)."""
    import sksundae.cvode as module

    seen = []
    real = module.CVODE

    def spy(rhs, **kw):
        seen.append(kw)
        return real(rhs, **kw)

    monkeypatch.setattr(module, "CVODE", spy)
    return seen


# measured field errors at rtol 1e-8: Adams 1.3e-6 (none, analytic, difference, auto), BDF
# 2.7e-6 (all four); the bound 5e-5 is 20-40x above
@pytest.mark.parametrize("name", [SKSUNDAE_ADAMS, SKSUNDAE_BDF])
@pytest.mark.parametrize("jacobian", ["none", "analytic", "difference", "auto"])
def test_each_jacobian_setting_solves_the_crystal_and_does_its_own_work(
    system, reference, name, jacobian
):
    sol, rhs, jvp = _solve(system, name, jacobian=jacobian)
    assert field_error(system, sol, X, reference) <= 5e-5
    nfev = sol.stats["nfev"]
    if jacobian in ("analytic", "auto"):  # the compiled J·v is what GMRES multiplies by
        assert jvp > 0 and rhs == nfev
    elif jacobian == "difference":  # CVODE's difference quotients: one more RHS each
        assert jvp == 0 and rhs > 1.3 * nfev  # measured 1585/940 (Adams), 2125/1271 (BDF)
    else:  # J·v = 0: functional iteration, no products at all
        assert jvp == 0 and rhs == nfev


@pytest.mark.parametrize("name", [SKSUNDAE_ADAMS, SKSUNDAE_BDF])
def test_dense_linear_solver_forms_jacobians(system, reference, name):
    sol, _, jvp = _solve(system, name, linear_solver="dense")
    assert field_error(system, sol, X, reference) <= 5e-5  # measured 2.2e-6 (Adams), 1.6e-6
    assert sol.stats["njev"] > 0 and jvp == 0  # difference-quotient Jacobians, no products


@pytest.mark.parametrize("name", [SKSUNDAE_ADAMS, SKSUNDAE_BDF])
@pytest.mark.parametrize("linear_solver", ["bicgstab", "tfqmr"])
def test_other_krylov_solvers_use_the_analytic_products(system, reference, name, linear_solver):
    sol, _, jvp = _solve(system, name, linear_solver=linear_solver, jacobian="analytic")
    # measured 6.2e-7 / 1.4e-6 (Adams), 8.8e-7 / 2.7e-6 (BDF)
    assert field_error(system, sol, X, reference) <= 5e-5
    assert jvp > 0


def test_krylov_dim_preconditioner_and_nonlinear_iterations_reach_cvode(
    system, reference, cvode_kwargs
):
    opts = {"jacobian": "analytic", "krylov_dim": 2, "max_nonlinear_iters": 2}
    sol, _, _ = _solve(system, SKSUNDAE_BDF, **opts)
    (kw,) = cvode_kwargs
    assert (kw["method"], kw["linsolver"], kw["krylov_dim"], kw["max_nonlin_iters"]) == (
        "BDF",
        "gmres",
        2,
        2,
    )
    assert "precond" not in kw
    assert field_error(system, sol, X, reference) <= 5e-5  # measured 2.7e-6
    _solve(system, SKSUNDAE_ADAMS, preconditioner="identity")
    assert cvode_kwargs[-1]["method"] == "Adams" and "precond" in cvode_kwargs[-1]


def test_an_identity_preconditioner_saves_newton_iterations(system, reference):
    """With a setup routine CVODE keeps its convergence-rate estimate from step to step and
    needs fewer iterations (docs/performance.md)."""
    plain, rhs_plain, _ = _solve(system, SKSUNDAE_ADAMS)
    ident, rhs_ident, _ = _solve(system, SKSUNDAE_ADAMS, preconditioner="identity")
    assert field_error(system, ident, X, reference) <= 5e-5  # measured 9.6e-7
    assert rhs_ident < 0.92 * rhs_plain  # measured 783 against 926


def test_sparse_direct_solver_with_its_threads(system, reference, cvode_kwargs):
    sol, _, _ = _solve(system, SKSUNDAE_ADAMS, linear_solver="sparse", sparse_threads=2)
    (kw,) = cvode_kwargs
    assert kw["linsolver"] == "sparse" and kw["nthreads"] == 2
    np.testing.assert_array_equal(
        kw["sparsity"].toarray(), system_jacobian(system).pattern.toarray()
    )
    assert sol.stats["njev"] > 0
    assert field_error(system, sol, X, reference) <= 5e-5


def _precompressed():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "contact": {"precompression": 1e-4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 1e-4},
        }
    )
    return sc.build_system()


def test_sparse_direct_solver_agrees_with_the_default():
    system = _precompressed()
    prob = system.ode_problem((0.0, 1e-4), rtol=1e-8)
    ref = granplug.solve(prob, saveat=[1e-4], progress=False)
    sol = granplug.solve(
        with_sparse_jacobian(prob, system),
        get_solver(SKSUNDAE_ADAMS)(linear_solver="sparse"),
        saveat=[1e-4],
        progress=False,
    )
    assert sol.retcode == "Success" and sol.stats["njev"] > 0
    v, vr = system.velocity(sol.u[-1]), system.velocity(ref.u[-1])
    assert np.linalg.norm(v - vr) <= 2e-5 * np.linalg.norm(vr)  # measured 1.2e-6


def test_sparse_solver_without_a_jacobian_is_refused():
    system = _precompressed()
    prob = system.ode_problem((0.0, 1e-5))
    with pytest.raises(ValueError) as err:
        granplug.solve(prob, get_solver(SKSUNDAE_ADAMS)(linear_solver="sparse"))
    assert str(err.value) == (
        "linear_solver = 'sparse' needs a problem with a sparse Jacobian (ODEFunction jac and "
        "jac_prototype; granplug.physics.jacobian.with_sparse_jacobian)"
    )


def test_a_scenario_asking_for_the_sparse_solver_gets_the_jacobian(reference):
    sc = scenario_from_dict(
        _scenario(solver=SKSUNDAE_ADAMS, solver_options={"linear_solver": "sparse"}, rtol=1e-8)
    )
    system = sc.build_system()
    prob = sc.problem(system)
    # the problem carries the system's sparse Jacobian pattern
    np.testing.assert_array_equal(
        prob.f.jac_prototype.toarray(), system_jacobian(system).pattern.toarray()
    )
    res = sc.run(None, progress=False)
    assert res.solution.stats["njev"] > 0
    sol = granplug.solve(sc.problem(res.system), sc.algorithm(), saveat=TIMES, progress=False)
    assert field_error(res.system, sol, X, reference) <= 5e-5
