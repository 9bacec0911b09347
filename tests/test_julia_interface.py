"""DifferentialEquations.jl's common interface on granplug's ODE layer: each Julia name solve
accepts, the callbacks, the return codes, the solution's indexing and the integrator, each
checked against facts known independently of the code (closed-form solutions of decay,
relaxation, the harmonic oscillator and a bouncing ball)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granplug.errors import ScenarioError
from granplug.ode import (
    ContinuousCallback,
    DiscreteCallback,
    ODEProblem,
    ReturnCode,
    SavedValues,
    SavingCallback,
    TerminateSteadyState,
    UnknownKeywordError,
    VectorContinuousCallback,
    add_tstop,
    init,
    remake,
    set_u,
    solve,
    step_,
    terminate,
)

G = 9.81  # m/s²
STEPPING = ["cvode-adams", "scipy-dop853"]  # the solvers that step one step at a time


def decay(t, u, du, p):
    """u' = -u: u = u0·e^(-t)."""
    du[0] = -u[0]


def relax(t, u, du, p):
    """u' = -(u - 1) from 0: u = 1 - e^(-t), steady state 1."""
    du[0] = -(u[0] - 1.0)


def oscillator(t, u, du, p):
    """x'' = -x from (1, 0): x = cos t, v = -sin t."""
    du[0] = u[1]
    du[1] = -u[0]


def ramp(t, u, du, p):
    """u' = 0 before t = 0.5, 1 from it: u(t) = max(0, t - 0.5)."""
    du[0] = 1.0 if t >= 0.5 else 0.0


def fall(t, u, du, p):
    """A ball under gravity: u = [height (m), velocity (m/s)]."""
    du[0] = u[1]
    du[1] = -G


DECAY = ODEProblem(decay, [1.0], (0.0, 2.0))
OSC = ODEProblem(oscillator, [1.0, 0.0], (0.0, 4 * math.pi))


# --- keywords -----------------------------------------------------------------------------
def test_abstol_and_reltol_are_the_tolerances():
    sol = solve(DECAY, saveat=0.25, abstol=1e-12, reltol=1e-10, progress=False)
    np.testing.assert_allclose(sol.u[:, 0], np.exp(-sol.t), rtol=0, atol=1e-8)
    loose = solve(DECAY, saveat=0.25, abstol=1e-3, reltol=1e-3, progress=False)
    assert np.max(np.abs(loose.u[:, 0] - np.exp(-loose.t))) > 1e-7  # they do loosen it
    same = solve(DECAY, saveat=0.25, atol=1e-12, rtol=1e-10, progress=False)
    np.testing.assert_array_equal(sol.u, same.u)  # the same names of the same tolerances
    with pytest.raises(TypeError, match="both atol and abstol"):
        solve(DECAY, atol=1e-9, abstol=1e-9, progress=False)
    with pytest.raises(TypeError, match="both rtol and reltol"):
        solve(DECAY, rtol=1e-9, reltol=1e-9, progress=False)


def test_an_unknown_keyword_names_the_nearest_accepted_ones():
    with pytest.raises(UnknownKeywordError, match="did you mean abstol or atol") as err:
        solve(DECAY, abstoll=1e-9, progress=False)
    assert isinstance(err.value, TypeError) and isinstance(err.value, ScenarioError)
    with pytest.raises(UnknownKeywordError, match="did you mean save_idxs"):
        solve(DECAY, save_idx=[0], progress=False)
    with pytest.raises(UnknownKeywordError, match="max_num_steps"):
        solve(DECAY, maxiter=10, progress=False)


def test_maxiters_is_the_step_limit_and_gives_maxiters():
    prob = ODEProblem(oscillator, [1.0, 0.0], (0.0, 10.0))
    sol = solve(prob, saveat=[0.0, 10.0], maxiters=5, dtmax=1e-3, progress=False)
    assert sol.retcode is ReturnCode.MaxIters and sol.retcode == "MaxIters"
    assert not sol.success
    # five steps of at most 1 ms: the integrator gave up by t = 5 ms
    assert 0.0 < sol.t_reached <= 5e-3 * (1 + 1e-12)
    with pytest.raises(UnknownKeywordError, match="no option for Julia's maxiters"):
        solve(prob, "scipy-rk45", maxiters=5, progress=False)


