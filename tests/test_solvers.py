"""Every registered integrator on a struck crystal against the independent model
(tests/independent.py, DOP853 at rtol 1e-11): CVODE's BDF, scipy's RK45, DOP853 and LSODA next
to the default; the interior striker's freeze events located by scipy's steppers; ``max_order``;
and ``run.atol_scale`` reaching the tolerances.

Each run is at rtol 1e-8 (atol scaled with it); the bounds sit 10-30x above the figures
measured for them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import STEEL, R, field_error, hexagon, simulate, sphere_mass

import granplug
from granplug.app.scenario import scenario_from_dict

T_END = 3e-4
V0 = 0.4
TIMES = np.linspace(0.0, T_END, 7)
X, WALLS, TOP = hexagon(4)


@pytest.fixture(scope="module")
def reference():
    v, _, _ = simulate(
        X, [STEEL] * len(X), WALLS, TIMES, strikers=[dict(target=TOP, eta=(0.0, -1.0), v0=V0)]
    )
    return v


@pytest.fixture(scope="module")
def system():
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": V0}],
            "run": {"t_end": T_END},
        }
    ).build_system()


@pytest.mark.parametrize(
    ("alg", "bound"),
    [
        (None, 3e-5),  # the default; measured 1.4e-6
        ("cvode-bdf", 5e-5),  # measured 2.7e-6
        ("scipy-rk45", 5e-5),  # measured 2.7e-6
        ("scipy-dop853", 2e-5),  # measured 9.0e-7
        ("scipy-lsoda", 3e-6),  # measured 1.4e-7
    ],
    ids=["default", "cvode-bdf", "scipy-rk45", "scipy-dop853", "scipy-lsoda"],
)
def test_each_integrator_solves_the_crystal(system, reference, alg, bound):
    prob = system.ode_problem((0.0, T_END), rtol=1e-8)
    sol = granplug.solve(prob, alg, saveat=TIMES, progress=False)
    assert sol.retcode == "Success" and sol.alg == (alg or "cvode-adams")
    assert field_error(system, sol, X, reference) <= bound
    te = system.total_energy(sol.u)
    assert te[0] == pytest.approx(0.5 * sphere_mass(STEEL) * V0**2, rel=1e-14)


def test_a_lower_maximum_order_costs_more_steps_for_the_same_answer(system, reference):
    prob = system.ode_problem((0.0, T_END), rtol=1e-8)
    full = granplug.solve(prob, saveat=TIMES, progress=False)
    low = granplug.solve(prob, saveat=TIMES, progress=False, max_order=2)
    assert field_error(system, low, X, reference) <= 1e-4  # measured 6.7e-6
    assert low.stats["nfev"] > 3 * full.stats["nfev"]  # measured 5799 against 926


@pytest.fixture(scope="module")
def burst_freezes():
    """The independent model's freeze time of the centre burst of a 4-per-edge hexagon."""
    x, walls, _ = hexagon(4)
    keep = [k for k in range(len(x)) if np.hypot(*x[k]) > R]
    xi = x[keep]
    wi = [(keep.index(b), n) for b, n in walls]
    near = [k for k in range(len(xi)) if abs(math.hypot(*xi[k]) - 2 * R) < 1e-9]
    moving = [
        dict(bead=k, normal=xi[k] / (2 * R), v0=V0, mass=sphere_mass(STEEL), mat=STEEL)
        for k in near
    ]
    _, _, freezes = simulate(xi, [STEEL] * len(xi), wi, [0.0, 2.6e-4], moving=moving)
    assert len(freezes) == 6 and len({t for t, _, _ in freezes}) == 1
    return freezes[0][0]


# measured 1.4e-11 s (DOP853) and 8.3e-13 s (LSODA) from the freeze at 250.65 µs
@pytest.mark.parametrize(("alg", "time_bound"), [("scipy-dop853", 3e-10), ("scipy-lsoda", 2e-11)])
def test_scipy_steppers_locate_the_freezes(burst_freezes, alg, time_bound):
    """The six walls of the centre burst come back together; scipy's steppers find the
    crossing by Brent's method on the dense output."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "interior", "site": [0.0, 0.0], "v0": V0}],
            "run": {"t_end": 2.6e-4},
        }
    )
    system = sc.build_system()
    prob = system.ode_problem((0.0, 2.6e-4), rtol=1e-8)
    sol = granplug.solve(prob, alg, saveat=[0.0, 2.6e-4], progress=False)
    got = sorted(e.t for e in sol.events)
    assert len(got) == 6
    np.testing.assert_allclose(got, [burst_freezes] * 6, rtol=0, atol=time_bound)
    for e in sol.events:
        w = system.moving_walls[e.info["wall"]]
        assert abs(e.u_before[w.dof]) <= 5e-16  # measured 2.9e-17 m (Brent's xtol 1e-15 s)


def test_atol_scale_sets_the_absolute_tolerances():
    """atol = atol_scale · rtol · (δ, v0) per component, δ the Hertz collision overlap of two
    beads at v0: ½μv0² = (2/5)Aδ^{5/2}, μ = M/2."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": V0}],
            "run": {"t_end": T_END, "rtol": 1e-7, "atol_scale": 0.5},
        }
    )
    system = sc.build_system()
    prob = sc.problem(system)
    a = 4 / 3 / (2 * (1 - STEEL[2] ** 2) / STEEL[1]) * math.sqrt(R / 2)
    # 2/5 A δ^{5/2} = ¼ M v0²  =>  δ = (5 M v0² / (8 A))^{2/5}
    delta = (5 * sphere_mass(STEEL) * V0**2 / (8 * a)) ** 0.4
    atol = prob.kwargs["atol"]
    assert prob.kwargs["rtol"] == 1e-7
    np.testing.assert_allclose(atol[: system.nq], 0.5 * 1e-7 * delta, rtol=1e-9)
    np.testing.assert_allclose(atol[system.nq :], 0.5 * 1e-7 * V0, rtol=1e-14)
