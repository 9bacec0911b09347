"""Hertz contact with Kuwabara–Kono's viscoelastic damping between two spheres:

    F = (A δ^{3/2} + η m_eff √(R_eff δ) δ̇)₊,   m_eff = m_i m_j/(m_i + m_j),
    R_eff = R_i R_j/(R_i + R_j),

A as in ``hertz``; η (the option ``damping``, 1/(m·s)) is LAMMPS GRANULAR's η_n0 of
``hertz/material … damping viscoelastic`` with ``limit_damping`` (docs/model.md gives the
mapping). Per contact, the dissipative coefficient is c = η m_eff √R_eff and the dissipative
force c √δ δ̇. At small damping, 1 − e grows as v^{1/5} with the impact speed v.
"""

from __future__ import annotations

import math

import numba as nb
from granplug_plugins.laws import rebound
from granplug_plugins.laws.hertz import Hertz

from granplug import Material, Option, hookimpl
from granplug.options import non_negative

DAMPING = Option(
    float,
    0.0,
    "Kuwabara–Kono damping η of the hertz-viscoelastic laws, 1/(m·s) (LAMMPS's η_n0; 0: elastic)",
    check=non_negative,
    expect="a damping ≥ 0 (1/(m·s))",
)


@nb.njit(cache=True, inline="always")
def kuwabara_kono_damping(delta, rate, k, c):
    return c * math.sqrt(delta) * rate


@nb.njit(cache=True, inline="always")
def kuwabara_kono_gradient(delta, rate, k, c):
    root = math.sqrt(delta)
    return 0.5 * c * rate / root, c * root


def reduced(a: float, b: float) -> float:
    """a b / (a + b): the reduced mass or radius of two bodies."""
    return a * b / (a + b)


class HertzViscoelastic(Hertz):
    """Bead–bead Hertz law with Kuwabara–Kono damping; coefficients A_ij (N/m^{3/2}) and
    c = η m_eff √R_eff (kg/(s·m^{1/2}))."""

    name = "hertz-viscoelastic"
    options = {"damping": DAMPING}
    damping = kuwabara_kono_damping
    damping_gradient = kuwabara_kono_gradient

    def damping_coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float):
        mass = reduced(mat_i.sphere_mass(r_i), mat_j.sphere_mass(r_j))
        return self.opts["damping"] * mass * math.sqrt(reduced(r_i, r_j))


def damping_for_restitution(e: float, v: float, material: Material, radius: float) -> float:
    """The damping η (1/(m·s)) with which two equal beads of ``material`` and ``radius`` (m)
    colliding head-on at relative speed ``v`` (m/s) rebound with restitution ``e``."""
    law = Hertz()
    k = law.coefficient(material, radius, material, radius)
    mu = 0.5 * material.sphere_mass(radius)
    # β = c s^{1/4}/√(μk) and c = η μ √(R/2)
    beta = rebound.beta_for(e, 0.5)
    return beta * math.sqrt(mu * k) / rebound.scale(mu, k, v) ** 0.25 / mu / math.sqrt(radius / 2)


@hookimpl
def register_contact_laws(register):
    register(HertzViscoelastic)
