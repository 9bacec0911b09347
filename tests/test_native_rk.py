"""The native explicit RK and symplectic solvers (``tsit5``, ``bs3``, ``verlet``,
``symplectic4``: granplug.ode.rk), checked against independent facts: the order conditions of
their published tableaux, the observed order of convergence on a problem with a closed form,
the paper's equations written again with numpy and integrated by scipy's DOP853
(tests/independent.py), CVODE's root finding of the interior striker's freezes, energy
conservation, and the samples every observer receives."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest
from conftest import hexagon_dict
from independent import STEEL, hexagon, reference_velocities, worst_error
from test_native_cvode import interior_problem

import granplug
from granplug.app.scenario import scenario_from_dict
from granplug.ode import ODEFunction, ODEProblem, solve
from granplug.ode.registry import get_algorithm
from granplug.ode.tableaux import VERLET, YOSHIDA4, tableau

ADAPTIVE = ("tsit5", "bs3", "vern6")
SYMPLECTIC = ("verlet", "symplectic4")
ORDERS = {"tsit5": 5, "bs3": 3, "vern6": 6, "verlet": 2, "symplectic4": 4}


# --- the tableaux ---------------------------------------------------------------------------
def _trees(order: int) -> list:
    """Every rooted tree with ``order`` vertices, as a sorted tuple of its root's subtrees."""
    if order == 1:
        return [()]
    out = set()

    def forests(n, largest):
        # multisets of trees with n vertices in all, in non-increasing order
        if n == 0:
            yield ()
            return
        for m in range(min(n, largest[0]), 0, -1):
            for t in _trees(m):
                if (m, t) > largest:
                    continue
                for rest in forests(n - m, (m, t)):
                    yield ((m, t), *rest)

    for forest in forests(order - 1, (order, ())):
        out.add(tuple(sorted(forest)))
    return sorted(out)


def _weights(tree, a, c):
    """The elementary weight vector Φ (per stage) and the density γ of ``tree``."""
    phi = np.ones(len(c))
    gamma = 1
    size = 1
    for m, sub in tree:
        p, g = _weights(sub, a, c)
        phi = phi * (a @ p)
        gamma *= g
        size += m
    return phi, gamma * size


def _conditions(a, w, order):
    """Residuals w · Φ(t) − 1/γ(t) of every tree of ``order`` vertices."""
    return [w @ _weights(t, a, a.sum(axis=1))[0] - 1 / _weights(t, a, a.sum(axis=1))[1]
            for t in _trees(order)]  # fmt: skip


def test_the_trees_are_counted_right():
    # 1, 1, 2, 4, 9, 20, 48 rooted trees (OEIS A000081): the order conditions' counts
    assert [len(_trees(n)) for n in range(1, 8)] == [1, 1, 2, 4, 9, 20, 48]


@pytest.mark.parametrize("name", ADAPTIVE)
def test_tableaux_satisfy_the_order_conditions_of_their_pair(name):
    tab = tableau(name)
    s = tab.stages
    a, b = tab.a[:s, :s], tab.b[:s]
    assert np.allclose(tab.a.sum(axis=1), tab.c, atol=1e-13)  # the row-sum condition
    assert np.all(np.triu(tab.a) == 0)  # explicit
    if tab.fsal:
        np.testing.assert_array_equal(a[-1], b)
    bhat = b - tab.btilde[:s]
    # Verner's weights and coefficients reach 200 and nearly cancel (b7 + b8 = −4.1): their
    # double roundings leave residuals up to 1e-11 (a wrong digit before the 12th: 1e-9 on)
    tol = 1e-12 if name != "vern6" else 5e-11
    for order in range(1, tab.order + 1):
        assert np.max(np.abs(_conditions(a, b, order))) < tol, (name, order)
    for order in range(1, tab.embedded + 1):
        assert np.max(np.abs(_conditions(a, bhat, order))) < tol, (name, order)
    # and no more: each fails at the next order
    assert np.max(np.abs(_conditions(a, bhat, tab.embedded + 1))) > 1e-6
    assert np.max(np.abs(_conditions(a, b, tab.order + 1))) > 1e-6


