"""Two-material crystals: coefficients mixed from both sides (paper eq. (3) and (5)) and a
two-material hexagon against an independently written model on scipy's DOP853."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import granplug
from granplug import Geometry, Wall
from granplug.plugins import get_plugins
from granplug.scenario import scenario_from_dict
from granplug.system import SystemBuilder

R = 9.025e-3
STEEL = (8000.0, 193e9, 0.3)
PC = (1200.0, 2.3e9, 0.37)  # polycarbonate, paper's Table 1


def _compliance(m):
    return (1 - m[2] ** 2) / m[1]


def test_steel_polycarbonate_pair_and_wall_forces_by_hand():
    pl = get_plugins()
    steel, pc = pl.get("material", "steel"), pl.get("material", "polycarbonate")
    # a steel bead (0) touching a polycarbonate bead (1); bead 1 on a steel floor
    floor = Wall("floor", (R - R, -R), (R + R, -R), (0.0, 1.0))
    geom = Geometry("t", np.array([[-R, 0.0], [R, 0.0]]), R, [floor])
    system = SystemBuilder(geom, [steel, pc], steel, pl.get("contact law", "hertz")(),
                           pl.get("contact law", "wall-hertz")()).build()
    assert system.n_wall_contacts == 1 and system.arrays.wall_bead[0] == 1
    a = 4 / 3 / (_compliance(STEEL) + _compliance(PC)) * math.sqrt(R * R / (2 * R))
    b = 4 / 3 / (_compliance(PC) + _compliance(STEEL)) * math.sqrt(R)
    y = system.u0.copy()
    y[2] = -1e-6  # bead 1 pushed 1 µm towards bead 0
    y[3] = -2e-6  # and 2 µm into the floor
    forces = np.zeros(system.nq)
    system.kernels.forces(y[: system.nq], forces, system.data)
    lx, ly = 2 * R - 1e-6, -2e-6
    dist = math.hypot(lx, ly)
    f_pair = a * (2 * R - dist) ** 1.5
    expected_1 = np.array([f_pair * lx / dist, f_pair * ly / dist + b * (2e-6) ** 1.5])
    np.testing.assert_allclose(forces[2:4], expected_1, rtol=1e-8)
    np.testing.assert_allclose(forces[0:2], [-f_pair * lx / dist, -f_pair * ly / dist],
                               rtol=1e-8)
    # masses follow each bead's material
    assert system.masses[0] == pytest.approx(STEEL[0] * 4 / 3 * math.pi * R**3)
    assert system.masses[2] == pytest.approx(PC[0] * 4 / 3 * math.pi * R**3)


def _hexagon_sites(n):
    rows = []
    for k in range(-(n - 1), n):
        count = 2 * n - 1 - abs(k)
        rows += [((m - (count - 1) / 2) * 2 * R, k * math.sqrt(3) * R) for m in range(count)]
    return np.array(rows)


def test_two_material_hexagon_matches_dop853_on_independent_equations():
    n, v0, t_end = 4, 0.4, 3e-4
    sc = scenario_from_dict({
        "basin": {"shape": "hexagon", "size": n},
        "materials": {"regions": [{"material": "polycarbonate", "normal": [0.0, -1.0],
                                   "offset": 0.0}]},
        "strikers": [{"kind": "single", "edge": "top", "v0": v0}],
        "run": {"t_end": t_end},
    })
    system = sc.build_system()
    times = np.linspace(0, t_end, 7)
    sol = granplug.solve(system.ode_problem((0, t_end), rtol=1e-8), saveat=times,
                         progress=False)

    # the same crystal from the paper's equations, written here with numpy
    x = _hexagon_sites(n)
    mat = [PC if p[1] < -1e-12 else STEEL for p in x]  # below the middle row: polycarbonate
    assert sum(m is PC for m in mat) == 15
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    i, j = np.nonzero(np.triu(np.isclose(d, 2 * R, rtol=1e-9), 1))
    a = np.array([4 / 3 / (_compliance(mat[p]) + _compliance(mat[q])) * math.sqrt(R / 2)
                  for p, q in zip(i, j, strict=True)])
    apothem = (n - 1) * math.sqrt(3) * R + R
    wb, wn = [], []
    for k in range(6):
        ang = math.pi / 2 + k * math.pi / 3
        out = np.array([math.cos(ang), math.sin(ang)])
        for bead in np.nonzero(np.isclose(apothem - x @ out, R, rtol=1e-9))[0]:
            wb.append(bead)
            wn.append(-out)
    wb, wn = np.array(wb), np.array(wn)
    bw = np.array([4 / 3 / (_compliance(mat[q]) + _compliance(STEEL)) * math.sqrt(R) for q in wb])
    mass = np.array([m[0] * 4 / 3 * math.pi * R**3 for m in mat] + [STEEL[0] * 4 / 3 * math.pi
                                                                    * R**3])
    top = int(np.argmax(x[:, 1] - 1e-6 * np.abs(x[:, 0])))
    eta = np.array([0.0, -1.0])
    a_s = 4 / 3 / (2 * _compliance(STEEL)) * math.sqrt(R / 2)
    nb = len(x)

    def rhs(t, y):
        q = y[: 2 * (nb + 1)].reshape(-1, 2)
        f = np.zeros((nb + 1, 2))
        lij = x[j] - x[i] + q[j] - q[i]
        dist = np.linalg.norm(lij, axis=1)
        fij = (a * np.clip(2 * R - dist, 0, None) ** 1.5 / dist)[:, None] * lij
        np.add.at(f, j, fij)
        np.add.at(f, i, -fij)
        over = np.clip(R - (R + np.einsum("ij,ij->i", q[wb], wn)), 0, None)
        np.add.at(f, wb, (bw * over**1.5)[:, None] * wn)
        ls = 2 * R * eta + q[top] - q[nb]
        fs = a_s * max(2 * R - np.linalg.norm(ls), 0.0) ** 1.5 / np.linalg.norm(ls) * ls
        f[top] += fs
        f[nb] -= fs
        return np.concatenate([y[2 * (nb + 1) :], (f / mass[:, None]).ravel()])

    y0 = np.zeros(4 * (nb + 1))
    y0[-2:] = v0 * eta
    ref = solve_ivp(rhs, (0, t_end), y0, method="DOP853", rtol=1e-11, atol=1e-16, t_eval=times)
    assert ref.success
    v_ref = ref.y[2 * (nb + 1) : 2 * (nb + 1) + 2 * nb].T.reshape(len(times), nb, 2)
    order = [int(np.argmin(np.sum((system.geometry.sites - p) ** 2, axis=1))) for p in x]
    v = system.velocity(sol.u)[:, order]
    for k in range(1, len(times)):
        err = np.linalg.norm(v[k] - v_ref[k]) / np.linalg.norm(v_ref[k])
        assert err <= 1e-4, f"t = {times[k]:.1e} s: {err:.1e}"


def test_overlapping_regions_are_refused():
    sc = scenario_from_dict({
        "basin": {"shape": "hexagon", "size": 4},
        "materials": {"regions": [
            {"material": "polycarbonate", "normal": [0.0, -1.0], "offset": 0.0},
            {"material": "polycarbonate", "normal": [1.0, 0.0], "offset": 0.0}]},
        "run": {"t_end": 1e-4},
    })
    with pytest.raises(granplug.ScenarioError, match=r"\[materials.regions.1\].*overlap"):
        sc.build_system()
