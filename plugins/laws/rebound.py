"""The rebound of a Hertzian contact with a dissipative force of the form c δ^p δ̇, in
dimensionless form: what the dissipative laws' restitution coefficients come from.

A collision of reduced mass μ, elastic coefficient k (F = k δ^{3/2}) and dissipative force
c δ^p δ̇ at impact speed v scales, with δ = s X, t = τ T, s = (μ v²/k)^{2/5} and τ = s/v, to

    X'' = −(X^{3/2} + β X^p X')₊,   X(0) = 0, X'(0) = 1,   β = c s^{p − 1/4} / √(μ k),

whose rebound speed −X' when the contact lets go is the coefficient of restitution e(β). The
force is clipped at zero, as in granplug's kernels: once it would pull, the beads separate and
fly apart at constant speed. For p = 1/4 (Tsuji's form) β does not depend on v, so e is the
same at every speed; for p = 1/2 (Kuwabara–Kono's) β grows as v^{1/5}.
"""

from __future__ import annotations

import math
from functools import cache

from granplug.physics.roots import brentq


@cache
def restitution(beta: float, p: float) -> float:
    """e(β) of the dimensionless rebound above (β ≥ 0, exponent p of the dissipative force),
    from DOP853 at rtol 1e-12 stopped where the force vanishes."""
    from scipy.integrate import solve_ivp  # here: a run with no such law imports no scipy

    if beta == 0.0:
        return 1.0

    def rhs(t, y):
        x, v = max(y[0], 0.0), y[1]
        return (v, -max(x**1.5 + beta * x**p * v, 0.0))

    def lets_go(t, y):  # the force's sign (divided by X^p > 0) once moving apart
        x = max(y[0], 0.0)
        return x ** (1.5 - p) + beta * y[1] if y[1] < 0.0 else 1.0

    def apart(t, y):
        return y[0]

    lets_go.terminal = apart.terminal = True
    lets_go.direction = apart.direction = -1
    sol = solve_ivp(
        rhs, (0.0, 100.0), (0.0, 1.0), method="DOP853", rtol=1e-12, atol=1e-14,
        events=(lets_go, apart),
    )  # fmt: skip
    if sol.status != 1:
        raise RuntimeError(f"the rebound of β = {beta} did not end within 100 time units")
    return float(-sol.y_events[0][0][1] if len(sol.t_events[0]) else -sol.y_events[1][0][1])


@cache
def beta_for(e: float, p: float) -> float:
    """The β whose rebound has restitution ``e`` (0 < e ≤ 1), to 1e-12."""
    if not 0.0 < e <= 1.0:
        raise ValueError(f"a coefficient of restitution is in (0, 1], not {e}")
    if e == 1.0:
        return 0.0
    hi = 0.1
    while restitution(hi, p) > e:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError(f"no damping gives a restitution as small as {e}")
    return brentq(lambda b: restitution(b, p) - e, 0.0, hi, xtol=1e-13, rtol=1e-12)


def scale(mu: float, k: float, v: float) -> float:
    """s = (μ v²/k)^{2/5}: the overlap scale of an impact at speed v, m."""
    return (mu * v * v / k) ** 0.4


def beta(c: float, p: float, mu: float, k: float, v: float) -> float:
    """β of a contact of dissipative coefficient c, reduced mass μ (kg) and elastic
    coefficient k (N/m^{3/2}) struck at v (m/s)."""
    return c * scale(mu, k, v) ** (p - 0.25) / math.sqrt(mu * k)
