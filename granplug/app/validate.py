"""Checks of what plugins hand the core, run when a system is built and before any run: a
broken plugin is named, with its distribution, instead of failing deep inside an integration.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import GeometryWarning, PluginError
from ..physics.geometry import CONTACT_SKIN, TOUCH, Geometry, bead_pairs, contact_reach
from ..physics.neighbours import NeighbourGrid

_SAMPLE_OVERLAPS = (1e-7, 1e-6, 1e-5, 1e-4)  # × the bead radius


def check_geometry(g: Geometry, who: str) -> None:
    """Beads that overlap (centres closer than the sum of their radii), beads with no other
    bead within the contact skin, radii that are not finite and positive, and wall normals
    that are not unit vectors are errors of the basin plugin ``who`` ("plugin 'x'
    (distribution 'y')"); a wall whose normal points out of the basin is a
    :class:`GeometryWarning`."""
    if g.n_beads == 0:
        raise PluginError(f"{who}: basin {g.basin!r} has no beads")
    if not (np.isfinite(g.radius) and g.radius > 0):
        raise PluginError(f"{who}: basin {g.basin!r} has bead radius {g.radius!r}")
    sites = np.asarray(g.sites, dtype=float)
    if sites.shape != (g.n_beads, 2) or not np.all(np.isfinite(sites)):
        bad = np.nonzero(~np.all(np.isfinite(sites.reshape(-1, 2)), axis=1))[0]
        raise PluginError(
            f"{who}: basin {g.basin!r} gives sites of shape {sites.shape}"
            + (f", {len(bad)} of them not finite, e.g. bead {bad[0]}" if len(bad) else "")
            + f": expected finite (x, y) in m for each of its {g.n_beads} beads"
        )
    if g.radii is not None:
        radii = np.asarray(g.radii)
        if radii.shape != (g.n_beads,):
            raise PluginError(
                f"{who}: basin {g.basin!r} gives radii of shape {radii.shape} for "
                f"{g.n_beads} beads: expected one radius per bead, ({g.n_beads},)"
            )
        bad = np.nonzero(~(np.isfinite(radii) & (radii > 0)))[0]
        if len(bad):
            raise PluginError(
                f"{who}: basin {g.basin!r} has {len(bad)} beads whose radius is not a finite "
                f"number > 0, e.g. bead {bad[0]} of radius {radii[bad[0]]!r} m"
            )
    radii = g.bead_radii
    grid = NeighbourGrid(g.sites, contact_reach(radii))
    pairs, gaps = bead_pairs(g.sites, radii, grid, ordered=False)
    reach = radii[pairs[:, 0]] + radii[pairs[:, 1]]
    close = np.nonzero(gaps < -TOUCH * reach)[0]
    if len(close):
        first = close[np.lexsort((pairs[close, 1], pairs[close, 0]))[0]]  # in index order
        i, j = pairs[first]
        d = float(np.hypot(*(g.sites[i] - g.sites[j])))
        raise PluginError(
            f"{who}: basin {g.basin!r} has overlapping beads: {len(close)} pairs "
            f"closer than the sum of their radii, e.g. beads {i} and {j} at {d:.6g} m "
            f"(R_i + R_j = {reach[first]:.6g} m)"
        )
    if g.n_beads > 1:
        count = np.bincount(pairs.ravel(), minlength=g.n_beads)
        alone = np.nonzero(count == 0)[0]
        if len(alone):
            raise PluginError(
                f"{who}: basin {g.basin!r} has {len(alone)} beads touching no "
                f"other bead, nor nearer one than the contact skin ({CONTACT_SKIN:g} × the "
                f"smaller radius), e.g. bead {alone[0]} at {g.sites[alone[0]]} m"
            )
    for wall in g.walls:
        n = float(np.hypot(*wall.normal))
        if abs(n - 1.0) > 1e-9:
            raise PluginError(
                f"{who}: wall {wall.name!r} of basin {g.basin!r} has a normal "
                f"{wall.normal} of length {n:.6g}, not a unit vector"
            )
        behind = _beads_behind(g, wall, grid)
        if behind:
            warnings.warn(
                f"{who}: wall {wall.name!r} of basin {g.basin!r} has its normal {wall.normal} "
                f"pointing out of the basin: {behind} beads lie one radius behind it and none "
                "in front, so it holds none of them (the normal must point into the basin)",
                GeometryWarning,
                stacklevel=3,
            )


def _beads_behind(g: Geometry, wall, grid: NeighbourGrid) -> int:
    """How many beads a wall would hold with its normal flipped, if it holds none as it is:
    beads one radius (within 1e-6 R) to the skin from its line on the side its normal points
    away from, projecting onto the segment (the core's contact rule,
    granplug.physics.system._wall_contacts)."""
    p0, p1 = np.asarray(wall.start, dtype=float), np.asarray(wall.end, dtype=float)
    length = float(np.hypot(*(p1 - p0)))
    if not length > 0:
        return 0
    radii = g.bead_radii
    near = grid.ball(0.5 * (p0 + p1), 0.5 * length + 2 * float(radii.max()))
    r = radii[near]
    tol = TOUCH * r
    rel = g.sites[near] - p0
    dist = rel @ np.asarray(wall.normal, dtype=float)
    along = rel @ ((p1 - p0) / length)
    on = (along > -tol) & (along < length + tol)

    def held(d: np.ndarray) -> np.ndarray:
        return on & (d - r > -tol) & (d - r < CONTACT_SKIN * r + tol)

    if np.any(held(dist)):
        return 0
    return int(np.count_nonzero(held(-dist)))


_SAMPLE_RATES = (1e-3, 1e-1, 1.0)  # m/s, either sign


def check_law(law, k: float, radius: float, who: str, c: float = 0.0) -> None:
    """The law's force must be dU/dδ and its stiffness dF/dδ (central differences at sample
    overlaps), for the coefficient ``k`` it gets in this system; a dissipative law's damping
    (with coefficient ``c``) must do negative work (damping · δ̇ ≥ 0) and its gradient must
    be the damping's derivatives in δ and δ̇."""
    _check_elastic(law, k, radius, who)
    if law.dissipative and c != 0.0:
        _check_damping(law, k, c, radius, who)


