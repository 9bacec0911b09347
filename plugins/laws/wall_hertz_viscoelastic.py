"""Hertz contact with Kuwabara–Kono's viscoelastic damping between a sphere and a flat wall:
F = (B δ^{3/2} + η m_i √(R_i δ) δ̇)₊, B as in ``wall-hertz`` and the bead's own mass and radius
(a wall does not move under the contact; an interior striker's moving walls take this law too).
The option ``damping`` (η, 1/(m·s)) is shared with ``hertz-viscoelastic``.
"""

from __future__ import annotations

import math

from granplug_plugins.laws.hertz_viscoelastic import (
    DAMPING,
    kuwabara_kono_damping,
    kuwabara_kono_gradient,
)
from granplug_plugins.laws.wall_hertz import WallHertz

from granplug import Material, hookimpl


class WallHertzViscoelastic(WallHertz):
    """Bead–wall Hertz law with Kuwabara–Kono damping; coefficients B_il (N/m^{3/2}) and
    c = η m_i √R_i."""

    name = "wall-hertz-viscoelastic"
    options = {"damping": DAMPING}
    damping = kuwabara_kono_damping
    damping_gradient = kuwabara_kono_gradient

    def damping_coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material):
        return self.opts["damping"] * mat_bead.sphere_mass(r_bead) * math.sqrt(r_bead)


@hookimpl
def register_contact_laws(register):
    register(WallHertzViscoelastic)
