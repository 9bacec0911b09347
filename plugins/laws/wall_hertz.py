"""Hertz contact between a sphere and a flat wall (paper eq. (4)–(5)): F = B δ^{3/2},
B = 4/3 ((1−ν_i²)/E_i + (1−ν_l²)/E_l)^{−1} R_i^{1/2}."""

from __future__ import annotations

import math

from granplug_plugins.laws.hertz import hertz_force, hertz_potential, hertz_stiffness

from granplug import Material, WallLaw, hookimpl


class WallHertz(WallLaw):
    """Bead–wall Hertz law, coefficient B_il in N/m^{3/2}."""

    name = "wall-hertz"
    force = hertz_force
    potential = hertz_potential
    stiffness = hertz_stiffness

    def coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material) -> float:
        return 4.0 / 3.0 / (mat_bead.compliance + mat_wall.compliance) * math.sqrt(r_bead)


@hookimpl
def register_contact_laws(register):
    register(WallHertz)
