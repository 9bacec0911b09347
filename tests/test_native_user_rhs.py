"""A user's numba-compiled RHS ``f(t, u, du, p)`` runs through the native CVODE with no Python
callbacks whatever numba type its ``p`` has (a number, None, arrays, tuples of arrays and
numbers), and so do numba-compiled event conditions: checked against closed forms and scipy's
DOP853 at rtol 1e-12 (granplug.ode.boxed)."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granplug import ContinuousCallback, ODEProblem, VectorContinuousCallback, solve

ALGS = ["cvode-adams", "cvode-bdf"]
TIGHT = dict(rtol=1e-10, atol=1e-12, progress=False)


# the harmonic oscillator u'' = -w² u, w² = 4 given in each kind of p
@nb.njit
def osc_number(t, u, du, w2):
    du[0] = u[1]
    du[1] = -w2 * u[0]


@nb.njit
def osc_array(t, u, du, p):
    du[0] = u[1]
    du[1] = -p[0] * u[0]


@nb.njit
def osc_matrix(t, u, du, a):  # du = A u
    du[0] = a[0, 0] * u[0] + a[0, 1] * u[1]
    du[1] = a[1, 0] * u[0] + a[1, 1] * u[1]


@nb.njit
def osc_arrays(t, u, du, p):
    a, b = p
    du[0] = u[1]
    du[1] = -a[0] * b[1] * u[0]


@nb.njit
def osc_mixed(t, u, du, p):
    scale, w, (k,) = p
    du[0] = u[1]
    du[1] = -scale * w[0] * w[0] * k * u[0]


@nb.njit
def osc_none(t, u, du, p):
    du[0] = u[1]
    du[1] = -4.0 * u[0]


KINDS = {
    "float": (osc_number, 4.0),
    "int": (osc_number, 4),
    "1-D array": (osc_array, np.array([4.0])),
    "2-D array": (osc_matrix, np.array([[0.0, 1.0], [-4.0, 0.0]])),
    "strided array": (osc_array, np.array([4.0, 0.0, 0.0])[::2]),
    "tuple of arrays": (osc_arrays, (np.array([2.0]), np.array([0.0, 2.0]))),
    "mixed tuple": (osc_mixed, (0.5, np.array([2.0]), (2.0,))),
    "None": (osc_none, None),
}


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("kind", list(KINDS))
def test_a_compiled_rhs_runs_without_python_for_every_kind_of_p(kind, alg):
    f, p = KINDS[kind]
    prob = ODEProblem(f, [1.0, 0.0], (0.0, 3.0), p)
    sol = solve(prob, alg, saveat=0.1, **TIGHT)
    assert sol.retcode == "Success" and sol.stats["nfev"] > 0
    assert sol.stats["python_callbacks"] == 0
    exact = np.column_stack([np.cos(2 * sol.t), -2 * np.sin(2 * sol.t)])
    np.testing.assert_allclose(sol.u, exact, atol=5e-8)


# a chain of beads in Hertzian contact (no tension), struck at one end: the parameters a
# tuple of per-bead masses, per-contact stiffnesses and the exponent
@nb.njit
def hertz_chain(t, u, du, p):
    mass, k, power = p
    n = mass.shape[0]
    for i in range(n):
        du[i] = u[n + i]
        du[n + i] = 0.0
    for i in range(n - 1):
        overlap = u[i] - u[i + 1]
        if overlap > 0.0:
            force = k[i] * overlap**power
            du[n + i] -= force / mass[i]
            du[n + i + 1] += force / mass[i + 1]


def _chain(n=8):
    mass = np.linspace(1.0, 1.5, n)
    k = np.linspace(2.0, 1.0, n - 1)
    u0 = np.zeros(2 * n)
    u0[n] = 1.0  # the first bead moves at unit speed
    return (mass, k, 1.5), u0


@pytest.mark.parametrize("alg", ALGS)
def test_a_compiled_hertz_chain_matches_dop853(alg):
    p, u0 = _chain()
    times = np.linspace(0.0, 12.0, 25)
    prob = ODEProblem(hertz_chain, u0, (0.0, 12.0), p)
    sol = solve(prob, alg, saveat=times, rtol=1e-10, atol=1e-12, progress=False)
    assert sol.stats["python_callbacks"] == 0

    def rhs(t, u):
        du = np.empty_like(u)
        hertz_chain.py_func(t, u, du, p)
        return du

    ref = solve_ivp(rhs, (0.0, 12.0), u0, "DOP853", t_eval=times, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sol.u, ref.y.T, atol=1e-7)
    # the momentum the strike gave is kept (contact forces are internal)
    np.testing.assert_allclose(sol.u[:, 8:] @ p[0], p[0][0], rtol=1e-9)


@nb.njit
def decay_jvp(t, u, fu, v, jv, rate):
    jv[0] = -rate * v[0]


@nb.njit
def decay(t, u, du, rate):
    du[0] = -rate * u[0]


def test_bdf_multiplies_by_a_compiled_jvp_of_a_numba_p():
    from granplug import ODEFunction

    prob = ODEProblem(ODEFunction(decay, jvp=decay_jvp), [1.0], (0.0, 2.0), 3.0)
    sol = solve(prob, "cvode-bdf", saveat=[2.0], jacobian="analytic", **TIGHT)
    assert sol.stats["njev"] > 0 and sol.stats["python_callbacks"] == 0
    assert sol.u[-1, 0] == pytest.approx(math.exp(-6.0), rel=1e-7)


@nb.njit
def falling(t, u, du, g):
    du[0] = u[1]
    du[1] = -g


@nb.njit
def height(t, u, g):
    return u[0]


@pytest.mark.parametrize("alg", ALGS)
def test_a_compiled_condition_locates_a_bounce_without_python(alg):
    h, g = 1.0, 9.81
    t_hit = math.sqrt(2 * h / g)

    def bounce(integ):
        integ.u[1] = -integ.u[1]

    cb = ContinuousCallback(height, bounce, direction=-1, name="floor")
    prob = ODEProblem(falling, [h, 0.0], (0.0, 2.5 * t_hit), g, callback=cb)
    sol = solve(prob, alg, saveat=[0.0, 2 * t_hit], **TIGHT)
    assert [e.name for e in sol.events] == ["floor"]
    assert sol.events[0].t == pytest.approx(t_hit, rel=1e-8)
    np.testing.assert_allclose(sol.u[-1], [h, 0.0], atol=1e-6)  # back at the top, at rest
    assert sol.stats["ngev"] > 0 and sol.stats["python_callbacks"] == 0


@nb.njit
def two_balls(t, u, du, p):
    g, moving = p
    for k in range(2):
        du[k] = u[2 + k] * moving[k]
        du[2 + k] = -g * moving[k]


@nb.njit
def landed(out, t, u, p):
    g, moving = p
    for k in range(2):
        out[k] = u[k] + (1.0 - moving[k])  # a ball that has stopped stays positive


@nb.njit
def always_positive(t, u, p):
    return 1.0 + t


def test_compiled_conditions_see_the_parameters_an_event_changes():
    # two balls dropped from 1 m and 2 m, each stopped where it lands: the affect writes into
    # p's array, which the compiled RHS and conditions read from then on
    g = 9.81

    def stop(integ, k):
        integ.u[2 + k] = 0.0
        integ.p[1][k] = 0.0

    cbs = [
        VectorContinuousCallback(landed, stop, 2, direction=-1, name="land"),
        ContinuousCallback(always_positive, lambda integ: None, name="never"),
    ]
    prob = ODEProblem(two_balls, [1.0, 2.0, 0.0, 0.0], (0.0, 1.0), (g, np.ones(2)), callback=cbs)
    sol = solve(prob, "cvode-adams", saveat=[1.0], **TIGHT)
    assert [(e.name, e.index) for e in sol.events] == [("land", 0), ("land", 1)]
    np.testing.assert_allclose([e.t for e in sol.events], np.sqrt(2 * np.array([1, 2]) / g))
    np.testing.assert_allclose(sol.u[-1], 0.0, atol=1e-9)
    assert sol.stats["python_callbacks"] == 0 and sol.stats["ngev"] > 0
    assert prob.p[1].tolist() == [1.0, 1.0]  # the solve worked on a copy


@nb.njit
def breaks_late(t, u, du, p):
    du[0] = -p * u[0]
    if t > 0.5:
        raise ZeroDivisionError("the rhs broke late")


@nb.njit
def breaks_at_zero(t, u, p):
    if u[0] < 0.9:
        raise ValueError("the condition broke")
    return u[0] - 0.5


def _stepper(prob):
    from granplug.ode.cvode import CVodeStepper
    from granplug.ode.solve import _event_function

    _, events = _event_function(list(prob.callback or []))
    stepper = CVodeStepper(prob, rtol=1e-8, atol=1e-10, events=events)
    stepper.reset(prob.tspan[0], prob.u0)
    return stepper


def test_an_exception_in_a_compiled_rhs_reaches_the_caller():
    prob = ODEProblem(breaks_late, [1.0], (0.0, 1.0), 2.0)
    with _stepper(prob) as stepper:
        assert stepper.compiled_rhs and stepper.batches
        with pytest.raises(ZeroDivisionError, match="the rhs broke late"):
            stepper.advance(1.0, 1.0)
        assert stepper.stats()["python_callbacks"] == 0
    with pytest.raises(ZeroDivisionError, match="the rhs broke late"):
        solve(prob, "cvode-adams", saveat=0.01, progress=False)


def test_an_exception_in_a_compiled_condition_reaches_the_caller():
    cb = ContinuousCallback(breaks_at_zero, lambda integ: None)
    prob = ODEProblem(decay, [1.0], (0.0, 1.0), 2.0, callback=[cb])
    with _stepper(prob) as stepper:
        assert stepper.compiled_roots and stepper.batches
        with pytest.raises(ValueError, match="the condition broke"):
            stepper.advance(1.0, 1.0)
        assert stepper.stats()["python_callbacks"] == 0
    with pytest.raises(ValueError, match="the condition broke"):
        solve(prob, "cvode-adams", progress=False)


@nb.njit
def osc_list(t, u, du, p):
    du[0] = u[1]
    du[1] = -p[0] * u[0]


@pytest.mark.filterwarnings("ignore::numba.NumbaPendingDeprecationWarning")
def test_parameters_of_another_type_still_run_through_python_callbacks():
    # a Python list is not one of the boxed kinds: the numba f is called from Python
    prob = ODEProblem(osc_list, [1.0, 0.0], (0.0, 2.0), [4.0])
    sol = solve(prob, "cvode-adams", saveat=[2.0], **TIGHT)
    np.testing.assert_allclose(sol.u[-1], [math.cos(4.0), -2 * math.sin(4.0)], atol=5e-8)
    assert sol.stats["python_callbacks"] == sol.stats["nfev"] > 0


def test_threads_solve_compiled_trajectories_of_their_own_parameters():
    from granplug import remake
    from granplug.ode import EnsembleProblem, EnsembleThreads

    prob = ODEProblem(osc_number, [1.0, 0.0], (0.0, 2.0), 1.0)
    ens = EnsembleProblem(prob, prob_func=lambda p, i, r: remake(p, p=float(i + 1)))
    sols = solve(ens, "cvode-adams", ensemble_alg=EnsembleThreads(), trajectories=6, **TIGHT)
    for i, sol in enumerate(sols):
        assert sol.stats["python_callbacks"] == 0
        assert sol.u[-1, 0] == pytest.approx(math.cos(2 * math.sqrt(i + 1)), abs=5e-8)
