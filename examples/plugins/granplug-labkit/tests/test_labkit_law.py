"""The labkit's dissipative law: its force by hand, and a run through the installed entry point
whose energy ledger closes."""

from __future__ import annotations

import math

import granplug
import numpy as np
import pytest
from granplug import Geometry
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.system import SystemBuilder

from granplug_labkit.law import HertzDashpot, WallHertzDashpot


def test_the_laws_are_registered_by_the_labkit_distribution():
    pl = get_plugins()
    for name, cls in (("hertz-dashpot", HertzDashpot), ("wall-hertz-dashpot", WallHertzDashpot)):
        assert pl.get("contact law", name) is cls
        entry = pl.registries["contact law"].entry(name)
        assert (entry.plugin, entry.distribution) == ("labkit", "granplug-labkit")


def test_force_and_dissipated_power_by_hand():
    """Two steel beads side by side, bead 1 pressed 1 µm into bead 0 and closing at 0.2 m/s:
    force A δ^{3/2} + γ (m/2) δ̇, and the work's rate γ (m/2) δ̇²."""
    gamma, delta, rate, r = 2.0e3, 1e-6, 0.2, 9.025e-3
    steel = get_plugins().get("material", "steel")
    geometry = Geometry("pair", np.array([[0.0, 0.0], [2 * r, 0.0]]), r, [])
    system = SystemBuilder(
        geometry, [steel, steel], steel, HertzDashpot(dashpot=gamma), WallHertzDashpot()
    ).build()
    assert system.dissipative
    mass = steel.sphere_mass(r)
    k = 4 / 3 / (2 * steel.compliance) * math.sqrt(r / 2)
    y = system.u0.copy()
    y[2] = -delta
    y[system.nq + 2] = -rate
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    force = k * delta**1.5 + gamma * mass / 2 * rate
    np.testing.assert_allclose(
        dy[system.nq : 2 * system.nq] * mass, [-force, 0, force, 0], rtol=1e-9
    )
    assert dy[-1] == pytest.approx(gamma * mass / 2 * rate * rate, rel=1e-9)


def test_a_struck_crystal_loses_energy_and_its_ledger_closes():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "contact": {"law": "hertz-dashpot", "wall_law": "wall-hertz-dashpot", "dashpot": 5e3},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 3e-4},
        }
    )
    system = sc.build_system()
    sol = granplug.solve(sc.problem(system), saveat=np.linspace(0, 3e-4, 61), progress=False)
    w = system.dissipated_energy(sol.u)
    ledger = system.total_energy(sol.u) + w
    assert w[-1] > 0.01 * ledger[0]
    # measured 3e-6 at the default rtol 1e-7
    assert np.max(np.abs(ledger - ledger[0])) / ledger[0] < 3e-5
