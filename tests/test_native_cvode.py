"""The native CVODE (``cvode-adams``, ``cvode-bdf``): SUNDIALS driven through ctypes with
compiled callbacks. Checked against independent facts: the paper's equations written again
with numpy and integrated by scipy's DOP853, scikit-sundae's own driver of the same library,
scipy's root finding, energy conservation, CVODE's own counters and the process's memory."""

from __future__ import annotations

import ctypes
import dataclasses
import gc
import os
import pickle
import warnings

import numpy as np
import pytest
from conftest import hexagon_dict
from granplug_plugins.observers.energy import COLUMNS
from independent import STEEL, hexagon, reference_velocities, worst_error

import granplug
from granplug.app.scenario import scenario_from_dict
from granplug.ode import CallbackSet, ODEProblem, solve, sundials
from granplug.ode.cvode import CVodeStepper
from granplug.ode.solution import InterpolationWarning

# scikit-sundae's CVODE configuration (Adams, Newton with SPGMR on J·v = 0, CVODE's own
# convergence coefficient), the native default's before the fixed point became the default
NEWTON = {"nonlinear_solver": "newton", "jacobian": "none", "nonlinear_conv_coef": 0.1}


@pytest.fixture(scope="module")
def small_hexagon():
    """Hexagon of 4 beads per edge (37 beads), struck at the top, 0.4 ms."""
    sc = scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=4e-4))
    return sc.build_system()


def interior_problem(size: int, t_end: float, rtol: float):
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "strikers": [{"kind": "interior", "site": [0.0, 0.0], "v0": 0.4}],
            "run": {"t_end": t_end},
        }
    )
    system = sc.build_system()
    return system, system.ode_problem((0.0, t_end), rtol=rtol)


def test_the_loaded_libraries_are_sundials_7_with_32_bit_indices():
    lib = sundials.load()
    assert lib.version[0] == 7
    # scikit-sundae's wheel is built with sunindextype = int (its build configuration)
    from sksundae import _cy_common

    assert _cy_common.config["SUNDIALS_VERSION"] == ".".join(map(str, lib.version))
    assert ctypes.sizeof(lib.index_type) == 4


def test_native_adams_and_bdf_follow_the_independent_equations_to_1e8(small_hexagon):
    system = small_hexagon
    times = np.linspace(0.0, 4e-4, 9)
    x, walls, top = hexagon(4)
    v_ref = reference_velocities(x, [STEEL] * len(x), walls, top, (0.0, -1.0), 0.4, times)
    prob = system.ode_problem((0.0, 4e-4), rtol=1e-12)
    adams = solve(prob, "cvode-adams", saveat=times, progress=False)
    assert adams.retcode == "Success" and adams.stats["python_callbacks"] == 0
    # the reference (DOP853 at rtol 1e-11 on the numpy equations) carries its own error:
    # native, scikit-sundae and DOP853 on granplug's RHS all converge to 1.73e-8 from it as
    # their tolerance falls to 1e-13, so 1e-8 is asserted between the tight runs below
    assert worst_error(system, adams, x, v_ref) <= 2.5e-8

    def worst_difference(a, b):
        va, vb = system.velocity(a.u), system.velocity(b.u)
        return max(np.linalg.norm(va[k] - vb[k]) / np.linalg.norm(vb[k]) for k in range(1, 9))

    # scikit-sundae's driver of the same library (Newton, Python callbacks) at the same rtol
    sk = solve(prob, "sksundae-adams", saveat=times, progress=False)
    assert worst_difference(adams, sk) <= 1e-8
    # scipy's DOP853 on granplug's own right-hand side
    dop = solve(
        system.ode_problem((0.0, 4e-4), rtol=1e-13), "scipy-dop853", saveat=times, progress=False
    )
    assert worst_difference(adams, dop) <= 1e-8
    # CVODE's fixed-point iteration instead of Newton with J·v = 0
    fixed = solve(prob, "cvode-adams", saveat=times, progress=False, nonlinear_solver="fixedpoint")
    assert fixed.stats["python_callbacks"] == 0 and "njev" in fixed.stats
    assert worst_difference(fixed, dop) <= 1e-8
    # BDF with Newton + SPGMR on the analytic J·v: its products were used
    bdf = solve(
        system.ode_problem((0.0, 4e-4), rtol=1e-10), "cvode-bdf", saveat=times, progress=False
    )
    assert bdf.stats["njev"] > 0 and bdf.stats["python_callbacks"] == 0
    assert worst_error(system, bdf, x, v_ref) <= 1e-6


