"""Two-material crystals: coefficients mixed from both sides (paper eq. (3) and (5)) and a
two-material hexagon against an independently written model on scipy's DOP853."""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import (
    POLYCARBONATE,
    STEEL,
    R,
    compliance,
    hexagon,
    reference_velocities,
    touching_walls,
    worst_error,
)

import granplug
from granplug import Geometry, Wall
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.system import SystemBuilder

PC = POLYCARBONATE
_compliance = compliance


def test_steel_polycarbonate_pair_and_wall_forces_by_hand():
    pl = get_plugins()
    steel, pc = pl.get("material", "steel"), pl.get("material", "polycarbonate")
    # a steel bead (0) touching a polycarbonate bead (1); bead 1 on a steel floor
    floor = Wall("floor", (R - R, -R), (R + R, -R), (0.0, 1.0))
    geom = Geometry("t", np.array([[-R, 0.0], [R, 0.0]]), R, [floor])
    system = SystemBuilder(
        geom,
        [steel, pc],
        steel,
        pl.get("contact law", "hertz")(),
        pl.get("contact law", "wall-hertz")(),
    ).build()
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
    np.testing.assert_allclose(forces[0:2], [-f_pair * lx / dist, -f_pair * ly / dist], rtol=1e-8)
    # masses follow each bead's material
    assert system.masses[0] == pytest.approx(STEEL[0] * 4 / 3 * math.pi * R**3)
    assert system.masses[2] == pytest.approx(PC[0] * 4 / 3 * math.pi * R**3)


def _solve(sc, t_end, n_times=7):
    system = sc.build_system()
    times = np.linspace(0, t_end, n_times)
    sol = granplug.solve(system.ode_problem((0, t_end), rtol=1e-8), saveat=times, progress=False)
    return system, sol, times


def test_two_material_hexagon_matches_dop853_on_independent_equations():
    n, v0, t_end = 4, 0.4, 3e-4
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": n},
            "materials": {
                "regions": [{"material": "polycarbonate", "normal": [0.0, -1.0], "offset": 0.0}]
            },
            "strikers": [{"kind": "single", "edge": "top", "v0": v0}],
            "run": {"t_end": t_end},
        }
    )
    system, sol, times = _solve(sc, t_end)
    x, walls, top = hexagon(n)
    mats = [POLYCARBONATE if p[1] < -1e-12 else STEEL for p in x]
    assert sum(m is POLYCARBONATE for m in mats) == 15
    v_ref = reference_velocities(x, mats, walls, top, (0.0, -1.0), v0, times)
    assert worst_error(system, sol, x, v_ref) <= 1e-5  # measured 7.1e-7


def test_triangle_matches_dop853_on_independent_equations():
    n, v0, t_end = 6, 0.4, 3e-4
    sc = scenario_from_dict(
        {
            "basin": {"shape": "triangle", "size": n},
            "strikers": [{"kind": "single", "edge": "bottom", "v0": v0}],
            "run": {"t_end": t_end},
        }
    )
    system, sol, times = _solve(sc, t_end)
    rows = [
        ((m - (n - k - 1) / 2) * 2 * R, k * math.sqrt(3) * R)
        for k in range(n)
        for m in range(n - k)
    ]
    x = np.array(rows)
    x -= x.mean(axis=0)  # origin at the centroid of the bead centres (docs/model.md)
    bottom_left, apex = x[0], x[-1]
    lines = [
        ((0.0, 1.0), bottom_left),
        ((math.sqrt(3) / 2, -0.5), apex),
        ((-math.sqrt(3) / 2, -0.5), apex),
    ]
    walls = touching_walls(x, lines)
    assert len(walls) == system.n_wall_contacts == 3 * (n - 1) + 3
    # the middle bead of the bottom row (six beads: the one just left of the middle)
    target = int(np.argmin(np.abs(x[:n, 0] + R)))
    v_ref = reference_velocities(x, [STEEL] * len(x), walls, target, (0.0, 1.0), v0, times)
    assert worst_error(system, sol, x, v_ref) <= 1e-5  # measured 7.7e-7


def test_solution_npz_names_each_beads_material(tmp_path):
    """The npz ``material`` array follows the region rule dot(centre, n/|n|) > offset."""
    off = 2.5 * R
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "materials": {
                "regions": [{"material": "polycarbonate", "normal": [2.0, 2.0], "offset": off}]
            },
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-6, "save_every": 1e-6},
        }
    )
    res = sc.run(tmp_path, progress=False)
    data = np.load(tmp_path / "solution.npz")
    x = data["position"]
    inside = (x[:, 0] + x[:, 1]) / math.sqrt(2) > off
    assert 0 < inside.sum() < len(x)
    np.testing.assert_array_equal(data["material"], np.where(inside, "polycarbonate", "steel"))
    # and the masses follow: ρ 4/3 π R³ with each bead's density
    vol = 4 / 3 * math.pi * R**3
    masses = res.system.masses[0 : 2 * res.system.n_beads : 2]
    np.testing.assert_allclose(masses, np.where(inside, PC[0], STEEL[0]) * vol, rtol=1e-14)
