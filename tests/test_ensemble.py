"""Ensembles (granplug.ode.ensemble): the Julia-style EnsembleProblem on serial, threads and Dask.

The Dask test starts a 2-worker LocalCluster on 127.0.0.1 and closes it however the test ends.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import hexagon_dict

import granplug
from granplug.app.scenario_problem import ScenarioProblem
from granplug.ode import ODEProblem
from granplug.ode.ensemble import (
    EnsembleDask,
    EnsembleProblem,
    EnsembleSerial,
    EnsembleThreads,
    TrajectoryFailure,
    solve_ensemble,
)

SMALL = hexagon_dict(5, t_end=2e-4, save_every=1e-6)
PAPER_1MS = hexagon_dict(11, t_end=1e-3, save_every=1e-6)
KEYS = ("front_speed", "max_kinetic_energy")


def v0_of(prob: ScenarioProblem, i: int, repeat: int) -> ScenarioProblem:
    """Trajectory i strikes at 0.1·(i + 1) m/s."""
    return prob.remake({"strikers.0.v0": 0.1 * (i + 1)})


def same_metrics(a: dict, b: dict) -> bool:
    return all(a[k] == b[k] for k in KEYS) and a["solver"]["nfev"] == b["solver"]["nfev"]


def test_serial_ensemble_of_scenarios():
    ens = EnsembleProblem(ScenarioProblem(SMALL), prob_func=v0_of)
    sol = solve_ensemble(ens, trajectories=3)
    assert len(sol) == 3 and sol.success
    assert [m["scenario"]["strikers"][0]["v0"] for m in sol.u] == pytest.approx([0.1, 0.2, 0.3])
    ke = [m["max_kinetic_energy"] for m in sol.u]
    assert ke == sorted(ke)  # a faster striker brings more energy
    assert sol.stats["trajectories"] == 3 and sol.stats["ensemble_alg"] == "serial"
    assert [x["i"] for x in sol.info] == [0, 1, 2]
    threads = solve_ensemble(ens, ensemble_alg=EnsembleThreads(2), trajectories=3)
    assert all(same_metrics(a, b) for a, b in zip(sol.u, threads.u, strict=True))


def test_output_func_rerun_and_reduction():
    seen = []

    def output(result, i):
        seen.append(i)
        # trajectory 1 asks for one more solve
        return result.metrics["max_kinetic_energy"], i == 1 and seen.count(1) == 1

    def total(u, batch, ix):
        u = u + sum(batch)
        return u, ix.stop >= 2  # converged after the first batch of two

    ens = EnsembleProblem(
        ScenarioProblem(SMALL), prob_func=v0_of, output_func=output, reduction=total, u_init=0.0
    )
    sol = solve_ensemble(ens, trajectories=4, batch_size=2)
    assert sol.converged and sol.stats["trajectories"] == 2
    assert sol.stats["reruns"] == 1 and seen == [0, 1, 1]
    assert sol.u > 0


def test_ode_problem_ensemble_and_failures():
    def f(t, u, du, p):
        du[0] = u[1]
        du[1] = -p * u[0]

    base = ODEProblem(f, [1.0, 0.0], (0.0, 1.0), p=1.0)

    def omega2(prob, i, repeat):
        return granplug.remake(prob, p=float(i + 1))

    def last(sol, i):
        return sol.u[-1, 0], False

    ens = EnsembleProblem(base, prob_func=omega2, output_func=last)
    sol = solve_ensemble(ens, "cvode-adams", trajectories=3, saveat=0.5, rtol=1e-9, atol=1e-12)
    expect = [np.cos(np.sqrt(k)) for k in (1, 2, 3)]
    assert sol.u == pytest.approx(expect, rel=1e-5)

    def broken(prob, i, repeat):
        if i == 1:
            raise ValueError("no such trajectory")
        return prob

    bad = EnsembleProblem(base, prob_func=broken, output_func=last)
    with pytest.raises(ValueError, match="no such trajectory"):
        solve_ensemble(bad, trajectories=3)
    caught = solve_ensemble(bad, trajectories=3, catch=True)
    assert isinstance(caught.u[1], TrajectoryFailure) and not caught.success
    assert caught.failures[0].message == "no such trajectory"


def test_scenario_problem_refuses_solve_options():
    ens = EnsembleProblem(ScenarioProblem(SMALL))
    with pytest.raises(TypeError, match="override"):
        solve_ensemble(ens, trajectories=1, saveat=1e-6)


def test_granplug_solve_runs_a_scenario_problem_with_the_named_solver():
    result = granplug.solve(ScenarioProblem(SMALL), "scipy-dop853", progress=False)
    assert result.out is None  # nothing written
    assert result.solution.t[-1] == pytest.approx(SMALL["run"]["t_end"])
    assert result.metrics["solver"]["name"] == "scipy-dop853"
    with pytest.raises(TypeError, match="override"):
        granplug.solve(ScenarioProblem(SMALL), saveat=1e-6)


def test_granplug_solve_dispatches_ensembles():
    ens = EnsembleProblem(ScenarioProblem(SMALL), prob_func=v0_of)
    sol = granplug.solve(ens, ensemble_alg=EnsembleSerial(), trajectories=2)
    direct = solve_ensemble(ens, ensemble_alg=EnsembleSerial(), trajectories=2)
    assert [m["scenario"]["strikers"][0]["v0"] for m in sol.u] == [0.1, 0.2]
    assert all(same_metrics(a, b) for a, b in zip(sol.u, direct.u, strict=True))


def _profiling() -> bool:
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


def test_dask_equals_serial_bit_for_bit():
    """8 runs of the paper's hexagon (1 ms) on a 2-worker LocalCluster equal the same runs done
    serially here, bit for bit; each worker built its own system."""
    ens = EnsembleProblem(ScenarioProblem(PAPER_1MS), prob_func=v0_of)
    serial = solve_ensemble(ens, trajectories=8)
    alg = EnsembleDask(n_workers=2)
    try:
        with alg:
            dask = solve_ensemble(ens, ensemble_alg=alg, trajectories=8)
            workers = alg.client.run(_profiling)
            assert len(workers) == 2
            assert not any(workers.values()), "the workers we start do not profile themselves"
    finally:
        alg.close()
    assert alg._cluster is None and alg._client is None
    assert dask.stats["ensemble_alg"] == "dask" and len(dask) == 8
    for a, b in zip(serial.u, dask.u, strict=True):
        assert a["front_speed"] is not None
        assert same_metrics(a, b), (a["front_speed"], b["front_speed"])
    assert {x["pid"] for x in dask.info} != {x["pid"] for x in serial.info}


def test_a_dask_ensemble_with_no_worker_left_says_so():
    """A scheduler without workers (all died, or none started) stops the solve with a
    NoWorkersError after no_workers_timeout, instead of waiting for ever."""
    from distributed import Client, LocalCluster

    from granplug.errors import NoWorkersError
    from granplug.ode import EnsembleDask, EnsembleProblem, ODEProblem, solve

    def decay(t, u, du, p):
        du[0] = -u[0]

    cluster = LocalCluster(n_workers=0, processes=False, dashboard_address=None)
    client = Client(cluster, set_as_default=False)
    try:
        alg = EnsembleDask(client=client, no_workers_timeout=0.5)
        prob = EnsembleProblem(ODEProblem(decay, [1.0], (0.0, 1.0)))
        with pytest.raises(NoWorkersError, match=r"no Dask worker .* for 0\.5 s: 0 of 3 "):
            solve(prob, "scipy-rk45", ensemble_alg=alg, trajectories=3, progress=False)
    finally:
        client.close()
        cluster.close()