@pytest.mark.parametrize("alg", STEPPING)
def test_dtmax_bounds_every_step(alg):
    sol = solve(DECAY, alg, save_everystep=True, dtmax=0.01, progress=False)
    assert len(sol.t) >= 200  # 2 s in steps of at most 10 ms
    assert np.all(np.diff(sol.t) <= 0.01 * (1 + 1e-12))


@pytest.mark.parametrize("alg", STEPPING)
def test_dt_is_the_first_step(alg):
    sol = solve(DECAY, alg, save_everystep=True, dt=1e-5, rtol=1e-6, progress=False)
    assert sol.t[1] == pytest.approx(1e-5, rel=1e-12)
    other = solve(DECAY, alg, save_everystep=True, dt=3e-5, rtol=1e-6, progress=False)
    assert other.t[1] == pytest.approx(3e-5, rel=1e-12)


@pytest.mark.parametrize("alg", STEPPING)
def test_tstops_are_stepped_onto_exactly(alg):
    prob = ODEProblem(ramp, [0.0], (0.0, 1.0))
    sol = solve(prob, alg, tstops=[0.5], save_everystep=True, rtol=1e-10, atol=1e-12)
    assert 0.5 in sol.t.tolist()
    np.testing.assert_allclose(sol.u[:, 0], np.maximum(0.0, sol.t - 0.5), atol=1e-9)
    # not saved there unless asked: only t0 and t1, and t1 exact although f jumps
    bare = solve(prob, alg, tstops=[0.5], rtol=1e-10, atol=1e-12, progress=False)
    assert bare.t.tolist() == [0.0, 1.0]
    assert bare.u[-1, 0] == pytest.approx(0.5, abs=1e-9)


def test_save_idxs_keeps_only_those_components():
    sol = solve(OSC, saveat=0.1, save_idxs=[1], rtol=1e-10, atol=1e-12, progress=False)
    assert sol.u.shape == (len(sol.t), 1)
    np.testing.assert_allclose(sol.u[:, 0], -np.sin(sol.t), atol=1e-8)
    with pytest.raises(ValueError, match="dense"):
        sol(0.33)
    dense = solve(OSC, save_idxs=[1], dense=True, rtol=1e-10, atol=1e-12, progress=False)
    assert dense.u.shape == (2, 1)
    assert dense(0.33)[0] == pytest.approx(-math.sin(0.33), abs=1e-7)
    with pytest.raises(ValueError, match="save_idxs must index"):
        solve(OSC, save_idxs=[5], progress=False)


@pytest.mark.parametrize("alg", STEPPING)
def test_save_everystep_saves_every_step(alg):
    sol = solve(DECAY, alg, save_everystep=True, rtol=1e-9, atol=1e-12, progress=False)
    assert len(sol.t) == sol.stats["steps"] + 1  # t0 and after each step
    assert sol.t[0] == 0.0 and sol.t[-1] == 2.0 and np.all(np.diff(sol.t) > 0)
    np.testing.assert_allclose(sol.u[:, 0], np.exp(-sol.t), atol=1e-7)
    # granplug's default (Julia's is every step): t0 and t1 only
    assert solve(DECAY, alg, progress=False).t.tolist() == [0.0, 2.0]
    # with saveat, both
    both = solve(DECAY, alg, saveat=[0.5, 1.5], save_everystep=True, progress=False)
    assert {0.5, 1.5} <= set(both.t.tolist()) and len(both.t) > 4


