"""Coulomb friction between a sphere and a wall, regularised as ``coulomb``: f = sign(v_t) ·
min(μ |F_n|, γ m_i |v_t|) with the bead's own mass; the options ``friction`` and
``slip_damping`` are shared with ``coulomb``. For fixed and moving walls (which do not turn)."""

from __future__ import annotations

from granplug_plugins.laws.coulomb import CoulombFunctions

from granplug import Material, WallTangentialLaw, hookimpl


class WallCoulomb(CoulombFunctions, WallTangentialLaw):
    """Bead–wall regularised Coulomb friction; coefficients μ and γ_t = γ m_i (kg/s)."""

    name = "wall-coulomb"

    def coefficients(self, mat_bead: Material, r_bead: float, mat_wall: Material):
        return self.opts["friction"], self.opts["slip_damping"] * mat_bead.sphere_mass(r_bead)


@hookimpl
def register_tangential_laws(register):
    register(WallCoulomb)
