"""A smooth friction law for bead–bead and bead–wall contacts: Coulomb's limit reached through a
hyperbolic tangent of the slip instead of a kink,

    f = μ |F_n| tanh(v_t / v_s),

v_t the slip of the two surfaces at the contact (m/s), F_n the contact's normal force (N), μ
the contact option ``friction`` and v_s the option ``slip_scale`` (m/s): slips much faster than
v_s slide at the Coulomb limit, slower ones feel a viscous force μ |F_n| v_t / v_s. Unlike a
kinked law, its derivatives are continuous, which Newton's iterations like.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from granplug import Material, Option, PairTangentialLaw, WallTangentialLaw
from granplug.options import non_negative

FRICTION = Option(
    float, 0.0, "friction coefficient μ of the tanh-friction laws", check=non_negative
)
SLIP_SCALE = Option(
    float,
    1e-4,
    "slip speed v_s over which the tanh-friction laws reach the Coulomb limit, m/s",
    check=lambda x: math.isfinite(x) and x > 0,
    expect="a speed > 0 (m/s)",
)


@nb.njit(cache=True, inline="always")
def tanh_force(slip, normal, mu, scale):
    return mu * abs(normal) * math.tanh(slip / scale)


@nb.njit(cache=True, inline="always")
def tanh_gradient(slip, normal, mu, scale):
    th = math.tanh(slip / scale)
    sign = 1.0 if normal >= 0.0 else -1.0
    return mu * abs(normal) * (1.0 - th * th) / scale, sign * mu * th


class _Tanh:
    """What the two laws share: options, functions, and no friction when every μ is 0."""

    options = {"friction": FRICTION, "slip_scale": SLIP_SCALE}
    force = staticmethod(tanh_force)
    force_gradient = staticmethod(tanh_gradient)

    def frictionless(self, coefficients) -> bool:
        return not np.any(coefficients[:, 0])


class TanhFriction(_Tanh, PairTangentialLaw):
    """Bead–bead tanh friction; coefficients μ and v_s."""

    name = "tanh-friction"

    def coefficients(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float):
        return self.opts["friction"], self.opts["slip_scale"]


class WallTanhFriction(_Tanh, WallTangentialLaw):
    """Bead–wall tanh friction; coefficients μ and v_s."""

    name = "wall-tanh-friction"

    def coefficients(self, mat_bead: Material, r_bead: float, mat_wall: Material):
        return self.opts["friction"], self.opts["slip_scale"]
