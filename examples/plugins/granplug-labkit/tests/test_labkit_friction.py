"""The labkit's smooth friction law: registered through the entry point, its force by hand, a
sliding sphere that comes to roll at 5/7 of its speed, and a struck crystal whose ledger closes."""

from __future__ import annotations

import math

import granplug
import numpy as np
import pytest
from granplug import Geometry, Wall
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.system import SystemBuilder

from granplug_labkit.friction import TanhFriction, WallTanhFriction


def test_the_laws_are_registered_by_the_labkit_distribution():
    pl = get_plugins()
    for name, cls in (("tanh-friction", TanhFriction), ("wall-tanh-friction", WallTanhFriction)):
        assert pl.get("tangential law", name) is cls
        entry = pl.registries["tangential law"].entry(name)
        assert (entry.plugin, entry.distribution) == ("labkit", "granplug-labkit")


def test_a_sliding_sphere_comes_to_roll_at_five_sevenths_of_its_speed():
    """A steel bead pressed 0.1 µm into a floor (held at its height: a steady load) slides at
    0.1 m/s: whatever the friction law, the angular momentum about the contact point is kept,
    so it ends rolling at 5/7 of its speed (to 1e-4: the contact point lies δ/2 inside the
    bead) with ωR = −v."""
    r, d0, v0 = 9.025e-3, 1e-7, 0.1
    pl = get_plugins()
    steel = pl.get("material", "steel")
    floor = Wall("floor", (-100 * r, -r), (100 * r, -r), (0.0, 1.0))
    system = SystemBuilder(
        Geometry("one", np.array([[0.0, 0.0]]), r, [floor]),
        [steel],
        steel,
        pl.get("contact law", "hertz")(),
        pl.get("contact law", "wall-hertz")(),
        wall_tangential=WallTanhFriction(friction=0.4, slip_scale=1e-5),
    ).build()
    assert system.n_rot == 1
    load = 4 / 3 / (2 * steel.compliance) * math.sqrt(r) * d0**1.5
    t_roll = 2 * steel.sphere_mass(r) * v0 / (7 * 0.4 * load)
    prob = system.ode_problem((0.0, 3 * t_roll), rtol=1e-9)
    u0 = prob.u0.copy()
    u0[1], u0[system.nq] = -d0, v0
    prob = granplug.remake(prob, u0=u0)
    prob.p.inv_mass[1] = 0.0
    sol = granplug.solve(prob, "cvode-bdf", saveat=[0.0, 3 * t_roll], progress=False)
    v, omega = sol.u[-1][system.nq], sol.u[-1][system.nq + 2]
    assert v == pytest.approx(5 / 7 * v0, rel=1e-4)
    assert omega * r == pytest.approx(-v, rel=1e-4)


def test_a_struck_crystal_with_tanh_friction_keeps_its_ledger():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "contact": {
                "tangential": "tanh-friction",
                "wall_tangential": "wall-tanh-friction",
                "friction": 0.3,
            },
            "strikers": [{"kind": "angled", "edge": "top", "angle": 30.0, "v0": 0.4}],
            "run": {"t_end": 2e-4, "solver": "cvode-bdf"},
        }
    )
    system = sc.build_system()
    sol = granplug.solve(
        sc.problem(system), sc.algorithm(), saveat=np.linspace(0, 2e-4, 21), progress=False
    )
    ledger = system.total_energy(sol.u) + system.dissipated_energy(sol.u)
    assert system.friction_work(sol.u[-1]) > 0.01 * ledger[0]
    # measured 4.7e-6 at the default rtol 1e-7
    assert np.max(np.abs(ledger - ledger[0])) / ledger[0] < 2e-5