def test_interior_freezes_are_found_at_the_same_times_by_three_root_finders():
    system, prob = interior_problem(5, 1.5e-3, rtol=1e-11)
    runs = {
        alg: solve(prob, alg, saveat=[prob.tspan[1]], progress=False)
        for alg in ("cvode-adams", "sksundae-adams", "scipy-dop853")
    }
    times = {}
    for alg, sol in runs.items():
        assert sol.retcode == "Success", alg
        freezes = [e for e in sol.events if e.name == "freeze"]
        assert len(freezes) == 6, alg  # every wall comes back once
        times[alg] = np.array(sorted(e.t for e in freezes))
    # CVODE's own root finding, natively and through scikit-sundae, and scipy's Brent
    # iteration on DOP853's dense output agree on every freeze
    np.testing.assert_allclose(times["cvode-adams"], times["sksundae-adams"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(times["cvode-adams"], times["scipy-dop853"], rtol=0, atol=1e-9)
    assert 0 < times["cvode-adams"][0] < times["cvode-adams"][-1] < prob.tspan[1]


def test_root_finding_calls_no_python():
    system, prob = interior_problem(5, 1.5e-3, rtol=1e-8)
    calls = [0]
    (freeze,) = [cb for cb in prob.callback.flatten() if cb.name == "freeze"]
    python_condition = freeze.condition

    def counting(out, t, u, p):
        calls[0] += 1
        python_condition(out, t, u, p)

    probed = dataclasses.replace(freeze, condition=counting)
    others = [cb for cb in prob.callback.flatten() if cb is not freeze]
    prob = granplug.remake(prob, callback=CallbackSet(probed, *others))
    sol = solve(prob, "cvode-adams", progress=False)
    assert len([e for e in sol.events if e.name == "freeze"]) == 6
    assert sol.stats["ngev"] > 100  # CVODE evaluated the conditions at every step ...
    assert calls[0] == 0  # ... and never through the Python condition
    assert sol.stats["python_callbacks"] == 0
    # the same probe does count when the condition has no compiled form
    plain = dataclasses.replace(probed, native=None)
    sol = solve(
        granplug.remake(prob, callback=CallbackSet(plain, *others)), "cvode-adams", progress=False
    )
    assert calls[0] == sol.stats["ngev"] > 100


def test_energy_is_conserved_within_its_bound(paper_hexagon):
    # docs: the default tolerances keep the paper strike's energy drift under 1e-4 over 2 ms
    system = paper_hexagon.build_system()
    prob = system.ode_problem((0.0, 2e-3))
    sol = solve(prob, "cvode-adams", saveat=1e-5, progress=False)
    te = system.total_energy(sol.u)
    e0 = 0.5 * system.masses[2 * system.n_beads] * 0.4**2  # the striker's kinetic energy
    assert te[0] == pytest.approx(e0, rel=1e-14)
    assert np.max(np.abs(te - e0)) / e0 <= 1e-4


def test_the_native_newton_setting_reproduces_scikit_sundaes_numerics(small_hexagon):
    # the same CVODE configuration (Adams, Newton, SPGMR on J·v = 0) driven two ways: the
    # trajectories agree far below the tolerance, and so do the counts of RHS evaluations
    prob = small_hexagon.ode_problem((0.0, 4e-4))
    native = solve(prob, "cvode-adams", saveat=[4e-4], progress=False, **NEWTON)
    sk = solve(prob, "sksundae-adams", saveat=[4e-4], progress=False)
    v, vs = small_hexagon.velocity(native.u[-1]), small_hexagon.velocity(sk.u[-1])
    assert np.abs(v - vs).max() <= 1e-9 * np.abs(vs).max()
    assert native.stats["nfev"] == sk.stats["nfev"]


def test_one_compiled_callback_serves_every_system_of_the_same_laws():
    a = scenario_from_dict(hexagon_dict(3, v0=0.2, t_end=1e-4)).build_system()
    b = scenario_from_dict(hexagon_dict(4, v0=0.4, t_end=1e-4)).build_system()
    assert a.kernels.cvode.rhs is b.kernels.cvode.rhs
    for system in (a, b):
        prob = system.ode_problem((0.0, 1e-4), rtol=1e-10)
        native = solve(prob, "cvode-adams", saveat=[1e-4], progress=False)
        ref = solve(prob, "scipy-dop853", saveat=[1e-4], progress=False)
        v, vr = system.velocity(native.u[-1]), system.velocity(ref.u[-1])
        assert np.abs(v - vr).max() <= 1e-7 * np.abs(vr).max()


def test_a_python_problem_runs_through_python_callbacks():
    def oscillator(t, u, du, p):
        du[0] = u[1]
        du[1] = -p[0] * u[0]

    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 2.0), np.array([4.0]))
    sol = solve(prob, "cvode-adams", saveat=[2.0], rtol=1e-10, atol=1e-12, progress=False)
    np.testing.assert_allclose(sol.u[-1], [np.cos(4.0), -2.0 * np.sin(4.0)], atol=1e-8)
    assert sol.stats["python_callbacks"] == sol.stats["nfev"] > 0


