"""Hertz contact with Tsuji's damping, set by a coefficient of restitution, between two spheres:

    F = (A δ^{3/2} + α(e) √(m_eff A) δ^{1/4} δ̇)₊,   m_eff = m_i m_j/(m_i + m_j),

A as in ``hertz``. With this form a head-on collision of two free beads rebounds with the same
restitution e (the option ``restitution``) at every impact speed; α(e) is computed from the
collision itself (granplug_plugins.laws.rebound, with the force clipped at zero as in the
kernels), not from Tsuji's curve fit, so the rebound has exactly the e asked for. e = 1 is the
elastic ``hertz`` law.
"""

from __future__ import annotations

import math

import numba as nb
from granplug_plugins.laws import rebound
from granplug_plugins.laws.hertz import Hertz
from granplug_plugins.laws.hertz_viscoelastic import reduced

from granplug import Material, Option, hookimpl

RESTITUTION = Option(
    float,
    1.0,
    "coefficient of restitution e of the hertz-restitution laws' binary collisions (1: elastic)",
    check=lambda e: 0.0 < e <= 1.0,
    expect="a coefficient of restitution in (0, 1]",
)


@nb.njit(cache=True, inline="always")
def tsuji_damping(delta, rate, k, c):
    return c * math.sqrt(math.sqrt(delta)) * rate


@nb.njit(cache=True, inline="always")
def tsuji_gradient(delta, rate, k, c):
    quarter = math.sqrt(math.sqrt(delta))
    return 0.25 * c * rate / (quarter * quarter * quarter), c * quarter


class _Restitution:
    """α(e) of the ``restitution`` option, computed once per value (about 0.2 s)."""

    options = {"restitution": RESTITUTION}
    # static, as ContactLaw makes its subclasses' own functions (this mixin is none)
    damping = staticmethod(tsuji_damping)
    damping_gradient = staticmethod(tsuji_gradient)

    def __init__(self, **options):
        super().__init__(**options)
        self.alpha = rebound.beta_for(self.opts["restitution"], 0.25)


class HertzRestitution(_Restitution, Hertz):
    """Bead–bead Hertz law with Tsuji's damping; coefficients A_ij (N/m^{3/2}) and
    c = α(e) √(m_eff A_ij)."""

    name = "hertz-restitution"

    def damping_coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float):
        k = self.coefficient(mat_i, r_i, mat_j, r_j)
        return self.alpha * math.sqrt(reduced(mat_i.sphere_mass(r_i), mat_j.sphere_mass(r_j)) * k)


@hookimpl
def register_contact_laws(register):
    register(HertzRestitution)
