"""Contact forces against hand calculations of the paper's eq. (1)–(5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granplug import Geometry, Wall
from granplug.app.plugins import get_plugins
from granplug.physics.system import SystemBuilder

R = 9.025e-3
E, NU, RHO = 193e9, 0.3, 8000.0  # stainless steel 316 (paper's Table 1)
A_HAND = 4 / 3 / (2 * (1 - NU**2) / E) * math.sqrt(R * R / (2 * R))
B_HAND = 4 / 3 / (2 * (1 - NU**2) / E) * math.sqrt(R)
MASS = RHO * 4 / 3 * math.pi * R**3


def _system(sites, walls=()):
    pl = get_plugins()
    steel = pl.get("material", "steel")
    geom = Geometry("test", np.asarray(sites, dtype=float), R, list(walls))
    builder = SystemBuilder(
        geom,
        [steel] * len(sites),
        steel,
        pl.get("contact law", "hertz")(),
        pl.get("contact law", "wall-hertz")(),
    )
    return builder.build()


def test_hertz_coefficients_match_hand_values():
    pl = get_plugins()
    steel = pl.get("material", "steel")
    assert pl.get("contact law", "hertz")().coefficient(steel, R, steel, R) == pytest.approx(
        A_HAND, rel=1e-14
    )
    assert pl.get("contact law", "wall-hertz")().coefficient(steel, R, steel) == pytest.approx(
        B_HAND, rel=1e-14
    )
    # A for two steel beads of the paper: about 9.5e9 N/m^1.5
    assert 9.4e9 < A_HAND < 9.6e9


def test_pair_force_on_an_oblique_overlap():
    # two beads touching along 60 degrees; push bead 1 towards bead 0 by 1 µm along the line
    e = np.array([0.5, math.sqrt(3) / 2])
    system = _system([[0.0, 0.0], 2 * R * e])
    y = system.u0.copy()
    push = 1e-6
    y[2:4] = -push * e  # bead 1's displacement
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    acc = dy[system.nq :]
    force_on_1 = acc[2:4] * MASS
    expected = A_HAND * push**1.5 * e  # repulsive, along e, on bead 1
    # the overlap 2R - |l| loses ~log10(2R/δ) ≈ 4 digits to cancellation: 1e-9 is the honest bar
    np.testing.assert_allclose(force_on_1, expected, rtol=1e-9)
    np.testing.assert_allclose(acc[0:2] * MASS, -expected, rtol=1e-9)
    assert system.kernels.potential(y[: system.nq], system.data) == pytest.approx(
        0.4 * A_HAND * push**2.5, rel=1e-9
    )


def test_pair_force_is_zero_when_separated():
    system = _system([[0.0, 0.0], [2 * R, 0.0]])
    y = system.u0.copy()
    y[2] = 1e-7  # bead 1 moves away
    dy = np.ones_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    assert np.all(dy[system.nq :] == 0.0)


def test_wall_force_on_a_pressed_bead():
    # a bead resting on a floor wall at y = -R, normal +y; press it 2 µm into the wall
    wall = Wall("floor", (-R, -R), (R, -R), (0.0, 1.0))
    system = _system([[0.0, 0.0]], [wall])
    assert system.n_wall_contacts == 1
    y = system.u0.copy()
    y[1] = -2e-6
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    force = dy[system.nq : system.nq + 2] * MASS
    np.testing.assert_allclose(force, [0.0, B_HAND * (2e-6) ** 1.5], rtol=1e-12, atol=0)


def test_two_equal_spheres_exchange_velocities():
    """1D elastic collision of equal masses: the moving sphere stops, the other takes v."""
    import granplug

    system = _system([[-R, 0.0], [R, 0.0]])
    v = 0.4
    u0 = system.u0.copy()
    u0[system.nq + 0] = v  # bead 0 moves right into bead 1
    prob = granplug.remake(system.ode_problem((0.0, 2e-4)), u0=u0)
    sol = granplug.solve(prob, saveat=[0.0, 2e-4], rtol=1e-10, progress=False)
    vel = system.velocity(sol.u[-1])
    np.testing.assert_allclose(vel[0], [0.0, 0.0], atol=1e-6 * v)
    np.testing.assert_allclose(vel[1], [v, 0.0], atol=1e-6 * v)


def test_wall_potential_is_two_fifths_b_delta_to_the_five_halves():
    wall = Wall("floor", (-R, -R), (R, -R), (0.0, 1.0))
    system = _system([[0.0, 0.0]], [wall])
    y = system.u0.copy()
    y[0], y[1] = 3e-6, -2e-6  # along the wall changes nothing, 2 µm into it
    pe = system.kernels.potential(y[: system.nq], system.data)
    assert pe == pytest.approx(0.4 * B_HAND * (2e-6) ** 2.5, rel=1e-12)
    y[1] = 1e-7  # lifted off: no energy
    assert system.kernels.potential(y[: system.nq], system.data) == 0.0


def test_moving_wall_force_and_energy_by_hand():
    """A polycarbonate wall of mass 2 g moving along +x towards a steel bead it touches: with the
    wall moved 3 µm and the bead 1 µm the overlap is 2 µm; the bead is pushed along +x and the
    wall back by B δ^{3/2}, B mixed from both materials, and the contact stores 2/5 B δ^{5/2}."""
    pl = get_plugins()
    steel, pc = pl.get("material", "steel"), pl.get("material", "polycarbonate")
    geom = Geometry("test", np.array([[0.0, 0.0]]), R, [])
    builder = SystemBuilder(
        geom,
        [steel],
        steel,
        pl.get("contact law", "hertz")(),
        pl.get("contact law", "wall-hertz")(),
    )
    builder.add_moving_wall(0, (1.0, 0.0), 0.1, mass=2e-3, material=pc)
    system = builder.build()
    (w,) = system.moving_walls
    assert (system.nq, w.dof) == (3, 2)
    b_mixed = 4 / 3 / ((1 - NU**2) / E + (1 - 0.37**2) / 2.3e9) * math.sqrt(R)
    y = system.u0.copy()
    assert y[system.nq + w.dof] == 0.1  # the wall starts at v0 along its normal
    y[0], y[1], y[w.dof] = 1e-6, 5e-7, 3e-6
    dy = np.zeros_like(y)
    system.kernels.rhs(0.0, y, dy, system.data)
    f = b_mixed * (2e-6) ** 1.5
    acc = dy[system.nq :]
    np.testing.assert_allclose(acc[:2] * MASS, [f, 0.0], rtol=1e-12, atol=1e-12 * f)
    assert acc[w.dof] * 2e-3 == pytest.approx(-f, rel=1e-12)
    pe = system.kernels.potential(y[: system.nq], system.data)
    assert pe == pytest.approx(0.4 * b_mixed * (2e-6) ** 2.5, rel=1e-12)
    y[w.dof] = 5e-7  # the wall behind the bead's surface: no force
    system.kernels.rhs(0.0, y, dy, system.data)
    assert np.all(dy[system.nq :] == 0.0)