def test_the_problem_and_remake_take_julias_keywords():
    prob = ODEProblem(ramp, [0.0], (0.0, 1.0), kwargs={"tstops": [0.5], "abstol": 1e-12})
    sol = solve(prob, save_everystep=True, reltol=1e-10, progress=False)
    assert 0.5 in sol.t.tolist()
    redone = remake(DECAY, abstol=1e-12, reltol=1e-10, saveat=0.5)
    assert redone.kwargs == {"atol": 1e-12, "rtol": 1e-10, "saveat": 0.5}
    sol = solve(redone, progress=False)
    assert sol.t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]
    np.testing.assert_allclose(sol.u[:, 0], np.exp(-sol.t), atol=1e-8)
    with pytest.raises(TypeError, match="unknown fields"):
        remake(DECAY, no_such=1)


# --- callbacks ----------------------------------------------------------------------------
@pytest.mark.parametrize("alg", STEPPING)
def test_affect_neg_runs_on_downcrossings_and_affect_on_upcrossings(alg):
    seen = []
    cb = ContinuousCallback(
        lambda t, u, p: u[0],
        lambda i: seen.append(("up", i.t)),
        affect_neg=lambda i: seen.append(("down", i.t)),
    )
    sol = solve(OSC, alg, callback=cb, rtol=1e-10, atol=1e-12, progress=False)
    # x = cos t falls through 0 at π/2 and 5π/2, rises at 3π/2 and 7π/2
    assert [s for s, _ in seen] == ["down", "up", "down", "up"]
    expected = np.array([1, 3, 5, 7]) * math.pi / 2
    np.testing.assert_allclose([t for _, t in seen], expected, rtol=1e-7)
    assert [e.index for e in sol.events] == [1, 0, 1, 0]
    # None: that crossing does nothing
    ups = []
    only_up = ContinuousCallback(lambda t, u, p: u[0], lambda i: ups.append(i.t), affect_neg=None)
    solve(OSC, alg, callback=only_up, rtol=1e-10, atol=1e-12, progress=False)
    np.testing.assert_allclose(ups, [3 * math.pi / 2, 7 * math.pi / 2], rtol=1e-7)
    with pytest.raises(ValueError, match="either direction or affect_neg"):
        ContinuousCallback(lambda t, u, p: u[0], None, direction=1, affect_neg=None)


def test_a_bouncing_ball_hits_the_floor_at_the_known_times():
    e = 0.8  # restitution

    def bounce(integrator):
        integrator.u[1] = -e * integrator.u[1]

    cb = ContinuousCallback(lambda t, u, p: u[0], None, affect_neg=bounce, name="bounce")
    prob = ODEProblem(fall, [1.0, 0.0], (0.0, 2.5))
    sol = solve(prob, callback=cb, rtol=1e-11, atol=1e-12, progress=False)
    # the first impact after √(2h/g); each flight after it lasts 2·(speed)/g, the speed
    # multiplied by e at each bounce
    t1 = math.sqrt(2 * 1.0 / G)
    v1 = G * t1
    impacts = [t1 + sum(2 * e**k * v1 / G for k in range(1, m + 1)) for m in range(4)]
    assert impacts[-1] < 2.5 < impacts[-1] + 2 * e**4 * v1 / G  # four in the span
    times = [ev.t for ev in sol.events]
    assert len(times) == 4
    np.testing.assert_allclose(times, impacts, rtol=1e-8)


@pytest.mark.parametrize("alg", STEPPING)
def test_a_discrete_callback_is_checked_after_every_step(alg):
    count = [0]

    def tick(integrator):
        count[0] += 1

    cb = DiscreteCallback(lambda t, u, p: True, tick)
    sol = solve(DECAY, alg, callback=cb, rtol=1e-8, progress=False)
    assert count[0] == sol.stats["steps"] >= 3
    assert sol.u[-1, 0] == pytest.approx(math.exp(-2.0), rel=1e-6)  # nothing changed


