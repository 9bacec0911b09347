"""The paper's hexagon strike checked against invariants, symmetry, scaling and a second,
independently written integrator."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import hexagon_dict
from independent import STEEL, hexagon, reference_velocities, worst_error

import granplug
from granplug.app.scenario import scenario_from_dict


@pytest.fixture(scope="module")
def strike_2ms(paper_hexagon):
    system = paper_hexagon.build_system()
    prob = paper_hexagon.problem(system)  # default tolerances
    sol = granplug.solve(prob, saveat=np.linspace(0, 2e-3, 401), progress=False)
    assert sol.retcode == "Success"
    return system, sol


def test_paper_hexagon_counts(strike_2ms):
    system, _ = strike_2ms
    assert system.n_beads == 331
    assert system.n_wall_contacts == 66
    # 3n(n-1)(3) - ... every interior bead has 6 neighbours: 3·(3·11² − 5·11 + 2)/... count
    # directly: in-row pairs + between-row pairs, plus the striker's contact
    counts = [21 - abs(k) for k in range(-10, 11)]
    in_row = sum(c - 1 for c in counts)
    between = sum(2 * min(a, b) for a, b in zip(counts, counts[1:], strict=False))
    assert system.n_contacts == in_row + between + 1


def test_total_energy_is_conserved(strike_2ms):
    system, sol = strike_2ms
    te = system.total_energy(sol.u)
    e0 = 0.5 * system.masses[2 * system.n_beads] * 0.4**2  # the striker's kinetic energy
    assert te[0] == pytest.approx(e0, rel=1e-14)
    drift = np.max(np.abs(te - te[0])) / te[0]
    assert drift <= 1e-4
    # and the energy really moved into the crystal
    assert np.max(system.kinetic_energy(sol.u)) > 0.3 * e0


def test_velocity_field_is_mirror_symmetric(strike_2ms):
    system, sol = strike_2ms
    sites = system.geometry.sites
    mirror = np.array([int(np.argmin(np.sum((sites - [-x, y]) ** 2, axis=1))) for x, y in sites])
    np.testing.assert_allclose(sites[mirror], sites * [-1, 1], atol=1e-12)
    v = system.velocity(sol.u)
    mirrored = v[:, mirror, :] * np.array([-1.0, 1.0])
    scale = np.max(np.abs(v))
    assert np.max(np.abs(v - mirrored)) / scale <= 2e-10  # measured 6.5e-12


def test_small_hexagon_matches_dop853_on_independent_equations():
    n, v0 = 4, 0.4
    sc = scenario_from_dict(hexagon_dict(n, v0=v0, t_end=4e-4))
    system = sc.build_system()
    times = np.linspace(0, 4e-4, 9)
    # rtol 1e-7: at the default 1e-6 the global error of this many-times-reflected wave reaches
    # 2e-4 by 0.35 ms (it falls with rtol: 1.4e-5 at 1e-7, 1.7e-6 at 1e-8), so the default
    # would test the tolerance, not the equations
    prob = system.ode_problem((0.0, 4e-4), rtol=1e-7)  # atol scales with rtol
    sol = granplug.solve(prob, saveat=times, progress=False)

    x, walls, top = hexagon(n)
    assert len(x) == system.n_beads == 37
    assert len(walls) == system.n_wall_contacts
    v_ref = reference_velocities(x, [STEEL] * len(x), walls, top, (0.0, -1.0), v0, times)
    assert worst_error(system, sol, x, v_ref) <= 2e-4  # measured 1.1e-5


def test_front_speed_grows_like_v0_to_the_one_fifth():
    """Doubling v0 multiplies the front speed by 2^(1/5) (Hertz, α = 3/2: (α − 1)/(α + 1)); a
    δ^1.45 law would give 2^0.184, 1.1% less."""
    speeds = []
    for v0 in (0.2, 0.4, 0.8):
        sc = scenario_from_dict(hexagon_dict(11, v0=v0, t_end=0.9e-3, save_every=2.5e-7))
        speeds.append(sc.run(progress=False).metrics["front_speed"])
    ratios = np.array(speeds[1:]) / np.array(speeds[:-1])
    np.testing.assert_allclose(ratios, 2**0.2, rtol=5e-4)  # measured -2.1e-5, -3.7e-5


def test_front_speed_is_undefined_before_the_front_reaches_row_ten():
    sc = scenario_from_dict(hexagon_dict(11, t_end=3e-4, save_every=1e-6))
    assert sc.run(progress=False).metrics["front_speed"] is None