def test_an_exception_in_a_python_rhs_reaches_the_caller():
    def broken(t, u, du, p):
        raise ZeroDivisionError("in the rhs")

    with pytest.raises(ZeroDivisionError, match="in the rhs"):
        solve(ODEProblem(broken, [1.0], (0.0, 1.0)), "cvode-adams", progress=False)


def test_a_library_of_another_major_version_is_refused(monkeypatch):
    monkeypatch.setattr(sundials, "_LIBRARY", None)
    monkeypatch.setattr(sundials, "_version", lambda core: (6, 7, 0))
    with pytest.raises(sundials.SundialsError, match=r"version 6\.7\.0.*SUNDIALS 7\.x API"):
        sundials.load()
    system = scenario_from_dict(hexagon_dict(3, t_end=1e-5)).build_system()
    with pytest.raises(sundials.SundialsError, match="sksundae-adams"):
        solve(system.ode_problem((0.0, 1e-5)), "cvode-adams", progress=False)


def test_missing_libraries_are_named(tmp_path):
    with pytest.raises(sundials.SundialsError, match="no libsundials_core"):
        sundials.load(tmp_path)


def test_the_stepper_frees_its_memory_when_closed(small_hexagon):
    prob = small_hexagon.ode_problem((0.0, 1e-5))
    with CVodeStepper(prob, rtol=1e-6, atol=1e-9, events=None) as stepper:
        stepper.reset(0.0, prob.u0)
        assert stepper.advance(1e-5, 1e-5).status == "ok"
        assert stepper.stats()["nfev"] > 0
    assert stepper.closed
    stepper.close()  # twice is harmless


def _rss_bytes() -> int:
    with open(f"/proc/{os.getpid()}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc")
def test_a_thousand_small_solves_leave_memory_flat(small_hexagon):
    # each solve makes a SUNDIALS context, CVODE memory block, nonlinear solver and vectors
    # (about 40 kB for this 152-component state): 1,000 leaked ones would add some 40 MB
    prob = small_hexagon.ode_problem((0.0, 2e-6))

    def solves(k):
        for _ in range(k):
            sol = solve(prob, "cvode-adams", progress=False)
            assert sol.retcode == "Success"

    solves(200)  # warm up allocator pools
    gc.collect()
    before = _rss_bytes()
    solves(1000)
    gc.collect()
    grown = _rss_bytes() - before
    assert grown < 4 * 2**20, f"RSS grew by {grown / 2**20:.1f} MB over 1,000 solves"


class _PerSample:
    def __init__(self):
        self.t, self.u = [], []

    def on_sample(self, t, u):
        self.t.append(t)
        self.u.append(u.copy())


class _Batched:
    def __init__(self):
        self.t, self.u, self.calls = [], [], 0

    def on_samples(self, ts, us):
        self.calls += 1
        self.t.extend(ts.tolist())
        self.u.extend(us.copy())