def test_a_discrete_callback_that_changes_the_state():
    def kick(integrator):
        integrator.u[0] += 1.0

    cb = DiscreteCallback(lambda t, u, p: t >= 1.0 and u[0] < 0.5, kick, name="kick")
    sol = solve(DECAY, callback=cb, rtol=1e-10, atol=1e-12, progress=False)
    (event,) = sol.events
    tk = event.t
    assert tk >= 1.0 and event.u_after[0] == pytest.approx(math.exp(-tk) + 1.0, rel=1e-8)
    # from (tk, e^-tk + 1) on, u decays again
    assert sol.u[-1, 0] == pytest.approx((math.exp(-tk) + 1.0) * math.exp(-(2.0 - tk)), rel=1e-7)


def test_a_saving_callback_saves_a_function_of_the_state():
    saved = SavedValues()
    cb = SavingCallback(lambda t, u, p: u[0] ** 2, saved, saveat=[0.5, 1.0, 1.5])
    solve(DECAY, callback=cb, rtol=1e-10, atol=1e-12, progress=False)
    assert saved.t == [0.0, 0.5, 1.0, 1.5]  # t0 (save_start) and the times asked for, exactly
    np.testing.assert_allclose(saved.saveval, np.exp(-2 * np.array(saved.t)), atol=1e-9)
    every = SavedValues()
    saving = SavingCallback(lambda t, u, p: float(u[0]), every)
    sol = solve(DECAY, callback=saving, rtol=1e-10, atol=1e-12, progress=False)
    assert len(every) == sol.stats["steps"] + 1  # without saveat: t0 and every step
    np.testing.assert_allclose(every.saveval, np.exp(-np.array(every.t)), atol=1e-8)


def test_terminate_steady_state_stops_near_the_steady_state():
    prob = ODEProblem(relax, [0.0], (0.0, 100.0))
    cb = TerminateSteadyState(abstol=1e-6, reltol=0.0)
    sol = solve(prob, callback=cb, rtol=1e-10, atol=1e-12, progress=False)
    assert sol.retcode is ReturnCode.Terminated and sol.success
    # |du| = e^-t ≤ 1e-6 from t = ln 1e6 on: the first step past it ends the run
    assert math.log(1e6) <= sol.t[-1] < math.log(1e6) + 2.0
    assert 1.0 - sol.u[-1, 0] <= 1e-6 * (1 + 1e-6)
    later = solve(prob, callback=TerminateSteadyState(1e-6, 0.0, min_t=30.0), progress=False)
    assert 30.0 <= later.t[-1] < 40.0


# --- return codes and the solution ---------------------------------------------------------
def test_return_codes_are_strings():
    sol = solve(DECAY, progress=False)
    assert sol.retcode is ReturnCode.Success and sol.retcode == "Success"
    assert str(sol.retcode) == "Success" and f"{sol.retcode}" == "Success"
    assert json.dumps({"retcode": sol.retcode}) == '{"retcode": "Success"}'
    assert repr(sol).startswith("Solution('Success',")
    sol.retcode = "Interrupted"  # as the application sets it
    assert sol.retcode is ReturnCode.Interrupted
    assert ReturnCode.Terminated.successful and not ReturnCode.MaxIters.successful


def test_a_solution_indexes_as_julias():
    sol = solve(OSC, saveat=0.1, rtol=1e-10, atol=1e-12, progress=False)
    np.testing.assert_array_equal(sol[3], sol.u[3])
    assert sol[3, 0] == pytest.approx(math.cos(0.3), abs=1e-8)
    assert sol[-1, 1] == pytest.approx(-math.sin(4 * math.pi), abs=1e-8)
    # the cubic between samples 0.1 apart: error about 0.1⁴/384
    assert sol(1.25, idxs=0) == pytest.approx(math.cos(1.25), abs=1e-6)
    np.testing.assert_allclose(sol([1.25, 2.25], idxs=[1])[:, 0], -np.sin([1.25, 2.25]), atol=1e-6)


# --- the integrator -------------------------------------------------------------------------
@pytest.mark.parametrize("alg", STEPPING)
def test_the_integrator_steps_along_the_solution(alg):
    integ = init(DECAY, alg, rtol=1e-10, atol=1e-12)
    ts = []
    for it in integ:
        ts.append(it.t)
        assert it.u[0] == pytest.approx(math.exp(-it.t), abs=1e-8)
    assert integ.done and ts[-1] == 2.0 and np.all(np.diff(ts) > 0)
    assert integ.retcode is ReturnCode.Success
    assert len(ts) == integ.sol.stats["steps"]  # one internal step each
    assert integ.sol.t.tolist() == [0.0, 2.0]


