"""A dissipative contact law: Hertz's elastic force plus a linear dashpot, for bead–bead and
bead–wall contacts (LAMMPS GRANULAR calls this damping ``mass_velocity``).

On an overlap δ > 0 (m) closing at δ̇ (m/s), with the reduced mass m_eff of the two beads (a
bead's own mass against a wall):

- elastic force F_el = k δ^{3/2}, k Hertz's coefficient (N/m^{3/2}), stored energy 2/5 k δ^{5/2};
- dissipative force D = c δ̇ with c = γ m_eff (kg/s), γ the contact option ``dashpot`` (1/s).

granplug adds the two, clips the sum at zero and integrates the work D does, so the energy
ledger of a run with this law closes.
"""

from __future__ import annotations

import math

import numba as nb
from granplug import Material, Option, PairLaw, WallLaw
from granplug.options import non_negative

DASHPOT = Option(
    float,
    0.0,
    "linear dashpot γ of the hertz-dashpot laws: damping force γ m_eff δ̇, 1/s",
    check=non_negative,
    expect="a rate ≥ 0 (1/s)",
)


@nb.njit(cache=True, inline="always")
def hertz_force(delta, k):
    return k * delta * math.sqrt(delta)


@nb.njit(cache=True, inline="always")
def hertz_potential(delta, k):
    return 0.4 * k * delta * delta * math.sqrt(delta)


@nb.njit(cache=True, inline="always")
def hertz_stiffness(delta, k):
    return 1.5 * k * math.sqrt(delta)


@nb.njit(cache=True, inline="always")
def dashpot_force(delta, rate, k, c):
    return c * rate


@nb.njit(cache=True, inline="always")
def dashpot_gradient(delta, rate, k, c):
    return 0.0, c


def hertz_coefficient(compliance: float, radius: float) -> float:
    """4/3 radius^{1/2} / compliance, N/m^{3/2}: Hertz's coefficient for a summed compliance
    (1/Pa) and an effective radius (m)."""
    return 4.0 / 3.0 / compliance * math.sqrt(radius)


class _HertzDashpot:
    """What the two laws share: the option and the functions (static, as granplug makes a
    law's own functions; this mixin is not a law)."""

    options = {"dashpot": DASHPOT}
    force = staticmethod(hertz_force)
    potential = staticmethod(hertz_potential)
    stiffness = staticmethod(hertz_stiffness)
    damping = staticmethod(dashpot_force)
    damping_gradient = staticmethod(dashpot_gradient)


class HertzDashpot(_HertzDashpot, PairLaw):
    """Bead–bead Hertz law with a linear dashpot: coefficients Hertz's A_ij and c = γ m_eff."""

    name = "hertz-dashpot"

    def coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float) -> float:
        return hertz_coefficient(mat_i.compliance + mat_j.compliance, r_i * r_j / (r_i + r_j))

    def damping_coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float):
        m_i, m_j = mat_i.sphere_mass(r_i), mat_j.sphere_mass(r_j)
        return self.opts["dashpot"] * m_i * m_j / (m_i + m_j)


class WallHertzDashpot(_HertzDashpot, WallLaw):
    """Bead–wall Hertz law with a linear dashpot: coefficients B_il and c = γ m_i."""

    name = "wall-hertz-dashpot"

    def coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material) -> float:
        return hertz_coefficient(mat_bead.compliance + mat_wall.compliance, r_bead)

    def damping_coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material):
        return self.opts["dashpot"] * mat_bead.sphere_mass(r_bead)
