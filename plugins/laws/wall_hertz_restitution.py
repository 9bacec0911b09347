"""Hertz contact with Tsuji's damping between a sphere and a flat wall:
F = (B δ^{3/2} + α(e) √(m_i B) δ^{1/4} δ̇)₊, B as in ``wall-hertz``, m_i the bead's own mass: a
bead hitting a wall head-on rebounds with restitution e (the option ``restitution``, shared with
``hertz-restitution``) at every speed.
"""

from __future__ import annotations

import math

from granplug_plugins.laws.hertz_restitution import _Restitution
from granplug_plugins.laws.wall_hertz import WallHertz

from granplug import Material, hookimpl


class WallHertzRestitution(_Restitution, WallHertz):
    """Bead–wall Hertz law with Tsuji's damping; coefficients B_il (N/m^{3/2}) and
    c = α(e) √(m_i B_il)."""

    name = "wall-hertz-restitution"

    def damping_coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material):
        k = self.coefficient(mat_bead, r_bead, mat_wall)
        return self.alpha * math.sqrt(mat_bead.sphere_mass(r_bead) * k)


@hookimpl
def register_contact_laws(register):
    register(WallHertzRestitution)