@pytest.mark.parametrize(("name", "order"), [("tsit5", 4), ("bs3", 3), ("vern6", 5)])
def test_continuous_extensions_have_their_order_at_every_theta(name, order):
    """b_i(θ) satisfies the order conditions of the step θh (θ^|t|/γ(t) for each tree t) up
    to its order, over every stage the interpolant uses; it is 0 at θ = 0 and b at θ = 1."""
    tab = tableau(name)
    a, c = tab.a, tab.c
    tol = 1e-12 if name != "vern6" else 5e-11  # its polynomials' coefficients reach 22,000
    for th in (0.0, 0.17, 0.5, 0.83, 1.0):
        w = tab.theta @ th ** np.arange(tab.degree + 1)
        for k in range(1, order + 1):
            for t in _trees(k):
                phi, gamma = _weights(t, a, c)
                assert w @ phi == pytest.approx(th**k / gamma, abs=tol), (name, th, t)
        if th == 1.0:
            np.testing.assert_allclose(w, tab.b, atol=tol)
        if th == 0.0:
            assert np.all(w == 0)
    d = tab.interpolant_at_end()  # the same polynomials in s = θ − 1
    for th in (0.3, 0.9):
        np.testing.assert_allclose(
            d @ (th - 1) ** np.arange(tab.degree + 1),
            tab.theta @ th ** np.arange(tab.degree + 1),
            atol=1e-10,
        )


def test_the_symplectic_compositions_are_consistent_and_fourth_order():
    assert VERLET.sum() == 1.0
    assert YOSHIDA4.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.sum(YOSHIDA4**3) == pytest.approx(0.0, abs=1e-14)  # kills the h³ error term
    np.testing.assert_array_equal(YOSHIDA4, YOSHIDA4[::-1])  # symmetric: even order


# --- a closed form ----------------------------------------------------------------------------
@nb.njit
def _planar(t, u, du, p):
    """Three planar systems in one compiled function (each function compiles the native loops
    anew: one serves them all), chosen by p[1]: 0 the harmonic oscillator u'' = -p[0] u, 1 the
    pendulum u'' = -p[0] sin u, 2 the limit cycle of r' = r(1 − r²), φ' = 1 in polar
    coordinates, whose radius is r = (1 + (1/r0² − 1) e^{−2t})^{−1/2}."""
    if p[1] == 0.0:
        du[0] = u[1]
        du[1] = -p[0] * u[0]
    elif p[1] == 1.0:
        du[0] = u[1]
        du[1] = -p[0] * math.sin(u[0])
    else:
        r2 = u[0] * u[0] + u[1] * u[1]
        du[0] = -u[1] + u[0] * (1.0 - r2)
        du[1] = u[0] + u[1] * (1.0 - r2)


OSCILLATOR, PENDULUM, LIMIT_CYCLE = 0.0, 1.0, 2.0


@nb.njit
def _cos_condition(t, u, out, p):
    out[0] = u[0]


OMEGA = 2.0


def _oscillator_problem(t1=10.0):
    return ODEProblem(
        ODEFunction(_planar), np.array([1.0, 0.0]), (0.0, t1), np.array([4.0, OSCILLATOR])
    )


def _closed_form(t):
    return np.stack([np.cos(OMEGA * t), -OMEGA * np.sin(OMEGA * t)], axis=-1)


def _fixed_step_run(name, h, prob, **kw):
    if name in SYMPLECTIC:
        return solve(prob, name, dt=h, nq=1, progress=False, **kw)
    # an error test that always passes and steps capped at h: a fixed-step run
    return solve(prob, name, max_step=h, rtol=1e3, atol=1e3, progress=False, **kw)