def test_set_u_add_tstop_and_terminate():
    integ = init(DECAY, rtol=1e-10, atol=1e-12, saveat=0.25)
    assert integ.retcode is ReturnCode.Default
    step_(integ)
    add_tstop(integ, 1.25)
    while integ.t < 0.5:
        step_(integ)
    ts = integ.t
    set_u(integ, [1.0])
    hit = False
    while integ.t < 1.5:
        step_(integ)
        hit = hit or integ.t == 1.25
        assert integ.u[0] == pytest.approx(math.exp(-(integ.t - ts)), rel=1e-8)
    assert hit  # stepped exactly onto the added tstop
    sofar = integ.sol
    assert sofar.t.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5][: len(sofar.t)]
    t_end = integ.t
    terminate(integ)
    assert integ.done and integ.retcode is ReturnCode.Terminated
    assert integ.sol.t[-1] == t_end
    assert integ.sol.u[-1, 0] == pytest.approx(math.exp(-(t_end - ts)), rel=1e-8)
    with pytest.raises(ValueError, match="tstop must lie"):
        init(DECAY).add_tstop(5.0)
    with pytest.raises(TypeError, match="init takes no progress"):
        init(DECAY, progress=False)


def test_the_integrator_solves_to_the_end():
    integ = init(OSC, rtol=1e-10, atol=1e-12, saveat=math.pi)
    sol = integ.solve()
    assert sol.retcode == "Success"
    np.testing.assert_allclose(sol.u[:, 0], np.cos(sol.t), atol=1e-8)


def test_scikit_sundae_steps_one_step_at_a_time_too():
    sol = solve(
        DECAY,
        "sksundae-adams",
        save_everystep=True,
        saveat=[0.5, 1.5],
        tstops=[1.0],
        dtmax=0.1,
        rtol=1e-9,
        atol=1e-12,
        progress=False,
    )
    assert len(sol.t) > 20 and np.all(np.diff(sol.t) <= 0.1 * (1 + 1e-12))
    assert {0.5, 1.0, 1.5} <= set(sol.t.tolist())  # stopped exactly there (no interpolant)
    np.testing.assert_allclose(sol.u[:, 0], np.exp(-sol.t), atol=1e-8)


def test_a_step_that_shrinks_to_nothing_is_dt_less_than_min():
    # u' = u² from 1 blows up at t = 1 (u = 1/(1 - t)): scipy's step falls below the spacing
    # of the numbers there
    def blow(t, u, du, p):
        du[0] = u[0] * u[0]

    sol = solve(ODEProblem(blow, [1.0], (0.0, 2.0)), "scipy-rk45", progress=False)
    assert sol.retcode is ReturnCode.DtLessThanMin and not sol.success
    assert sol.t_reached == pytest.approx(1.0, abs=1e-4)
    # CVODE says it took too many steps getting there
    cv = solve(ODEProblem(blow, [1.0], (0.0, 2.0)), maxiters=2000, progress=False)
    assert cv.retcode is ReturnCode.MaxIters and cv.t_reached == pytest.approx(1.0, abs=1e-4)


@pytest.mark.parametrize("alg", STEPPING)
def test_a_saving_callback_sees_the_oscillators_energy_kept(alg):
    energy = SavedValues()
    cb = SavingCallback(lambda t, u, p: 0.5 * (u[0] ** 2 + u[1] ** 2), energy)
    sol = solve(OSC, alg, callback=cb, rtol=1e-11, atol=1e-13, progress=False)
    assert len(energy) == sol.stats["steps"] + 1 > 20
    np.testing.assert_allclose(energy.saveval, 0.5, atol=1e-8)  # x² + v² = 1 all along