def _differs(a: float, b: float) -> bool:
    return not np.isfinite(a) or abs(a - b) > 1e-5 * max(abs(a), abs(b), 1e-300)


def _check_damping(law, k: float, c: float, radius: float, who: str) -> None:
    damping, gradient = law.damping_functions()
    for frac in _SAMPLE_OVERLAPS:
        d = frac * radius
        h = 1e-4 * d
        for speed in _SAMPLE_RATES:
            for rate in (speed, -speed):
                fd = float(damping(d, rate, k, c))
                gd, gr = (float(x) for x in gradient(d, rate, k, c))
                at = f"at overlap {d:.3g} m and rate {rate:.3g} m/s"
                if not np.isfinite(fd) or fd * rate < 0.0:
                    raise PluginError(
                        f"{who}: contact law {law.name!r}: its damping {fd:.6g} N {at} does "
                        "positive work (damping · rate < 0): a dissipative force opposes the "
                        "overlap's rate"
                    )
                dd = (float(damping(d + h, rate, k, c)) - float(damping(d - h, rate, k, c))) / (
                    2 * h
                )
                hr = 1e-4 * abs(rate)
                dr = (float(damping(d, rate + hr, k, c)) - float(damping(d, rate - hr, k, c))) / (
                    2 * hr
                )
                for name, got, want in (("δ", gd, dd), ("δ̇", gr, dr)):
                    if _differs(got, want):
                        raise PluginError(
                            f"{who}: contact law {law.name!r}: its damping gradient's "
                            f"∂/∂{name} {got:.6g} {at} is not the derivative of its damping "
                            f"({want:.6g})"
                        )


def _check_elastic(law, k: float, radius: float, who: str) -> None:
    force, potential, stiffness = law.functions()
    for frac in _SAMPLE_OVERLAPS:
        d = frac * radius
        h = 1e-4 * d
        f = float(force(d, k))
        du = (float(potential(d + h, k)) - float(potential(d - h, k))) / (2 * h)
        df = (float(force(d + h, k)) - float(force(d - h, k))) / (2 * h)
        s = float(stiffness(d, k))
        if not np.isfinite(f) or abs(f - du) > 1e-5 * max(abs(f), abs(du), 1e-300):
            raise PluginError(
                f"{who}: contact law {law.name!r}: its force {f:.6g} N at overlap "
                f"{d:.3g} m is not the derivative of its potential ({du:.6g} N)"
            )
        if not np.isfinite(s) or abs(s - df) > 1e-5 * max(abs(s), abs(df), 1e-300):
            raise PluginError(
                f"{who}: contact law {law.name!r}: its stiffness {s:.6g} N/m at "
                f"overlap {d:.3g} m is not the derivative of its force "
                f"({df:.6g} N/m)"
            )


_SAMPLE_SLIPS = (1e-6, 1e-3, 1e-1, 1.0)  # m/s, either sign
_SAMPLE_LOADS = (1e-3, 1.0, 1e2)  # N


def check_tangential_law(law, coefficients: tuple, who: str) -> None:
    """A tangential law's force must oppose the slip (force · slip ≥ 0) and its gradient be
    the force's derivatives in slip and normal force (central differences at sample slips and
    loads, away from where the law switches regime), for the ``coefficients`` it gets."""
    force, gradient = law.functions()
    a, b = coefficients
    for speed in _SAMPLE_SLIPS:
        for slip in (speed, -speed):
            for load in _SAMPLE_LOADS:
                f = float(force(slip, load, a, b))
                at = f"at slip {slip:.3g} m/s and load {load:.3g} N"
                if not np.isfinite(f) or f * slip < 0.0:
                    raise PluginError(
                        f"{who}: tangential law {law.name!r}: its force {f:.6g} N {at} does not "
                        "oppose the slip (force · slip < 0)"
                    )
                gs, gn = (float(x) for x in gradient(slip, load, a, b))
                hs, hn = 1e-6 * abs(slip), 1e-6 * load
                ds = (float(force(slip + hs, load, a, b)) - float(force(slip - hs, load, a, b))) / (
                    2 * hs
                )
                dn = (float(force(slip, load + hn, a, b)) - float(force(slip, load - hn, a, b))) / (
                    2 * hn
                )
                one_sided = (
                    float(force(slip + hs, load, a, b)) - f,
                    f - float(force(slip - hs, load, a, b)),
                )
                if abs(one_sided[0] - one_sided[1]) > 1e-3 * max(abs(one_sided[0]), 1e-300):
                    continue  # at a switch of regime: no derivative to check
                for name, got, want in (("slip", gs, ds), ("normal force", gn, dn)):
                    if _differs(got, want) and abs(got - want) > 1e-9 * max(abs(f) / speed, 1.0):
                        raise PluginError(
                            f"{who}: tangential law {law.name!r}: its force gradient's "
                            f"∂/∂{name} {got:.6g} {at} is not the derivative of its force "
                            f"({want:.6g})"
                        )