@pytest.mark.parametrize("name", ADAPTIVE + SYMPLECTIC)
def test_observed_order_of_convergence_on_a_closed_form(name):
    """The error at the end falls as h^p when the step halves: the RK methods on a nonlinear
    system (a limit cycle in the plane; on a linear problem Verner's pair would show its
    stability polynomial's order 8), the symplectic ones on the harmonic oscillator. Measured
    (the steps not yet fully asymptotic: a little above p) 5.53, 2.98, 6.63, 2.00, 4.00."""
    if name in SYMPLECTIC:
        prob, exact, hs = _oscillator_problem(), _closed_form(10.0), [0.1, 0.05]
    else:
        t1, r0 = 3.0, 0.5
        prob = ODEProblem(
            ODEFunction(_planar), np.array([r0, 0.0]), (0.0, t1), np.array([0.0, LIMIT_CYCLE])
        )
        r = 1.0 / math.sqrt(1.0 + (1.0 / r0**2 - 1.0) * math.exp(-2.0 * t1))
        exact = np.array([r * math.cos(t1), r * math.sin(t1)])
        hs = {"tsit5": [0.05, 0.025], "bs3": [0.05, 0.025], "vern6": [0.1, 0.05]}[name]
    errs = []
    for h in hs:
        sol = _fixed_step_run(name, h, prob)
        assert sol.retcode == "Success"
        errs.append(np.max(np.abs(sol.u[-1] - exact)))
    observed = math.log2(errs[0] / errs[1])
    assert ORDERS[name] - 0.3 < observed < ORDERS[name] + 0.8, (name, errs, observed)


@pytest.mark.parametrize("name", ADAPTIVE)
def test_tolerance_is_met_and_samples_do_not_change_the_steps(name):
    prob = _oscillator_problem()
    sparse = solve(prob, name, saveat=[10.0], rtol=1e-8, atol=1e-10, progress=False)
    dense = solve(prob, name, saveat=1e-3, rtol=1e-8, atol=1e-10, progress=False)
    # the samples are interpolated inside the steps, never stepped onto
    assert dense.stats["steps"] == sparse.stats["steps"]
    extra = dense.stats["nfev"] - sparse.stats["nfev"]
    # Verner's interpolant has a stage of its own, computed once per interpolated step
    assert extra == 0 if name != "vern6" else 0 < extra <= dense.stats["steps"]
    np.testing.assert_array_equal(dense.u[-1], sparse.u[-1])
    assert len(dense.t) == 10_001
    err = np.max(np.abs(dense.u - _closed_form(dense.t)))
    assert err < (3e-6 if name == "bs3" else 1e-7)


def _step_options(name):
    return {"dt": 0.01, "nq": 1} if name in SYMPLECTIC else {"rtol": 1e-8, "atol": 1e-10}


@pytest.mark.parametrize("name", ADAPTIVE + SYMPLECTIC)
def test_one_step_at_a_time_init_save_everystep_and_a_discrete_callback(name):
    """Stepped one step at a time (granplug.ode.init, save_everystep, a DiscreteCallback),
    each method takes the same steps as in one compiled run: a sample at every step's end, on
    the oscillator's closed form, the fixed-step ones exactly dt apart, a saved time landed
    on, and the discrete callback called once per step."""
    prob = _oscillator_problem(2.0)
    opts = _step_options(name)
    whole = solve(prob, name, progress=False, **opts)
    every = solve(prob, name, save_everystep=True, progress=False, **opts)
    steps = whole.stats["steps"]
    assert every.stats["steps"] == steps and len(every.t) == steps + 1
    assert np.all(np.diff(every.t) > 0) and every.t[-1] == 2.0
    # Verlet's global error ω³h²t/24 ≈ 7e-5 in phase at ω = 2, h = 0.01, t = 2 (×ω in v)
    tol = {"verlet": 3e-4, "symplectic4": 1e-6, "bs3": 3e-6}.get(name, 1e-7)
    assert np.max(np.abs(every.u - _closed_form(every.t))) < tol
    np.testing.assert_allclose(every.u[-1], whole.u[-1], rtol=0, atol=1e-14)
    if name in SYMPLECTIC:
        np.testing.assert_allclose(np.diff(every.t), 0.01, rtol=1e-9)
    landed = solve(prob, name, save_everystep=True, saveat=[0.5], progress=False, **opts)
    assert 0.5 in landed.t

    integ = granplug.ode.init(prob, name, **opts)
    times = [integ.t]
    for _ in range(5):
        integ.step()
        times.append(integ.t)
        assert np.max(np.abs(integ.u - _closed_form(integ.t))) < tol
    assert np.all(np.diff(times) > 0)
    np.testing.assert_array_equal(times, every.t[:6])

    calls = []
    cb = granplug.ode.DiscreteCallback(lambda u, t, i: True, lambda i: calls.append(i.t))
    sol = solve(prob, name, callback=cb, progress=False, **opts)
    assert len(calls) == steps and sol.retcode == "Success"