class _CountingBatches:
    """The native CVODE with its calls counted: Python runs once per batch, not per sample."""

    name = "counting"

    def __init__(self):
        from granplug_plugins.solvers.native_cvode import NativeCVODEAdams

        self.alg, self.opts = NativeCVODEAdams(**NEWTON), {}
        self.batches = self.singles = 0

    def stepper(self, prob, **kw):
        st = self.alg.stepper(prob, **kw)
        batch, single = st.advance_batch, st.advance

        def advance_batch(*args):
            self.batches += 1
            return batch(*args)

        def advance(*args):
            self.singles += 1
            return single(*args)

        st.advance_batch, st.advance = advance_batch, advance
        return st


def test_samples_are_saved_in_compiled_batches_and_observers_see_each_in_order():
    system, prob = interior_problem(5, 1.5e-3, rtol=1e-9)
    alg = _CountingBatches()
    per, bat = _PerSample(), _Batched()
    sol = solve(prob, alg, saveat=1e-6, observers=[per, bat], progress=False)
    assert sol.retcode == "Success" and len(sol.t) == 1501
    n_events = len(sol.events)
    assert n_events == 6
    # Python once per batch of up to 256 samples, plus once per event restart, not per sample
    assert alg.batches <= 1500 // 256 + 1 + 2 * n_events and alg.singles == 0
    # both kinds of observer got every saved sample, in order, equal to the solution's
    np.testing.assert_array_equal(per.t, sol.t)
    np.testing.assert_array_equal(bat.t, sol.t)
    np.testing.assert_array_equal(np.array(per.u), sol.u)
    np.testing.assert_array_equal(np.array(bat.u), sol.u)
    assert bat.calls < len(sol.t) / 50
    # scikit-sundae's per-sample driver of the same CVODE configuration: same samples
    sk = solve(prob, "sksundae-adams", saveat=1e-6, progress=False)
    np.testing.assert_array_equal(sk.t, sol.t)
    v, vs = system.velocity(sol.u), system.velocity(sk.u)
    assert np.abs(v - vs).max() <= 1e-7 * np.abs(vs).max()


def test_a_run_that_keeps_only_the_last_sample_ends_where_a_full_one_does(small_hexagon):
    prob = small_hexagon.ode_problem((0.0, 2e-4))
    full = solve(prob, saveat=1e-6, progress=False)
    last = _Batched()
    lean = solve(prob, saveat=1e-6, save_samples=False, observers=[last], progress=False)
    assert list(lean.t) == [2e-4] and lean.stats["samples"] == len(full.t) == 201
    np.testing.assert_array_equal(lean.u[-1], full.u[-1])
    np.testing.assert_array_equal(np.array(last.u), full.u)


def test_an_observer_failing_inside_a_batch_keeps_the_samples_up_to_its_failure(small_hexagon):
    from granplug.errors import ObserverError

    class Broken:
        name = "broken-observer"

        def on_sample(self, t, u):
            if t > 1.0e-4 + 1e-12:
                raise RuntimeError("disk full")

    prob = small_hexagon.ode_problem((0.0, 2e-4))
    with pytest.raises(ObserverError, match="broken-observer") as err:
        solve(prob, saveat=1e-6, observers=[Broken()], progress=False)
    kept = err.value.solution
    assert len(kept.t) == 102 and kept.t[-1] == pytest.approx(1.01e-4, rel=1e-12)
    full = solve(prob, saveat=1e-6, progress=False)
    np.testing.assert_array_equal(kept.u, full.u[:102])


@pytest.mark.parametrize("alg", ["cvode-adams", "cvode-bdf", "sksundae-adams", "scipy-rk45"])
def test_sol_between_dense_samples_matches_a_solve_saved_there(small_hexagon, alg):
    system = small_hexagon
    prob = system.ode_problem((0.0, 2e-4), rtol=1e-8)
    dense = solve(prob, alg, saveat=1e-7, progress=False)
    at = np.sort(np.random.default_rng(7).uniform(1e-6, 2e-4, 12))
    direct = solve(prob, alg, saveat=at, progress=False)
    peak = np.abs(system.velocity(dense.u)).max()
    with warnings.catch_warnings():
        warnings.simplefilter("error", InterpolationWarning)  # dense enough: no warning
        got = dense(at)
    assert np.abs(system.velocity(got) - system.velocity(direct.u)).max() <= 1e-6 * peak


def test_sol_warns_when_the_samples_are_too_sparse_for_it(small_hexagon):
    # without saveat only t0 and t1 are kept: the cubic between them is not the solution
    sol = solve(small_hexagon.ode_problem((0.0, 2e-4)), progress=False)
    assert list(sol.t) == [0.0, 2e-4]
    with pytest.warns(InterpolationWarning, match="integrator steps"):
        sol(1e-4)


