"""The sparse analytic Jacobian against finite differences of the compiled RHS, and against
the kernels' own Jacobian–vector product."""

from __future__ import annotations

import numpy as np
import pytest

from granplug.app.scenario import scenario_from_dict
from granplug.physics.jacobian import system_jacobian


def _system(interior=False):
    strikers = [{"kind": "single", "edge": "top", "v0": 0.4}]
    if interior:  # six moving walls around the centre bead
        strikers.append({"kind": "interior", "site": [0.0, 0.0], "v0": 0.4})
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "contact": {"precompression": 1e-4},
            "strikers": strikers,
            "run": {"t_end": 1e-4},
        }
    )
    return sc.build_system()


def _random_state(system, seed=0):
    """Displacements of a few µm (many overlaps, some contacts open, walls touched)."""
    rng = np.random.default_rng(seed)
    y = np.zeros(2 * system.nq)
    y[: system.nq] = rng.normal(scale=2e-6, size=system.nq)
    y[system.nq :] = rng.normal(scale=0.1, size=system.nq)
    return y


def _rhs(system, y):
    dy = np.empty_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    return dy


@pytest.mark.parametrize("interior", [False, True])
def test_jacobian_matches_finite_differences(interior):
    system = _system(interior)
    y = _random_state(system)
    jac = system_jacobian(system).matrix(0.0, y, system.data).toarray()
    n = y.size
    fd = np.empty((n, n))
    for c in range(n):
        h = 1e-12 if c < system.nq else 1e-6  # displacements ~µm, velocities ~0.1 m/s
        e = np.zeros(n)
        e[c] = h
        fd[:, c] = (_rhs(system, y + e) - _rhs(system, y - e)) / (2 * h)
    scale = np.abs(fd).max()
    assert scale > 0
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-5 * scale)
    # the pattern is the structure: nothing of the finite differences falls outside it
    pattern = system_jacobian(system).pattern.toarray() != 0
    assert np.all(np.abs(fd[~pattern]) <= 1e-9 * scale)


@pytest.mark.parametrize("interior", [False, True])
def test_jacobian_times_vector_is_the_kernels_jvp(interior):
    system = _system(interior)
    y = _random_state(system, seed=1)
    v = np.random.default_rng(2).normal(size=y.size)
    jv = np.empty_like(y)
    system.kernels.jvp(0.0, y, np.zeros_like(y), v, jv, system.data)
    mat = system_jacobian(system).matrix(0.0, y, system.data)
    np.testing.assert_allclose(mat @ v, jv, rtol=1e-12, atol=1e-12 * np.abs(jv).max())


def test_pattern_has_the_diagonal_and_int32_indices():
    pattern = system_jacobian(_system()).pattern
    assert pattern.indices.dtype == np.int32 and pattern.indptr.dtype == np.int32
    assert np.all(pattern.diagonal() != 0)


# CVODE's sparse direct solver (scikit-sundae's) is tested in tests/test_solver_options.py