@pytest.mark.parametrize("name", ADAPTIVE + SYMPLECTIC)
def test_dense_output_between_steps_converges_at_the_interpolants_order(name):
    """The step's interpolant halfway through each step: its error falls at least at the
    interpolant's order (Tsit5 4, the Hermite cubics 3) as the step halves."""
    prob = _oscillator_problem(2.0)
    errs = []
    for h in (0.1, 0.05):
        sol = _fixed_step_run(name, h, prob, dense=True, saveat=[2.0])
        ts = np.arange(0.5 * h, 2.0 - h, h)  # midpoints of the steps, away from the start
        errs.append(np.max(np.abs(sol.dense(ts) - _closed_form(ts))))
        # a sample at a step's end is the step's value
        np.testing.assert_allclose(sol.dense(np.array([2.0]))[0], sol.u[-1], rtol=0, atol=1e-15)
    order = math.log2(errs[0] / errs[1])
    assert (
        order > {"tsit5": 3.7, "bs3": 2.7, "vern6": 4.7, "verlet": 1.8, "symplectic4": 2.7}[name]
    ), errs


@pytest.mark.parametrize("name", SYMPLECTIC)
def test_symplectic_energy_error_stays_bounded_over_100_ms(name):
    """A pendulum of 1 kHz (amplitude 1 rad) for 100 ms, 100 periods: the energy error
    oscillates, it does not drift (an explicit RK's at the same cost grows steadily)."""
    w2 = (2 * math.pi * 1000.0) ** 2
    prob = ODEProblem(
        ODEFunction(_planar), np.array([1.0, 0.0]), (0.0, 0.1), np.array([w2, PENDULUM])
    )
    dt = {"verlet": 1e-5, "symplectic4": 2e-5}[name]
    sol = solve(prob, name, dt=dt, nq=1, saveat=1e-5, progress=False)
    assert sol.retcode == "Success"
    energy = 0.5 * sol.u[:, 1] ** 2 + w2 * (1.0 - np.cos(sol.u[:, 0]))
    e0 = energy[0]
    dev = np.abs(energy - e0) / e0
    first, last = dev[: len(dev) // 10].max(), dev[-len(dev) // 10 :].max()
    assert dev.max() < {"verlet": 2e-3, "symplectic4": 5e-5}[name]  # 9.1e-4, 2.1e-5
    assert last < 1.5 * first  # no growth from the first 10 ms to the last
    # Tsit5 at a loose tolerance, for contrast: its energy error grows from start to end
    rk = solve(prob, "tsit5", rtol=1e-4, atol=1e-6, saveat=1e-5, progress=False)
    e_rk = np.abs(0.5 * rk.u[:, 1] ** 2 + w2 * (1.0 - np.cos(rk.u[:, 0])) - e0) / e0
    assert e_rk[-len(e_rk) // 10 :].max() > 3 * e_rk[: len(e_rk) // 10].max()


# --- the crystal ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_hexagon():
    """Hexagon of 4 beads per edge (37 beads), struck at the top, 0.4 ms."""
    return scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=4e-4)).build_system()


@pytest.fixture(scope="module")
def independent_velocities():
    times = np.linspace(0.0, 4e-4, 9)
    x, walls, top = hexagon(4)
    return times, x, reference_velocities(x, [STEEL] * len(x), walls, top, (0.0, -1.0), 0.4, times)


