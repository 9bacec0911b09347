"""Hertz contact between two spheres (paper eq. (1)–(3)): F = A δ^{3/2}, U = (2/5) A δ^{5/2},
A = 4/3 ((1−ν_i²)/E_i + (1−ν_j²)/E_j)^{−1} (R_i R_j/(R_i+R_j))^{1/2}."""

from __future__ import annotations

import math

import numba as nb

from granplug import Material, PairLaw, hookimpl


@nb.njit(cache=True, inline="always")
def hertz_force(delta, k):
    return k * delta * math.sqrt(delta)


@nb.njit(cache=True, inline="always")
def hertz_potential(delta, k):
    return 0.4 * k * delta * delta * math.sqrt(delta)


@nb.njit(cache=True, inline="always")
def hertz_stiffness(delta, k):
    return 1.5 * k * math.sqrt(delta)


class Hertz(PairLaw):
    """Bead–bead Hertz law, coefficient A_ij in N/m^{3/2}."""

    name = "hertz"
    force = hertz_force
    potential = hertz_potential
    stiffness = hertz_stiffness

    def coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float) -> float:
        reduced_radius = r_i * r_j / (r_i + r_j)
        return 4.0 / 3.0 / (mat_i.compliance + mat_j.compliance) * math.sqrt(reduced_radius)


@hookimpl
def register_contact_laws(register):
    register(Hertz)
