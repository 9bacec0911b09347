"""Precompression (docs/model.md): edge beads balanced by the wall overlaps, corners not; a strike
that starts later is placed against its target's position at that instant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import exact
from independent import STEEL, R, a_coefficient, b_coefficient, balancing_wall_overlap

import granplug
from granplug.app.scenario import scenario_from_dict


def _hexagon(size=11, precompression=1e-4, strikers=(), t_end=1e-3, **run):
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "contact": {"precompression": precompression},
            "strikers": list(strikers),
            "run": {"t_end": t_end, **run},
        }
    )


def test_only_corner_beads_are_out_of_balance():
    system = _hexagon().build_system()
    forces = np.zeros(system.nq)
    system.kernels.forces(np.zeros(system.nq), forces, system.data)
    net = np.hypot(forces[0::2], forces[1::2])[: system.n_beads]
    single = system.pair_law.force(1e-4 * R, system.arrays.pair_k[0])  # one contact's force
    corners = {c.bead for c in system.geometry.corners.values()}
    others = np.array([i for i in range(system.n_beads) if i not in corners])
    assert np.max(net[others]) / single <= 1e-9
    assert np.min(net[list(corners)]) / single > 0.1


def test_hertz_wall_overlap_formula():
    system = _hexagon().build_system()
    a = system.arrays.pair_k[0]
    b = system.arrays.wall_k[0]
    expected = (math.sqrt(3) * a / b) ** (2 / 3) * 1e-4 * R
    overlaps = system.arrays.wall_radius - system.arrays.wall_gap
    np.testing.assert_allclose(overlaps, expected, rtol=1e-10)


def test_precompressed_crystal_starts_waves_from_the_corners():
    res = _hexagon(size=6, t_end=2e-4, save_every=1e-6).run(progress=False)
    system, sol = res.system, res.solution
    speed = system.speed(sol.u[5])  # 5 µs in: only the corners have moved much
    corners = [c.bead for c in system.geometry.corners.values()]
    assert set(np.argsort(speed)[-6:]) == set(corners)
    assert res.metrics["energy_drift"] <= 1e-4
    # the energy stored in the precompression, by hand: 2/5 A δ0^{5/2} per touching pair and
    # 2/5 B δw^{5/2} per wall contact, δw the balancing overlap derived in tests/independent.py
    a, b = a_coefficient(STEEL, STEEL), b_coefficient(STEEL, STEEL)
    d0 = 1e-4 * R
    dw = balancing_wall_overlap(d0, a, b)
    counts = [11 - abs(k) for k in range(-5, 6)]
    pairs = sum(c - 1 for c in counts) + sum(
        2 * min(p, q) for p, q in zip(counts, counts[1:], strict=False)
    )
    assert (system.n_contacts, system.n_wall_contacts) == (pairs, 6 * 6)
    e0 = pairs * 0.4 * a * d0**2.5 + 36 * 0.4 * b * dw**2.5
    assert system.total_energy(sol.u[0]) == pytest.approx(e0, rel=1e-9)


def test_delayed_strike_is_the_same_wave_shifted_in_time():
    at = 1e-4
    strike = {"kind": "single", "edge": "top", "v0": 0.4}
    # both at rtol 1e-8, where the integrators' own error (1e-6) does not hide a shift
    now = _hexagon(
        size=5,
        precompression=0.0,
        strikers=[strike],
        t_end=3e-4,
        saveat=[0.0, 1e-4, 2e-4, 3e-4],
        rtol=1e-8,
    )
    later = _hexagon(
        size=5,
        precompression=0.0,
        strikers=[{**strike, "at": at}],
        t_end=4e-4,
        saveat=[0.0, 1e-4, 2e-4, 3e-4, 4e-4],
        rtol=1e-8,
    )
    a = now.run(progress=False)
    b = later.run(progress=False)
    assert [e.name for e in b.solution.events] == ["strike"]
    assert b.solution.events[0].t == at
    # nothing moves before the strike (rounding in the lattice leaves ~1e-18 m overlaps:
    # measured 2.2e-19 m/s)
    assert np.max(np.abs(b.system.velocity(b.solution.u[:2]))) < 5e-18
    va = a.system.velocity(a.solution.u)
    vb = b.system.velocity(b.solution.u)
    for k in (1, 2, 3):
        err = np.linalg.norm(vb[k + 1] - va[k]) / np.linalg.norm(va[k])
        assert err < 2e-5, f"{k}: {err:.2e}"  # measured 3.1e-7, 9.0e-7, 1.3e-6
    # the striker started touching its target: no overlap, no gap
    s = b.system.strikers[0]
    u = b.solution.events[0].u_after
    centre_s = b.system.sphere_sites[s.sphere] + u[2 * s.sphere : 2 * s.sphere + 2]
    centre_t = b.system.sphere_sites[s.target] + u[2 * s.target : 2 * s.target + 2]
    assert np.hypot(*(centre_t - centre_s)) == pytest.approx(2 * R, rel=1e-14)


def test_delayed_strike_on_a_precompressed_crystal():
    strike = {"kind": "single", "edge": "top", "v0": 0.4, "at": 5e-5}
    res = _hexagon(size=5, strikers=[strike], t_end=2e-4, save_every=1e-6).run(progress=False)
    e = res.solution.events[0]
    system = res.system
    jump = system.total_energy(e.u_after) - system.total_energy(e.u_before)
    s = system.strikers[0]
    assert jump == pytest.approx(0.5 * s.material.sphere_mass(s.radius) * 0.4**2, rel=1e-9)
    assert res.metrics["energy_drift"] <= 1e-4


def test_strike_after_the_end_is_refused():
    msg = "[strikers.0.at] the strike would start at 0.002 s, not before run.t_end = 0.001 s"
    with pytest.raises(granplug.ScenarioError, match=exact(msg)):
        _hexagon(strikers=[{"kind": "single", "at": 2e-3}], t_end=1e-3)


def test_negative_precompression_is_refused():
    msg = "[contact.precompression] -0.0001 is not allowed: expected a number ≥ 0"
    with pytest.raises(granplug.ScenarioError, match=exact(msg)):
        _hexagon(precompression=-1e-4)