@pytest.mark.parametrize(
    ("name", "options"),
    [
        ("tsit5", {"rtol": 1e-11}),
        ("bs3", {"rtol": 1e-9}),
        ("vern6", {"rtol": 1e-11}),
        ("verlet", {"dt": 2.5e-9}),
        ("symplectic4", {"dt": 2e-8}),
    ],
)
def test_the_crystal_follows_the_independent_equations(
    small_hexagon, independent_velocities, name, options
):
    """Within 1e-6 of the paper's equations written again with numpy and integrated by DOP853
    (whose own error is 1.7e-8: tests/test_native_cvode.py)."""
    times, x, v_ref = independent_velocities
    prob = small_hexagon.ode_problem((0.0, 4e-4), rtol=options.pop("rtol", 1e-6))
    sol = solve(prob, name, saveat=times, progress=False, **options)
    assert sol.retcode == "Success" and sol.stats["python_callbacks"] == 0
    assert worst_error(small_hexagon, sol, x, v_ref) <= 1e-6


def test_verlet_keeps_the_crystals_energy_without_drift(small_hexagon):
    prob = small_hexagon.ode_problem((0.0, 2e-3))
    sol = solve(prob, "verlet", dt=2e-8, saveat=1e-5, progress=False)
    e = small_hexagon.total_energy(sol.u)
    dev = np.abs(e - e[0]) / e[0]
    assert dev.max() < 1e-4
    assert dev[-20:].max() < 2 * dev[20:40].max() + 1e-12


@pytest.mark.parametrize(
    ("name", "options", "tol"),
    [
        ("tsit5", {"rtol": 1e-10}, 1e-9),
        ("bs3", {"rtol": 1e-9}, 1e-8),
        ("vern6", {"rtol": 1e-10}, 1e-9),
        ("verlet", {"dt": 1e-8}, 1e-9),
        ("symplectic4", {"dt": 5e-8}, 1e-9),
    ],
)
def test_interior_freezes_located_on_the_interpolant_match_cvode(name, options, tol):
    system, prob = interior_problem(5, 1.5e-3, rtol=1e-11)
    ref = solve(prob, "cvode-adams", saveat=[prob.tspan[1]], progress=False)
    t_ref = np.array(sorted(e.t for e in ref.events if e.name == "freeze"))
    assert len(t_ref) == 6
    rtol = options.pop("rtol", None)
    if rtol is not None:
        prob = system.ode_problem(prob.tspan, rtol=rtol)
    sol = solve(prob, name, saveat=[prob.tspan[1]], progress=False, **options)
    assert sol.retcode == "Success", sol.message
    freezes = sorted((e for e in sol.events if e.name == "freeze"), key=lambda e: e.t)
    assert len(freezes) == 6  # every wall comes back once and freezes there
    np.testing.assert_allclose([e.t for e in freezes], t_ref, rtol=0, atol=tol)
    for e in freezes:  # the wall's displacement at the located time is (nearly) zero
        assert abs(e.u_before[system.moving_walls[e.info["wall"]].dof]) < 1e-12
    assert sol.stats["python_callbacks"] == 0


def test_dense_output_through_events_matches_the_samples():
    system, prob = interior_problem(5, 1.5e-3, rtol=1e-9)
    times = np.linspace(0.0, 1.5e-3, 31)
    sol = solve(prob, "tsit5", saveat=times, dense=True, progress=False)
    assert len(sol.events) >= 6
    # the dense output at the sample times is what the samples were (interpolated alike)
    np.testing.assert_allclose(sol.dense(times[1:]), sol.u[1:], rtol=0, atol=1e-14)


class _Batches:
    def __init__(self):
        self.ts, self.sizes = [], []

    def on_samples(self, ts, us):
        self.ts.extend(ts.tolist())
        self.sizes.append(len(ts))
        self.last = us[-1].copy()


class _Single:
    def __init__(self):
        self.ts = []

    def on_sample(self, t, u):
        self.ts.append(t)


