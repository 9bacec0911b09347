"""The compiled kernels against themselves done another way: the parallel force kernel against
the serial one, and the analytic Jacobian–vector product against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from granplug.app.scenario import scenario_from_dict
from granplug.physics.kernels import pack, pair_chunks
from granplug.physics.system import SystemBuilder


def _system(size=11, parallel=None, interior=False):
    strikers = [{"kind": "single", "edge": "top", "v0": 0.4}]
    if interior:
        strikers.append({"kind": "interior", "site": [0.0, 0.0], "v0": 0.4})
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "contact": {"precompression": 1e-4},
            "strikers": strikers,
            "run": {"t_end": 1e-3},
        }
    )
    system = sc.build_system()
    if parallel is not None:
        a = system.arrays
        chunks = pair_chunks(a.pair_i, a.pair_j, 2 if parallel else 1)
        return system, pack(a._replace(pair_chunks=chunks))
    return system, system.data


def _random_state(system, scale=2e-6, seed=0):
    """Displacements of a few µm (plenty of overlaps, some contacts open) and velocities."""
    rng = np.random.default_rng(seed)
    y = np.zeros(2 * system.nq)
    y[: system.nq] = rng.normal(scale=scale, size=system.nq)
    y[system.nq :] = rng.normal(scale=0.1, size=system.nq)
    return y


def test_parallel_kernel_equals_serial():
    system, serial = _system(parallel=False, interior=True)
    _, parallel = _system(parallel=True, interior=True)
    assert len(parallel.pair_chunks) == 9  # 8 chunks: 4 per thread
    assert parallel.pair_chunks[-1] < system.n_contacts  # the strikers' contacts come after
    y = _random_state(system)
    a, b = np.zeros_like(y), np.zeros_like(y)
    system.kernels.rhs(0.0, y, a, serial)
    system.kernels.rhs_parallel(0.0, y, b, parallel)
    assert np.count_nonzero(a) > system.nq  # real forces
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.max(np.abs(a)))


def test_the_parallel_kernel_is_chosen_by_the_run_table():
    import numba

    for parallel in (False, True):
        sc = scenario_from_dict(
            {"basin": {"shape": "hexagon", "size": 8}, "run": {"parallel": parallel}}
        )
        system = sc.build_system()
        chunks = len(system.arrays.pair_chunks) - 1
        threads = numba.get_num_threads()
        assert chunks == (4 * threads if parallel and threads > 1 else 0)
        assert (system.kernels.rhs is system.kernels.rhs_parallel) == bool(chunks)


def test_contact_chunks_never_share_beads_two_apart():
    """The two waves of the parallel kernel: chunks k and k+2 touch disjoint beads, for every
    built-in basin; contacts out of order make the split serial."""
    for shape, size in (("hexagon", 30), ("triangle", 41), ("circle", 31)):
        sc = scenario_from_dict({"basin": {"shape": shape, "size": size}})
        a = sc.build_system().arrays
        o = pair_chunks(a.pair_i, a.pair_j, 2)
        assert len(o) == 9, shape
        lo = np.minimum(a.pair_i, a.pair_j)
        hi = np.maximum(a.pair_i, a.pair_j)
        spans = [(lo[o[k] : o[k + 1]].min(), hi[o[k] : o[k + 1]].max()) for k in range(8)]
        assert all(spans[k][1] < spans[k + 2][0] for k in range(6)), shape
    rng = np.random.default_rng(0)
    shuffled = rng.permutation(len(a.pair_i))
    assert list(pair_chunks(a.pair_i[shuffled], a.pair_j[shuffled], 2)) == [0]
    assert list(pair_chunks(a.pair_i, a.pair_j, 1)) == [0]


@pytest.mark.parametrize("interior", [False, True])
def test_analytic_jvp_matches_finite_differences(interior):
    system, data = _system(size=5, interior=interior)
    y = _random_state(system, seed=1)
    rng = np.random.default_rng(2)
    v = rng.normal(size=y.size)
    v[: system.nq] *= 1e-6  # a displacement-sized direction
    jv = np.zeros_like(y)
    f0 = np.zeros_like(y)
    system.kernels.jvp(0.0, y, f0, v, jv, data)
    # central differences: O(h²) truncation, h small against the µm overlaps
    h = 1e-4
    fp, fm = np.zeros_like(y), np.zeros_like(y)
    system.kernels.rhs(0.0, y + h * v, fp, data)
    system.kernels.rhs(0.0, y - h * v, fm, data)
    fd = (fp - fm) / (2 * h)
    np.testing.assert_allclose(jv, fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(fd)))
    assert np.max(np.abs(jv[system.nq :])) > 0


def test_builder_rejects_a_non_unit_direction():
    system, _ = _system(size=3)
    builder = SystemBuilder(
        system.geometry,
        system.bead_materials,
        system.wall_material,
        system.pair_law,
        system.wall_law,
    )
    with pytest.raises(ValueError, match="not a unit vector"):
        builder.add_striker(0, (1.0, 1.0), 0.4)
