"""The ODE layer on problems with known solutions, with both CVODE and scipy underneath."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

import granplug
from granplug import (
    CallbackSet,
    ContinuousCallback,
    ObserverError,
    ODEProblem,
    PresetTimeCallback,
    VectorContinuousCallback,
    remake,
    solve,
)

ALGS = ["cvode-adams", "cvode-bdf", "scipy-dop853", "scipy-rk45"]


@nb.njit
def oscillator(t, u, du, p):
    du[0] = u[1]
    du[1] = -p[0] * u[0]


def falling(t, u, du, p):
    du[0] = u[1]
    du[1] = -9.81


@pytest.mark.parametrize("alg", ALGS)
def test_harmonic_oscillator_and_interpolation(alg):
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 10.0), np.array([1.0]))
    sol = solve(prob, alg, saveat=0.01, rtol=1e-10, atol=1e-12, progress=False)
    assert sol.retcode == "Success" and len(sol.t) == 1001
    np.testing.assert_allclose(sol.u[:, 0], np.cos(sol.t), atol=1e-7)
    # between saved points: cubic Hermite, error ~ h^4/384 ≈ 3e-11
    ts = np.array([0.005, 3.14159, 7.777])
    np.testing.assert_allclose(sol(ts)[:, 0], np.cos(ts), atol=1e-8)
    assert sol(2.5)[1] == pytest.approx(-math.sin(2.5), abs=1e-8)
    assert sol.stats["nfev"] > 0


@pytest.mark.parametrize("alg", ALGS)
def test_bouncing_ball_event_is_located(alg):
    h, g = 1.0, 9.81
    t_hit = math.sqrt(2 * h / g)

    def bounce(integ):
        integ.u[1] = -integ.u[1]
        integ.info["speed"] = abs(integ.u[1])

    cb = ContinuousCallback(lambda t, u, p: u[0], bounce, direction=-1, name="floor")
    prob = ODEProblem(falling, [h, 0.0], (0.0, 2.5 * t_hit), callback=cb)
    sol = solve(prob, alg, saveat=[0.0, 2 * t_hit], rtol=1e-10, atol=1e-12, progress=False)
    assert [e.name for e in sol.events] == ["floor"]
    assert sol.events[0].t == pytest.approx(t_hit, rel=1e-8)
    assert sol.events[0].info["speed"] == pytest.approx(g * t_hit, rel=1e-7)
    # elastic bounce: back at the top, at rest, at 2 t_hit
    np.testing.assert_allclose(sol.u[-1], [h, 0.0], atol=1e-6)


def test_vector_callback_and_time_order():
    # two balls from different heights, each stopped (frozen) when it lands
    def f(t, u, du, p):
        du[:2] = u[2:] * p
        du[2:] = -9.81 * p

    def cond(out, t, u, p):
        out[:] = u[:2] + (1 - p)  # a frozen ball's condition stays positive

    def freeze(integ, k):
        integ.u[2 + k] = 0.0
        integ.p[k] = 0.0

    cb = VectorContinuousCallback(cond, freeze, 2, direction=-1, name="land")
    prob = ODEProblem(f, [2.0, 1.0, 0.0, 0.0], (0.0, 1.0), np.ones(2), callback=cb)
    sol = solve(prob, "cvode-adams", rtol=1e-10, atol=1e-12, progress=False)
    assert [e.index for e in sol.events] == [1, 0]
    times = [e.t for e in sol.events]
    assert times == sorted(times)
    np.testing.assert_allclose(times, [math.sqrt(2 / 9.81), math.sqrt(4 / 9.81)], rtol=1e-8)
    np.testing.assert_allclose(sol.u[-1], [0.0, 0.0, 0.0, 0.0], atol=1e-8)


@pytest.mark.parametrize("alg", ["cvode-adams", "scipy-dop853"])
def test_preset_time_callback_kicks_exactly_at_its_time(alg):
    def kick(integ):
        integ.u[1] += 1.0

    prob = ODEProblem(
        lambda t, u, du, p: du.__setitem__(slice(None), [u[1], 0.0]), [0.0, 0.0], (0.0, 3.0)
    )
    cbs = CallbackSet(
        PresetTimeCallback([1.0], kick, name="kick"), PresetTimeCallback(2.0, kick, name="kick")
    )
    sol = solve(prob, alg, saveat=0.5, callback=cbs, rtol=1e-10, atol=1e-12, progress=False)
    assert [e.t for e in sol.events] == [1.0, 2.0]
    # x = 0 until 1, then speed 1 until 2, then 2: x(3) = 1 + 2 = 3
    assert sol.u[-1, 0] == pytest.approx(3.0, abs=1e-8)
    assert sol(1.75)[0] == pytest.approx(0.75, abs=1e-8)


def test_remake_changes_only_what_is_asked():
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    faster = remake(prob, p=np.array([4.0]), tspan=(0.0, 2.0))
    assert faster.f is prob.f and np.array_equal(faster.u0, prob.u0)
    sol = solve(faster, saveat=[0.0, 2.0], rtol=1e-10, atol=1e-12, progress=False)
    assert sol.u[-1, 0] == pytest.approx(math.cos(4.0), abs=1e-7)
    assert prob.tspan == (0.0, 1.0)
    with pytest.raises(TypeError, match="unknown fields"):
        remake(prob, u1=[0.0])


def test_observers_see_samples_while_the_solver_runs():
    calls = {"n": 0}

    def f(t, u, du, p):
        calls["n"] += 1
        du[0] = u[1]
        du[1] = -u[0]

    class Watch:
        def __init__(self):
            self.seen = []

        def on_sample(self, t, u):
            self.seen.append((t, calls["n"], u[0]))

    w = Watch()
    prob = ODEProblem(f, [1.0, 0.0], (0.0, 5.0))
    sol = solve(prob, saveat=0.1, observers=[w], rtol=1e-10, progress=False)
    counts = [c for _, c, _ in w.seen]
    # the RHS count grows between consecutive samples: they were delivered during the solve
    assert all(b > a for a, b in zip(counts[1:], counts[2:], strict=False))
    assert counts[-1] <= calls["n"]
    np.testing.assert_allclose([x for *_, x in w.seen], sol.u[:, 0])


def test_save_samples_false_keeps_only_the_last():
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    seen = []
    sol = solve(
        prob,
        saveat=0.01,
        save_samples=False,
        progress=False,
        observers=[type("O", (), {"on_sample": lambda self, t, u: seen.append(t)})()],
    )
    assert len(seen) == 101 and sol.u.shape == (1, 2) and sol.t[0] == 1.0


def test_failing_observer_is_named_and_keeps_samples():
    class Broken:
        name = "broken-observer"

        def on_sample(self, t, u):
            if t > 0.5:
                raise RuntimeError("disk full")

    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    with pytest.raises(ObserverError, match="'broken-observer'.*disk full") as err:
        solve(prob, saveat=0.1, observers=[Broken()], progress=False)
    kept = err.value.solution
    assert kept is not None and len(kept.t) == 7  # 0.0 ... 0.6, the failing one included
    np.testing.assert_allclose(kept.u[:, 0], np.cos(kept.t), atol=1e-5)


def test_terminate_from_a_callback():
    cb = ContinuousCallback(lambda t, u, p: u[0] - 0.5, lambda i: i.terminate(), name="half")
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 10.0), np.array([1.0]), callback=cb)
    sol = solve(prob, saveat=0.1, rtol=1e-10, atol=1e-12, progress=False)
    assert sol.retcode == "Terminated" and sol.success
    assert sol.t[-1] == pytest.approx(math.acos(0.5), rel=1e-8)


def test_problem_checks_its_arguments():
    with pytest.raises(ValueError, match="t1 > t0"):
        ODEProblem(oscillator, [1.0], (1.0, 0.0))
    with pytest.raises(ValueError, match="non-finite"):
        ODEProblem(oscillator, [np.nan], (0.0, 1.0))
    with pytest.raises(ValueError, match="direction"):
        ContinuousCallback(lambda t, u, p: 0.0, lambda i: None, direction=2)
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    with pytest.raises(ValueError, match="saveat"):
        solve(prob, saveat=[2.0], progress=False)
    with pytest.raises(KeyError, match="known solvers"):
        solve(prob, "euler", progress=False)


def test_progress_bar_runs(capsys):
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    sol = granplug.solve(prob, saveat=0.1, progress=True)
    assert sol.success
    assert "simulated" in capsys.readouterr().err


@pytest.mark.parametrize("alg", ["cvode-adams", "scipy-dop853"])
def test_an_affect_that_changes_nothing_fires_once_per_crossing(alg):
    # the callback only records: after the restart at the zero, the same zero must not be
    # found again (it was, a rounding error later, forever)
    cb = ContinuousCallback(lambda t, u, p: u[0], lambda i: None, direction=-1, name="down")
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 4 * math.pi), np.array([1.0]), callback=cb)
    sol = solve(prob, alg, rtol=1e-10, atol=1e-12, progress=False)
    np.testing.assert_allclose([e.t for e in sol.events], [math.pi / 2, 5 * math.pi / 2], rtol=1e-8)


def test_a_failure_reports_where_the_integrator_stopped():
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 10.0), np.array([1.0]))
    sol = solve(
        prob, "cvode-adams", saveat=[0.0, 10.0], max_num_steps=5, max_step=1e-3, progress=False
    )
    assert sol.retcode == "MaxIters" and not sol.success  # the step cap (was "Failure")
    # five steps of at most 1 ms each, then the step cap: t_reached ≤ 5 ms
    assert 0.0 < sol.t_reached <= 5 * 1e-3 * (1 + 1e-12) and list(sol.t) == [0.0]
    assert sol.message


def _two_balls():
    """Two balls dropped from 2 m and 1 m, each frozen (p[k] = 0) when it lands."""

    def f(t, u, du, p):
        du[:2] = u[2:] * p
        du[2:] = -9.81 * p

    def cond(out, t, u, p):
        out[:] = u[:2] + (1 - p)

    def freeze(integ, k):
        integ.u[2 + k] = 0.0
        integ.p[k] = 0.0

    cb = VectorContinuousCallback(cond, freeze, 2, direction=-1, name="land")
    return ODEProblem(f, [2.0, 1.0, 0.0, 0.0], (0.0, 1.0), np.ones(2), callback=cb)


def test_solve_works_on_a_copy_of_p_and_keeps_the_segments():
    prob = _two_balls()
    sol = solve(prob, saveat=0.05, rtol=1e-10, atol=1e-12, progress=False)
    t1, t0 = math.sqrt(2 / 9.81), math.sqrt(4 / 9.81)  # ball 1 lands first
    # the problem's parameters are untouched; the solution has the changed copy
    np.testing.assert_array_equal(prob.p, [1.0, 1.0])
    assert sol.p is not prob.p
    np.testing.assert_array_equal(sol.p, [0.0, 0.0])
    # one segment per stretch between events, each with the parameters in force there
    assert [s[0] for s in sol.segments] == pytest.approx([0.0, t1, t0], rel=1e-8)
    assert [list(s[1]) for s in sol.segments] == [[1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]
    # solving again gives the same answer, bit for bit
    again = solve(prob, saveat=0.05, rtol=1e-10, atol=1e-12, progress=False)
    np.testing.assert_array_equal(again.u, sol.u)


def test_interpolation_uses_each_segments_parameters():
    sol = solve(_two_balls(), saveat=0.05, rtol=1e-10, atol=1e-12, progress=False)
    t1 = math.sqrt(2 / 9.81)
    # between samples after ball 1 landed: it lies still at 0 (with the initial p its Hermite
    # derivative would be -9.81 m/s² and the interpolant would dip below the floor)
    ts = np.array([0.52, 0.57, 0.59])  # samples at 0.5, 0.55, 0.6: no event in between
    assert ts.min() > t1 + 0.05
    got = sol(ts)
    np.testing.assert_allclose(got[:, 1], 0.0, atol=5e-12)  # measured 1.6e-13 m
    np.testing.assert_allclose(got[:, 3], 0.0, atol=1e-12)  # measured 0 (4.7e-2 with p0)
    # ball 0 still falls: x = 2 − g t²/2 (the cubic interpolant of a parabola is exact)
    np.testing.assert_allclose(got[:, 0], 2 - 9.81 * ts**2 / 2, atol=2e-9)  # measured 1.0e-10


def test_a_preset_time_at_t0_is_not_run():
    """PresetTimeCallback times lie in (t0, t1] (docs/api.md): one at t0 does nothing."""

    def kick(integ):
        integ.u[1] += 1.0

    prob = ODEProblem(
        lambda t, u, du, p: du.__setitem__(slice(None), [u[1], 0.0]), [0.0, 0.0], (0.0, 2.0)
    )
    cb = PresetTimeCallback([0.0, 1.0], kick, name="kick")
    sol = solve(prob, saveat=[0.0, 2.0], callback=cb, rtol=1e-10, atol=1e-12, progress=False)
    assert [e.t for e in sol.events] == [1.0]
    assert sol.u[-1, 0] == pytest.approx(1.0, abs=1e-9)  # one kick at 1: x(2) = 1


class Watcher:
    """An observer that notes what it was given: every on_start and on_finish call."""

    name = "watcher"

    def __init__(self):
        self.started = self.finished = 0
        self.solution = None

    def on_start(self, prob):
        self.started += 1

    def on_finish(self, solution):
        self.finished += 1
        self.solution = solution


def decaying(t, u, du, p):
    """du/dt = -u, a Python right-hand side that breaks once t passes p[0]."""
    if t > p[0]:
        raise ZeroDivisionError("the user's model broke")
    du[0] = -u[0]


@pytest.mark.parametrize("alg", ["cvode-adams", "scipy-rk45"])
def test_a_raising_rhs_still_finishes_the_observers_and_keeps_the_samples(alg):
    watch = Watcher()
    prob = ODEProblem(decaying, [1.0], (0.0, 2.0), np.array([1.0]))
    with pytest.raises(ZeroDivisionError, match="the user's model broke") as err:
        solve(prob, alg, saveat=0.1, rtol=1e-9, atol=1e-12, observers=[watch], progress=False)
    sol = err.value.solution
    assert (watch.started, watch.finished) == (1, 1) and watch.solution is sol
    assert sol.retcode == "Failure"
    assert sol.message == "ZeroDivisionError: the user's model broke"
    # the samples before the break, each on the exact solution e^-t
    assert 0.8 <= sol.t[-1] <= 1.0 and sol.t[0] == 0.0
    np.testing.assert_allclose(sol.u[:, 0], np.exp(-sol.t), rtol=1e-6)


@pytest.mark.parametrize(
    "callback",
    [
        PresetTimeCallback([0.55], lambda integ: 1 / 0),
        ContinuousCallback(lambda t, u, p: u[0] - 0.5, lambda integ: 1 / 0),
    ],
    ids=["preset", "continuous"],
)
def test_a_raising_callback_still_finishes_the_observers(callback):
    watch = Watcher()
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 2.0), np.array([1.0]))
    with pytest.raises(ZeroDivisionError) as err:
        solve(prob, saveat=0.1, callback=callback, observers=[watch], progress=False)
    sol = err.value.solution
    assert (watch.started, watch.finished) == (1, 1) and watch.solution is sol
    assert sol.retcode == "Failure" and sol.message.startswith("ZeroDivisionError")
    # cos t passes 0.5 at t = π/3 ≈ 1.047, the preset time is 0.55: nothing after
    assert sol.t[-1] <= 1.05
    np.testing.assert_allclose(sol.u[:, 0], np.cos(sol.t), atol=1e-5)


def test_an_observer_failing_in_on_start_leaves_a_failed_solution():
    class Broken(Watcher):
        name = "broken"

        def on_start(self, prob):
            raise OSError("no room")

    first, broken, last = Watcher(), Broken(), Watcher()
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    with pytest.raises(ObserverError, match="'broken'.*no room") as err:
        solve(prob, saveat=0.1, observers=[first, broken, last], progress=False)
    sol = err.value.solution
    assert sol.retcode == "Failure" and "no room" in sol.message
    # the observer started before it finishes; the one never started is not finished
    assert (first.finished, broken.finished, last.started, last.finished) == (1, 0, 0, 0)
    assert first.solution is sol


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"saveat": [0.0, float("nan"), 1.0]}, "saveat times must be finite numbers"),
        ({"saveat": float("inf")}, "saveat spacing must be a finite time > 0, got inf"),
        ({"rtol": float("nan")}, "rtol must be a finite number ≥ 0, got nan"),
        ({"atol": float("nan")}, "atol must hold finite numbers ≥ 0, got nan"),
        ({"atol": np.array([1e-9, -1.0])}, "atol must hold finite numbers ≥ 0, got -1.0"),
    ],
)
def test_impossible_sample_times_and_tolerances_are_value_errors_at_once(kwargs, message):
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    with pytest.raises(ValueError, match=message):
        solve(prob, progress=False, **kwargs)


def test_saveat_from_a_generator_and_an_array_give_the_same_times():
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 1.0), np.array([1.0]))
    times = np.linspace(0.0, 1.0, 11)
    a = solve(prob, saveat=times, progress=False)
    b = solve(prob, saveat=(float(t) for t in times), progress=False)
    np.testing.assert_array_equal(a.t, times)
    np.testing.assert_array_equal(b.t, times)
