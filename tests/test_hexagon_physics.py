"""The paper's hexagon strike checked against invariants, symmetry, scaling and a second,
independently written integrator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import hexagon_dict
from scipy.integrate import solve_ivp

import granplug
from granplug.scenario import scenario_from_dict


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
    mirror = np.array([
        int(np.argmin(np.sum((sites - [-x, y]) ** 2, axis=1))) for x, y in sites
    ])
    np.testing.assert_allclose(sites[mirror], sites * [-1, 1], atol=1e-12)
    v = system.velocity(sol.u)
    mirrored = v[:, mirror, :] * np.array([-1.0, 1.0])
    scale = np.max(np.abs(v))
    assert np.max(np.abs(v - mirrored)) / scale <= 1e-8


# --- an independent model in plain numpy -------------------------------------------------------


def _independent_hexagon(n: int, radius: float):
    """Sites, neighbour pairs and wall contacts of a hexagon, written from the paper alone."""
    rows = []
    for k in range(-(n - 1), n):
        count = 2 * n - 1 - abs(k)
        for m in range(count):
            rows.append(((m - (count - 1) / 2) * 2 * radius, k * math.sqrt(3) * radius))
    x = np.array(rows)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)  # small N: dense is fine here
    i, j = np.nonzero(np.triu(np.isclose(d, 2 * radius, rtol=1e-9), 1))
    apothem = (n - 1) * math.sqrt(3) * radius + radius  # wall line distance from the centre
    walls = []
    for k in range(6):
        ang = math.pi / 2 + k * math.pi / 3
        out = np.array([math.cos(ang), math.sin(ang)])  # outward normal of edge k
        dist = apothem - x @ out  # centre-to-wall distance
        for b in np.nonzero(np.isclose(dist, radius, rtol=1e-9))[0]:
            walls.append((b, -out))
    return x, i, j, walls


def _numpy_rhs(x, i, j, walls, r, a, b, mass, striker_target, eta):
    nb = len(x)
    wb = np.array([w[0] for w in walls])
    wn = np.array([w[1] for w in walls])

    def rhs(t, y):
        q = y[: 2 * (nb + 1)].reshape(-1, 2)
        v = y[2 * (nb + 1) :]
        u, us = q[:nb], q[nb]
        f = np.zeros((nb + 1, 2))
        lij = (x[j] - x[i]) + u[j] - u[i]
        dist = np.linalg.norm(lij, axis=1)
        over = np.clip(2 * r - dist, 0, None)
        fij = (a * over**1.5 / dist)[:, None] * lij  # force on j
        np.add.at(f, j, fij)
        np.add.at(f, i, -fij)
        gap = r + np.einsum("ij,ij->i", u[wb], wn)
        wover = np.clip(r - gap, 0, None)
        np.add.at(f, wb, (b * wover**1.5)[:, None] * wn)
        # striker: a free sphere behind the target, along eta
        ls = (2 * r * eta) + u[striker_target] - us
        ds = np.linalg.norm(ls)
        fs = a * max(2 * r - ds, 0.0) ** 1.5 / ds * ls
        f[striker_target] += fs
        f[nb] -= fs
        return np.concatenate([v, (f / mass).ravel()])

    return rhs


def test_small_hexagon_matches_dop853_on_independent_equations():
    n, radius, v0 = 4, 9.025e-3, 0.4
    sc = scenario_from_dict(hexagon_dict(n, v0=v0, t_end=4e-4))
    system = sc.build_system()
    times = np.linspace(0, 4e-4, 9)
    # rtol 1e-7: at the default 1e-6 the global error of this many-times-reflected wave reaches
    # 2e-4 by 0.35 ms (it falls with rtol: 1.4e-5 at 1e-7, 1.7e-6 at 1e-8), so the default
    # would test the tolerance, not the equations
    prob = system.ode_problem((0.0, 4e-4), rtol=1e-7)  # atol scales with rtol
    sol = granplug.solve(prob, saveat=times, progress=False)

    x, i, j, walls = _independent_hexagon(n, radius)
    assert len(x) == system.n_beads == 37
    assert len(walls) == system.n_wall_contacts
    e, nu, rho = 193e9, 0.3, 8000.0
    a = 4 / 3 / (2 * (1 - nu**2) / e) * math.sqrt(radius / 2)
    b = 4 / 3 / (2 * (1 - nu**2) / e) * math.sqrt(radius)
    mass = rho * 4 / 3 * math.pi * radius**3
    top = int(np.argmax(x[:, 1] - 1e-6 * np.abs(x[:, 0])))  # middle bead of the top row
    eta = np.array([0.0, -1.0])
    y0 = np.zeros(4 * (len(x) + 1))
    y0[2 * (len(x) + 1) + 2 * len(x) :] = v0 * eta
    ref = solve_ivp(_numpy_rhs(x, i, j, walls, radius, a, b, mass, top, eta), (0, 4e-4), y0,
                    method="DOP853", rtol=1e-11, atol=1e-16, t_eval=times)
    assert ref.success
    v_ref = ref.y[2 * (len(x) + 1) : 2 * (len(x) + 1) + 2 * len(x)].T.reshape(len(times), -1, 2)

    # match beads by position: the two models number them independently
    order = np.array([int(np.argmin(np.sum((system.geometry.sites - p) ** 2, axis=1)))
                      for p in x])
    v = system.velocity(sol.u)[:, order, :]
    for k in range(1, len(times)):
        err = np.linalg.norm(v[k] - v_ref[k]) / np.linalg.norm(v_ref[k])
        assert err <= 1e-4, f"t = {times[k]:.2e} s: relative L2 error {err:.2e}"


@pytest.mark.slow
def test_front_speed_grows_like_v0_to_the_one_fifth():
    speeds = []
    for v0 in (0.2, 0.4, 0.8):
        sc = scenario_from_dict(hexagon_dict(11, v0=v0, t_end=0.9e-3, save_every=2.5e-7))
        speeds.append(sc.run(progress=False).metrics["front_speed"])
    ratios = np.array(speeds[1:]) / np.array(speeds[:-1])
    np.testing.assert_allclose(ratios, 2 ** 0.2, rtol=0.02)