def test_a_pickled_problem_keeps_its_compiled_callbacks_and_solves_the_same():
    # a problem sent to another process (a Dask worker) names its kernels: unpickled, they are
    # that process's, with their compiled CVODE callbacks and freeze condition, so the copy
    # solves bit for bit as the original
    import cloudpickle

    system, prob = interior_problem(5, 1.5e-3, rtol=1e-8)
    copy = pickle.loads(cloudpickle.dumps(prob))
    assert copy.f.native is system.kernels.cvode
    here = solve(prob, saveat=[1.5e-3], progress=False)
    there = solve(copy, saveat=[1.5e-3], progress=False)
    assert len(here.events) == len(there.events) == 6
    assert [e.t for e in there.events] == [e.t for e in here.events]
    np.testing.assert_array_equal(there.u, here.u)


def test_without_its_compiled_callbacks_a_problem_solves_the_same():
    # compiled callbacks pickled by themselves come back as None; a problem without them (made
    # by hand, or its function replaced) has the stepper compile its own RHS
    import cloudpickle

    system, prob = interior_problem(5, 1.5e-3, rtol=1e-8)
    assert pickle.loads(cloudpickle.dumps(system.kernels.cvode)) is None
    bare = granplug.remake(prob, f=dataclasses.replace(prob.f, native=None))
    bare = pickle.loads(cloudpickle.dumps(bare))
    assert bare.f.native is None
    here = solve(prob, saveat=[1.5e-3], progress=False)
    there = solve(bare, saveat=[1.5e-3], progress=False)
    assert len(here.events) == len(there.events) == 6
    np.testing.assert_allclose([e.t for e in there.events], [e.t for e in here.events], atol=1e-12)
    np.testing.assert_allclose(there.u, here.u, rtol=0, atol=1e-12)


def test_the_built_in_observers_measure_the_same_from_batches_as_sample_by_sample(tmp_path):
    # energy and front from the native CVODE's batches against the same observers fed one
    # sample at a time by scikit-sundae's driver of the same CVODE configuration
    d = hexagon_dict(6, t_end=6e-4, save_every=1e-6)
    d["observers"] = [{"kind": "energy", "plot": ""}, {"kind": "front"}]
    runs = {}
    for solver in ("cvode-adams", "sksundae-adams"):
        d["run"]["solver"] = solver
        d["run"]["solver_options"] = NEWTON if solver == "cvode-adams" else {}
        runs[solver] = scenario_from_dict(d).run(tmp_path / solver, progress=False)
    a, b = runs["cvode-adams"].metrics, runs["sksundae-adams"].metrics
    assert a["front_speed"] == pytest.approx(b["front_speed"], rel=1e-9)
    assert a["max_kinetic_energy"] == pytest.approx(b["max_kinetic_energy"], rel=1e-9)
    ea = np.loadtxt(tmp_path / "cvode-adams" / "energy.csv", delimiter=",", skiprows=1)
    eb = np.loadtxt(tmp_path / "sksundae-adams" / "energy.csv", delimiter=",", skiprows=1)
    assert ea.shape == eb.shape == (601, len(COLUMNS))
    np.testing.assert_array_equal(ea[:, 0], eb[:, 0])
    np.testing.assert_allclose(ea[:, 1:], eb[:, 1:], rtol=1e-8, atol=1e-20)


def test_snapshot_panels_from_batches_are_the_samples_at_their_times(small_hexagon, tmp_path):
    from granplug_plugins.observers.snapshots import Snapshots

    from granplug.app.runner import observe

    system = small_hexagon
    panels = [1.0e-4, 2.75e-4]
    times = np.union1d(np.arange(0, 301) * 1e-6, panels)
    prob = system.ode_problem((0.0, 3e-4))
    snap = Snapshots(out=tmp_path, times=panels)
    sol = solve(prob, saveat=times, observers=observe(system, [snap]), progress=False)
    got = snap.reached()
    assert [t for t, _ in got] == panels
    for t, speed in got:
        row = int(np.flatnonzero(sol.t == t)[0])
        np.testing.assert_array_equal(speed, system.speed(sol.u[row]))