@pytest.mark.parametrize(("name", "options"), [("tsit5", {}), ("verlet", {"dt": 2e-8})])
def test_observers_get_every_sample_in_compiled_batches(name, options):
    system, prob = interior_problem(5, 1.5e-3, rtol=1e-8)
    times = np.linspace(0.0, 1.5e-3, 601)
    batches, single = _Batches(), _Single()
    sol = solve(prob, name, saveat=times, observers=[batches, single], progress=False, **options)
    assert sol.retcode == "Success" and len(sol.events) == 6
    np.testing.assert_array_equal(batches.ts, times)
    np.testing.assert_array_equal(single.ts, times)
    np.testing.assert_array_equal(sol.t, times)
    np.testing.assert_array_equal(batches.last, sol.u[-1])
    assert max(batches.sizes) > 1  # whole batches, not one sample at a time


# --- what they refuse -------------------------------------------------------------------------
def test_symplectic_methods_refuse_velocity_dependent_forces():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 3},
            "contact": {
                "law": "hertz-viscoelastic",
                "wall_law": "wall-hertz-viscoelastic",
                "damping": 3e5,
            },
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 1e-4},
        }
    )
    system = sc.build_system()
    prob = system.ode_problem((0.0, 1e-4))
    for name in SYMPLECTIC:
        with pytest.raises(ValueError, match="depend on the velocities"):
            solve(prob, name, dt=1e-8, progress=False)
    # the general methods take it
    assert solve(prob, "tsit5", progress=False).retcode == "Success"


def test_what_the_native_methods_refuse():
    osc = _oscillator_problem()
    with pytest.raises(granplug.errors.ScenarioError, match="required"):
        solve(osc, "verlet", nq=1, progress=False)  # no dt
    with pytest.raises(ValueError, match="second-order"):
        solve(osc, "verlet", dt=0.1, progress=False)  # no nq, and the problem does not say
    with pytest.raises(ValueError, match="state must be"):
        solve(osc, "verlet", dt=0.1, nq=2, progress=False)

    def python_rhs(t, u, du, p):
        du[0] = u[1]
        du[1] = -u[0]

    py = ODEProblem(python_rhs, np.array([1.0, 0.0]), (0.0, 1.0))
    with pytest.raises(ValueError, match="numba function"):
        solve(py, "tsit5", progress=False)
    cb = granplug.ode.ContinuousCallback(lambda t, u, p: u[0], lambda integ: None)
    with pytest.raises(ValueError, match="compiled conditions"):
        solve(osc, "tsit5", callback=cb, progress=False)


def test_a_compiled_condition_of_ones_own_is_located():
    """A user's event with a numba condition (Condition.g): u = cos 2t crosses zero downwards
    at π/4 and 5π/4; the events terminate nothing and are found on the interpolant."""
    from granplug.ode.native import Condition

    cb = granplug.ode.ContinuousCallback(
        lambda t, u, p: u[0],
        lambda integ: None,
        direction=-1,
        native=Condition(None, None, _cos_condition),
    )
    prob = _oscillator_problem(4.0)
    for name, kw in [("tsit5", {"rtol": 1e-10, "atol": 1e-12}), ("verlet", {"dt": 1e-4, "nq": 1})]:
        sol = solve(prob, name, callback=cb, progress=False, **kw)
        np.testing.assert_allclose(
            [e.t for e in sol.events], [math.pi / 4, 5 * math.pi / 4], atol=1e-7
        )


def test_the_solvers_are_registered_and_cvode_stays_the_default():
    for name in ADAPTIVE + SYMPLECTIC:
        assert get_algorithm(name).name == name
    assert solve(_oscillator_problem(), progress=False).alg == "cvode-adams"


def test_a_scenario_runs_a_symplectic_solver_with_its_step(independent_velocities):
    """``run.solver = "symplectic4"`` with ``run.solver_options.dt``: the scenario's algorithm
    carries the step, and the run follows the independent equations."""
    times, x, v_ref = independent_velocities
    sc = scenario_from_dict(
        hexagon_dict(4, v0=0.4, t_end=4e-4, solver="symplectic4", solver_options={"dt": 2e-8})
    )
    system = sc.build_system()
    alg = sc.algorithm()
    assert alg.name == "symplectic4" and alg.opts["dt"] == 2e-8
    sol = solve(sc.problem(system), alg, saveat=times, progress=False)
    assert sol.alg == "symplectic4" and sol.stats["steps"] == 20_000
    assert worst_error(system, sol, x, v_ref) <= 1e-6


