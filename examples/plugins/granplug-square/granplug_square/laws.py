"""A Hertz-like power law of exponent α (the Hertz-like chains of Kekić and Van Gorder).

On an overlap δ > 0 (m) with coefficient k (N/m^α):

- force F = k δ^α (N),
- potential U = k δ^(α+1)/(α+1) (J), so that F = dU/dδ,
- stiffness dF/dδ = α k δ^(α−1) (N/m).

The coefficients are Hertz's: A_ij between beads, B_il between a bead and a wall, so α = 1.5
gives granplug's ``hertz`` and ``wall-hertz`` laws and α = 1 a linear spring of stiffness k.
The exponent is the contact option ``alpha``, shared by both laws.
"""

from __future__ import annotations

import math
from functools import cache

import numba as nb
from granplug import Material, Option, PairLaw, WallLaw

ALPHA = Option(
    float,
    1.5,
    "exponent α of the power law F = k δ^α (1.5: Hertz, 1: linear)",
    check=lambda a: math.isfinite(a) and a >= 1.0,
    expect="an exponent α ≥ 1 (below 1, dF/dδ is infinite at first contact)",
)


@cache
def power_functions(alpha: float) -> tuple:
    """The numba-compiled ``(force, potential, stiffness)`` of exponent ``alpha``, functions of
    ``(delta, k)`` with delta in m and k in N/m^α, returning N, J and N/m.

    Built once per distinct ``alpha`` and then reused: granplug compiles one right-hand side
    per set of law functions (its kernel cache is keyed on these function objects), so every
    law instance with the same exponent shares one compiled kernel.
    """
    alpha = float(alpha)
    if alpha == 1.5:
        # Hertz's own expressions: δ**1.5 and δ·√δ differ in the last bit, and the adaptive
        # integrator amplifies that to about 1e-9 over a run; these make α = 1.5 reproduce
        # the hertz law to the last bit
        @nb.njit(inline="always")
        def force(delta, k):
            return k * delta * math.sqrt(delta)

        @nb.njit(inline="always")
        def potential(delta, k):
            return 0.4 * k * delta * delta * math.sqrt(delta)

        @nb.njit(inline="always")
        def stiffness(delta, k):
            return 1.5 * k * math.sqrt(delta)

        return force, potential, stiffness

    alpha1 = alpha + 1.0
    alpha_m1 = alpha - 1.0

    @nb.njit(inline="always")
    def force(delta, k):
        return k * delta**alpha

    @nb.njit(inline="always")
    def potential(delta, k):
        return k * delta**alpha1 / alpha1

    @nb.njit(inline="always")
    def stiffness(delta, k):
        return alpha * k * delta**alpha_m1

    return force, potential, stiffness


def hertz_coefficient(compliance: float, radius: float) -> float:
    """4/3 · radius^{1/2} / compliance: Hertz's contact coefficient for a summed compliance
    (1−ν_i²)/E_i + (1−ν_j²)/E_j in 1/Pa and an effective radius in m, in N/m^{3/2}."""
    return 4.0 / 3.0 / compliance * math.sqrt(radius)


class _PowerFunctions:
    """Builds the law's functions from its ``alpha`` option (granplug's pattern for laws whose
    functions depend on options: set them on the instance in ``__init__``)."""

    options = {"alpha": ALPHA}

    def __init__(self, **options):
        super().__init__(**options)
        self.alpha = self.opts["alpha"]
        self.force, self.potential, self.stiffness = power_functions(self.alpha)


class Power(_PowerFunctions, PairLaw):
    """Bead–bead power law F = A_ij δ^α, A_ij = 4/3 ((1−ν_i²)/E_i + (1−ν_j²)/E_j)^{−1}
    (R_i R_j/(R_i+R_j))^{1/2} as in Hertz's law (units N/m^α when α ≠ 3/2)."""

    name = "power"

    def coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float) -> float:
        return hertz_coefficient(mat_i.compliance + mat_j.compliance, r_i * r_j / (r_i + r_j))


class WallPower(_PowerFunctions, WallLaw):
    """Bead–wall power law F = B_il δ^α, B_il = 4/3 ((1−ν_i²)/E_i + (1−ν_l²)/E_l)^{−1} R_i^{1/2}
    as in the wall-Hertz law (units N/m^α when α ≠ 3/2)."""

    name = "wall-power"

    def coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material) -> float:
        return hertz_coefficient(mat_bead.compliance + mat_wall.compliance, r_bead)
