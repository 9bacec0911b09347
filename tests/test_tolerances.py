"""Default tolerances: per-component absolute tolerances from the crystal's own scales, and
tolerances that hold per moving bead when the wave reaches only part of a large crystal."""

from __future__ import annotations

import math

import numpy as np
import pytest

import granplug
from granplug.app.scenario import scenario_from_dict
from granplug.physics.system import DEFAULT_RTOL


def _hexagon(size):
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 4e-4},
        }
    ).build_system()


def test_scales_are_the_hertz_collision_overlap_and_the_striker_speed():
    system = _hexagon(4)
    dq, dv = system.scales()
    # two equal steel spheres at 0.4 m/s: ½μv² = (2/5) A δ^(5/2), μ = M/2
    a = system.arrays.pair_k[0]
    mass = system.masses[0]
    assert dv == 0.4
    assert dq == pytest.approx((0.25 * mass * 0.16 / (0.4 * a)) ** 0.4, rel=1e-9)
    atol = system.default_atol(1e-6)
    assert np.all(atol[: system.nq] == pytest.approx(0.1 * 1e-6 * dq))
    assert np.all(atol[system.nq :] == pytest.approx(0.1 * 1e-6 * 0.4))


def test_paper_crystals_are_reached_everywhere():
    assert _hexagon(11).wave_fraction(2e-3) == 1.0


def test_local_error_keeps_a_large_crystal_accurate():
    system = _hexagon(60)  # 10,621 beads; in 0.4 ms the wave reaches about 5% of them
    f = system.wave_fraction(4e-4)
    assert 0.01 < f < 0.1
    times = np.linspace(0, 4e-4, 41)
    drifts = {}
    for local in (True, False):
        prob = system.ode_problem((0.0, 4e-4), local_error=local)
        assert prob.kwargs["rtol"] == pytest.approx(DEFAULT_RTOL * (math.sqrt(f) if local else 1))
        sol = granplug.solve(prob, saveat=times, progress=False)
        te = system.total_energy(sol.u)
        drifts[local] = np.max(np.abs(te - te[0])) / te[0]
    assert drifts[True] <= 1e-4
    assert drifts[False] > 2 * drifts[True]  # the diluted norm lets the error grow
