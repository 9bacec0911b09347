"""Coulomb friction between two spheres, regularised by a viscous slip law with no history:

    f = sign(v_t) · min(μ |F_n|, γ_t |v_t|),   γ_t = γ m_eff,

v_t the slip of the contact's surfaces (spins included), F_n its normal force, μ the option
``friction`` and γ the option ``slip_damping`` (1/s): a slip slower than μ F_n/γ_t is damped
viscously, a faster one slides at the Coulomb limit. This is the form of LAMMPS GRANULAR's
``tangential linear_nohistory`` (docs/model.md gives the mapping).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from granplug import Material, Option, PairTangentialLaw, hookimpl
from granplug.options import non_negative

FRICTION = Option(
    float,
    0.0,
    "Coulomb friction coefficient μ of the coulomb laws (0: frictionless)",
    check=non_negative,
    expect="a friction coefficient ≥ 0",
)
SLIP_DAMPING = Option(
    float,
    1.0e6,
    "γ of the coulomb laws' viscous regularisation γ_t = γ m_eff, 1/s: slips slower than "
    "μ F_n/γ_t are damped out within about 1/γ",
    check=lambda x: math.isfinite(x) and x > 0,
    expect="a rate > 0 (1/s)",
)


@nb.njit(cache=True, inline="always")
def coulomb_force(slip, normal, mu, gamma):
    viscous = gamma * abs(slip)
    limit = mu * abs(normal)
    f = viscous if viscous < limit else limit
    return f if slip >= 0.0 else -f


@nb.njit(cache=True, inline="always")
def coulomb_gradient(slip, normal, mu, gamma):
    if gamma * abs(slip) < mu * abs(normal):
        return gamma, 0.0
    sign = 1.0 if slip >= 0.0 else -1.0
    return 0.0, sign * mu * (1.0 if normal >= 0.0 else -1.0)


class CoulombFunctions:
    """What ``coulomb`` and ``wall-coulomb`` share: their options, their functions, and no
    friction at all when every μ is 0 (whatever γ_t)."""

    options = {"friction": FRICTION, "slip_damping": SLIP_DAMPING}
    # static, as TangentialLaw makes its subclasses' own functions (this mixin is none)
    force = staticmethod(coulomb_force)
    force_gradient = staticmethod(coulomb_gradient)

    def frictionless(self, coefficients) -> bool:
        return not np.any(coefficients[:, 0])


class Coulomb(CoulombFunctions, PairTangentialLaw):
    """Bead–bead regularised Coulomb friction; coefficients μ and γ_t = γ m_eff (kg/s)."""

    name = "coulomb"

    def coefficients(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float):
        m_i, m_j = mat_i.sphere_mass(r_i), mat_j.sphere_mass(r_j)
        return self.opts["friction"], self.opts["slip_damping"] * m_i * m_j / (m_i + m_j)


@hookimpl
def register_tangential_laws(register):
    register(Coulomb)