def test_a_vector_callbacks_affect_neg_runs_on_each_components_downcrossings():
    def two(t, u, du, p):
        """Two oscillators, x1 = cos t and x2 = cos 2t."""
        du[:2] = u[2:]
        du[2:] = -np.array([1.0, 4.0]) * u[:2]

    seen = []
    cb = VectorContinuousCallback(
        lambda out, t, u, p: out.__setitem__(slice(None), u[:2]),
        lambda i, k: seen.append(("up", k, i.t)),
        2,
        affect_neg=lambda i, k: seen.append(("down", k, i.t)),
    )
    prob = ODEProblem(two, [1.0, 1.0, 0.0, 0.0], (0.0, 4.0))
    sol = solve(prob, callback=cb, rtol=1e-10, atol=1e-12, progress=False)
    # cos 2t falls through 0 at π/4, rises at 3π/4, falls at 5π/4; cos t falls at π/2
    expected = [
        ("down", 1, math.pi / 4),
        ("down", 0, math.pi / 2),
        ("up", 1, 3 * math.pi / 4),
        ("down", 1, 5 * math.pi / 4),
    ]
    assert [(s, k) for s, k, _ in seen] == [(s, k) for s, k, _ in expected]
    np.testing.assert_allclose([t for *_, t in seen], [t for *_, t in expected], rtol=1e-7)
    assert [e.index for e in sol.events] == [1, 0, 1, 1]
    assert [e.info["crossing"] for e in sol.events] == ["down", "down", "up", "down"]


def test_callbacks_pickle_and_copy_with_their_affect_neg_unset():
    import copy
    import pickle

    plain = ContinuousCallback(math.cos, print)
    for again in (pickle.loads(pickle.dumps(plain)), copy.deepcopy(plain)):
        assert not again.split and again.slots() == [0]
    split = ContinuousCallback(math.cos, None, affect_neg=print)
    assert pickle.loads(pickle.dumps(split)).slots() == [-1]


@pytest.mark.parametrize("alg", STEPPING)
def test_events_are_found_when_stepping_one_step_at_a_time(alg):
    # the bouncing ball again, saving every step: the impacts stay where they are
    e = 0.8

    def bounce(integrator):
        integrator.u[1] = -e * integrator.u[1]

    cb = ContinuousCallback(lambda t, u, p: u[0], None, affect_neg=bounce)
    prob = ODEProblem(fall, [1.0, 0.0], (0.0, 2.5))
    sol = solve(prob, alg, callback=cb, save_everystep=True, rtol=1e-11, atol=1e-12)
    t1 = math.sqrt(2 * 1.0 / G)
    impacts = [t1 * (1 + sum(2 * e**k for k in range(1, m + 1))) for m in range(4)]
    np.testing.assert_allclose([ev.t for ev in sol.events], impacts, rtol=1e-8)
    assert np.all(sol.u[:, 0] >= -1e-9)  # never below the floor at a saved step
    # between impacts the height is the free fall's, from the last bounce
    k = int(np.searchsorted(sol.t, 0.5 * (impacts[1] + impacts[2])))
    tb, vb = impacts[1], e * e * G * t1  # the second bounce and the speed it leaves with
    dt = sol.t[k] - tb
    assert sol.u[k, 0] == pytest.approx(vb * dt - 0.5 * G * dt * dt, abs=1e-8)


def test_the_integrators_observers_see_its_samples():
    class Recorder:
        def __init__(self):
            self.t, self.u, self.finished = [], [], 0

        def on_sample(self, t, u):
            self.t.append(t)
            self.u.append(u[0])

        def on_finish(self, solution):
            self.finished += 1

    rec = Recorder()
    integ = init(DECAY, saveat=0.5, rtol=1e-10, atol=1e-12, observers=[rec])
    sol = integ.solve()
    assert rec.t == [0.0, 0.5, 1.0, 1.5, 2.0] == sol.t.tolist() and rec.finished == 1
    np.testing.assert_allclose(rec.u, np.exp(-np.array(rec.t)), atol=1e-9)