def test_delayed_strikes_are_stepped_onto_and_match_cvode():
    """Two strikes at preset times (0.1 and 0.25 ms): every method lands a step on each,
    restarts there, and follows CVODE at rtol 1e-12 to 1e-6 (measured 5e-8, 8e-9, 1e-9, 8e-8)."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [
                {"kind": "single", "edge": "top", "v0": 0.4, "at": 1e-4},
                {"kind": "single", "edge": "bottom", "v0": 0.3, "at": 2.5e-4},
            ],
            "run": {"t_end": 5e-4},
        }
    )
    system = sc.build_system()
    times = np.linspace(0, 5e-4, 51)
    ref = solve(system.ode_problem((0, 5e-4), rtol=1e-12), saveat=times, progress=False)
    vr = system.velocity(ref.u)
    for name, kw in [
        ("tsit5", {}),
        ("vern6", {}),
        ("symplectic4", {"dt": 2e-8}),
        ("verlet", {"dt": 5e-9}),
    ]:
        sol = solve(
            system.ode_problem((0, 5e-4), rtol=1e-10), name, saveat=times, progress=False, **kw
        )
        assert [(e.name, e.t) for e in sol.events] == [("strike", 1e-4), ("strike", 2.5e-4)]
        assert sol.stats["restarts"] == 2
        v = system.velocity(sol.u)
        err = max(np.linalg.norm(v[k] - vr[k]) / np.linalg.norm(vr[k]) for k in range(11, 51))
        assert err < 1e-6, (name, err)


def test_first_step_replaces_the_starting_estimate():
    """``first_step`` is the first step tried: no RHS call for Hairer's estimate, and the
    same accuracy."""
    prob = _oscillator_problem()
    own = solve(prob, "tsit5", rtol=1e-8, atol=1e-10, progress=False)
    given = solve(prob, "tsit5", rtol=1e-8, atol=1e-10, first_step=1e-3, progress=False)
    assert given.stats["nfev"] != own.stats["nfev"]
    for sol in (own, given):
        assert np.max(np.abs(sol.u[-1] - _closed_form(10.0))) < 1e-7
    # with an error test that always passes and max_step = first_step, every step is that
    # step from the first on: 20 of 0.5, one RHS call at the start and 6 per step (FSAL)
    fixed = solve(prob, "tsit5", first_step=0.5, max_step=0.5, rtol=1e3, atol=1e3, progress=False)
    assert fixed.stats["steps"] == 20 and fixed.stats["nfev"] == 1 + 6 * 20
    estimated = solve(prob, "tsit5", max_step=0.5, rtol=1e3, atol=1e3, progress=False)
    assert estimated.stats["steps"] > 20  # Hairer's estimate starts smaller, then grows


def test_the_loops_take_the_parameters_as_an_address_or_as_they_are_if_need_be(monkeypatch):
    """The loops take the parameters as an address (one compiled loop for every type of
    parameters) and the harmonic oscillator follows its closed form; parameters that a Box
    could not hold would go in as they are (the loops then compiled for their type)."""
    from granplug.ode import boxed, rk

    t = np.linspace(0.0, 2.0, 21)
    prob = _oscillator_problem(2.0)
    sol = solve(prob, "tsit5", saveat=t, rtol=1e-10, atol=1e-12, progress=False)
    np.testing.assert_allclose(sol.u, _closed_form(t), atol=1e-7)
    assert any(key[0] is rk.rk_batch and key[1][0] == nb.types.int64 for key in rk._COMPILED)
    stepper = rk.RKStepper(prob, rtol=1e-6, atol=1e-8, events=None)
    assert isinstance(stepper._address, int) and stepper._erasure is not None

    def refuse(p, failure):
        raise TypeError("no box for these")

    monkeypatch.setattr(boxed, "box", refuse)
    stepper = rk.RKStepper(prob, rtol=1e-6, atol=1e-8, events=None)
    assert stepper._erasure is None and stepper._f is prob.f.f
    assert stepper._address is stepper.p
