"""Crystals of several materials: coefficients mixed from both sides (paper eq. (3) and (5)), and
against an independently written model on scipy's DOP853 (tests/independent.py): a hexagon of
two half-planes, a steel disc inside a polycarbonate annulus (nested regions, the later
winning), and materials given bead by bead from Python."""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import (
    POLYCARBONATE,
    STEEL,
    R,
    compliance,
    field_error,
    hexagon,
    in_annulus,
    in_disc,
    reference_velocities,
    region_materials,
    simulate,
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


def test_a_disc_inside_an_annulus_matches_dop853_on_independent_equations():
    """Hexagon 5 struck on its top edge: steel beads, a polycarbonate annulus from 1.5R to
    5.5R about the centre and, listed after it, a steel disc of 2.5R that wins where the two
    overlap. By 0.6 ms the wave has crossed the steel rim and the polycarbonate ring into the
    steel core (which then holds about a third of the kinetic energy)."""
    n, v0, t_end = 5, 0.4, 6e-4
    regions = [
        {
            "shape": "annulus",
            "material": "polycarbonate",
            "inner_radius": 1.5 * R,
            "outer_radius": 5.5 * R,
        },
        {"shape": "disc", "material": "steel", "radius": 2.5 * R},
    ]
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": n},
            "materials": {"regions": regions},
            "strikers": [{"kind": "single", "edge": "top", "v0": v0}],
            "run": {"t_end": t_end},
        }
    )
    system, sol, times = _solve(sc, t_end)
    x, walls, top = hexagon(n)
    ring = in_annulus(x, (0.0, 0.0), 1.5 * R, 5.5 * R)
    core = in_disc(x, (0.0, 0.0), 2.5 * R)
    mats = region_materials(STEEL, [(ring, PC), (core, STEEL)])
    assert sum(m is PC for m in mats) == 24  # the rings at 2√3R, 4R and √28R
    strike = [dict(target=top, eta=(0.0, -1.0), v0=v0)]
    v, _, _ = simulate(x, mats, walls, times, strikers=strike)
    assert field_error(system, sol, x, v) <= 1e-5  # measured 7.5e-7
    # the earlier region winning instead (the disc's inner ring polycarbonate) is another
    # wave (measured 0.74)
    earlier = region_materials(STEEL, [(core, STEEL), (ring, PC)])
    v, _, _ = simulate(x, earlier, walls, times, strikers=strike)
    assert field_error(system, sol, x, v) > 0.1


def test_materials_given_bead_by_bead_match_dop853_on_independent_equations():
    """A hexagon of 4 whose beads are steel or polycarbonate at random (a seeded draw), given
    from Python as one material name per site."""
    n, v0, t_end = 4, 0.4, 3e-4
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": n},
            "strikers": [{"kind": "single", "edge": "top", "v0": v0}],
            "run": {"t_end": t_end},
        }
    )
    sites = sc.geometry().sites
    pc = np.random.default_rng(22).random(len(sites)) < 0.5
    names = np.where(pc, "polycarbonate", "steel")
    system, sol, times = _solve(sc.with_bead_materials(names.tolist()), t_end)
    assert [m.name for m in system.bead_materials] == names.tolist()
    x, walls, top = hexagon(n)
    order = [int(np.argmin(np.hypot(*(sites - p).T))) for p in x]
    mats = [PC if pc[k] else STEEL for k in order]
    v, _, _ = simulate(x, mats, walls, times, strikers=[dict(target=top, eta=(0.0, -1.0), v0=v0)])
    assert field_error(system, sol, x, v) <= 1e-5  # measured 5.7e-7


def test_materials_given_bead_by_bead_are_checked():
    sc = scenario_from_dict({"basin": {"shape": "hexagon", "size": 4}})
    steel = get_plugins().get("material", "steel")
    with pytest.raises(granplug.PluginError, match="unknown material 'gold'; known materials"):
        sc.with_bead_materials(["gold"] * 37)
    with pytest.raises(ValueError, match="36 materials for the 37 sites of this hexagon basin"):
        sc.with_bead_materials([steel] * 36).build_system()
    regions = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "materials": {"regions": [{"material": "polycarbonate", "normal": [0, 1]}]},
        }
    )
    with pytest.raises(ValueError, match="this scenario has 1 region"):
        regions.with_bead_materials([steel] * 37)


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
