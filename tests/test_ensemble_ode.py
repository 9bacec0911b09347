"""Ensembles of a crystal's ODEProblem on Dask: what travels to the workers and what is built
there.

A crystal's problem pickles as its own arrays plus the names of its compiled kernels; a worker
loads the kernels once per process (from numba's disk cache) however many trajectories it
runs, and EnsembleDask sends the ensemble to each worker once per solve. The Dask test starts
a 2-worker LocalCluster on 127.0.0.1 and closes it however it ends.
"""

from __future__ import annotations

import os
import pickle
from collections import Counter

import cloudpickle
import numpy as np
import pytest
from conftest import hexagon_dict

import granplug
from granplug.ode.ensemble import EnsembleDask, EnsembleProblem, EnsembleSerial, solve_ensemble
from granplug.physics.jacobian import with_sparse_jacobian
from granplug.physics.kernels import kernel_stats

INTERIOR = {
    "basin": {"shape": "hexagon", "size": 5},
    "strikers": [{"kind": "interior", "site": [0.0, 0.0], "v0": 0.4}],
    "run": {"t_end": 5e-4},
}


def _system(raw: dict):
    return granplug.scenario_from_dict(raw).build_system()


class WallSpeeds:
    """Trajectory i: the six walls burst out at 0.3 + 0.1·i m/s (the problem made where the
    trajectory runs, from the system the ensemble carries)."""

    def __init__(self, system):
        self.system = system

    def __call__(self, prob, i, repeat):
        return self.system.with_strikers(0.3 + 0.1 * i).ode_problem(prob.tspan)


def keep(sol, i):
    """Final state (a copy), RHS count and freeze events of a trajectory."""
    events = [(e.t, e.name) for e in sol.events]
    return (sol.u[-1].copy(), int(sol.stats["nfev"]), events), False


def _own_bytes(prob) -> int:
    arrays = [*prob.p, prob.u0, prob.kwargs["atol"]]
    return sum(a.nbytes for a in arrays)


def test_a_crystal_problem_pickles_as_its_own_arrays():
    """The paper's hexagon's problem pickles to little more than its own arrays (kernel arrays
    ``p``, ``u0`` and the per-component ``atol``, about 75 kB): no compiled code (numba's
    functions pickle with their bytecode, are compiled again in memory wherever they are
    unpickled, about 3 s a process, and were 55 kB) and no copy of the System (the default
    tolerances held one, 143 kB): 219 kB before. The compiled kernels pickle as their laws'
    names and come back as the very kernels this process has."""
    system = _system(hexagon_dict(11, t_end=1e-3))
    prob = system.ode_problem((0.0, 1e-3))
    data = cloudpickle.dumps(prob)
    assert len(data) < _own_bytes(prob) + 8_000, (len(data), _own_bytes(prob))
    assert len(pickle.dumps(system.kernels)) < 1_000
    back = pickle.loads(data)
    assert back.f.f is system.kernels.rhs and back.f.jvp is system.kernels.jvp
    assert back.f.native is system.kernels.cvode
    tol = back.tolerances(granplug.remake(back, tspan=(0.0, 5e-4)))
    assert np.array_equal(tol["atol"], system.ode_problem((0.0, 5e-4)).kwargs["atol"])
    # functions replaced (a sparse Jacobian added) still pickle, with the Jacobian
    sparse = with_sparse_jacobian(prob, system)
    again = pickle.loads(cloudpickle.dumps(sparse))
    assert again.f.jac is not None and again.f.f is system.kernels.rhs


def test_warm_up_leaves_an_ode_problem_as_it_was():
    system = _system(INTERIOR)
    prob = system.ode_problem((0.0, 5e-4))
    before = [a.copy() for a in prob.p]
    EnsembleSerial().warm_up(prob, "cvode-adams")  # evaluates it and solves it briefly
    assert all(np.array_equal(a, b) for a, b in zip(before, prob.p, strict=True))
    assert not prob.p.calls.any(), "the warm-up runs on a copy of the parameters"


def test_an_ode_ensemble_on_dask_equals_serial_and_builds_kernels_once_per_worker():
    """Eight trajectories of a crystal whose moving walls freeze (compiled root functions) on
    a 2-worker LocalCluster equal the serial ones bit for bit, events included. Each worker
    built the kernels once and unpickled the ensemble once (at most twice), not once per
    trajectory."""
    system = _system(INTERIOR)
    prob = system.ode_problem((0.0, 5e-4))
    ens = EnsembleProblem(prob, prob_func=WallSpeeds(system), output_func=keep)
    serial = solve_ensemble(ens, "cvode-adams", trajectories=8, saveat=1e-6)
    assert all(r[2] for r in serial.u), "the walls freeze in every trajectory"
    alg = EnsembleDask(n_workers=2)
    try:
        with alg:
            before = alg.client.run(kernel_stats)
            dask = solve_ensemble(ens, "cvode-adams", ensemble_alg=alg, trajectories=8, saveat=1e-6)
            after = alg.client.run(kernel_stats)
    finally:
        alg.close()
    for a, b in zip(serial.u, dask.u, strict=True):
        assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[2] == b[2]
    ran = Counter(x["pid"] for x in dask.info)
    assert sum(ran.values()) == 8 and set(ran) != {x["pid"] for x in serial.info}
    # the ensemble reaches a worker once as a rule (running its task, or fetching its result);
    # a second copy can come (work stealing, data read back from Dask's spill). Once per
    # trajectory would be 8 in all.
    unpickled = [s["unpickled"] - before[w]["unpickled"] for w, s in after.items()]
    assert all(s["built"] - before[w]["built"] <= 1 for w, s in after.items()), (before, after)
    assert max(unpickled) <= 2 and sum(unpickled) <= 3, (before, after, ran)


class DieOnce:
    """``prob_func`` that kills its worker process the first time it makes trajectory 1 (the
    marker file says it already did), else ``inner``'s problem."""

    def __init__(self, inner, marker: str):
        self.inner, self.marker = inner, marker

    def __call__(self, prob, i, repeat):
        if i == 1 and not os.path.exists(self.marker):
            open(self.marker, "w").close()  # noqa: SIM115 - an empty file, closed at once
            os._exit(1)
        return self.inner(prob, i, repeat)


@pytest.mark.slow  # a worker restarted by its nanny (~10 s): make test-slow
def test_an_ode_ensemble_survives_its_only_worker_dying(tmp_path):
    """The ensemble (sent once, as a task of its own) lives on the one worker, which dies in a
    trajectory: the restarted worker gets it again and every trajectory completes, equal to
    the serial ones (a scattered copy would have been lost with the worker)."""
    system = _system(INTERIOR)
    prob = system.ode_problem((0.0, 2e-4))
    plain = EnsembleProblem(prob, prob_func=WallSpeeds(system), output_func=keep)
    serial = solve_ensemble(plain, "cvode-adams", trajectories=3, saveat=1e-6)
    marker = str(tmp_path / "died")
    ens = EnsembleProblem(prob, prob_func=DieOnce(WallSpeeds(system), marker), output_func=keep)
    with EnsembleDask(n_workers=1) as alg:
        dask = solve_ensemble(
            ens, "cvode-adams", ensemble_alg=alg, trajectories=3, saveat=1e-6, catch=True
        )
    assert os.path.exists(marker), "the worker died once"
    assert dask.success, dask.failures
    for a, b in zip(serial.u, dask.u, strict=True):
        assert np.array_equal(a[0], b[0]) and a[1] == b[1]
