"""Checks of what plugins hand the core, run when a system is built and before any run: a
broken plugin is named, with its distribution, instead of failing deep inside an integration.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial import cKDTree

from ..errors import GeometryWarning, PluginError
from ..physics.geometry import CONTACT_SKIN, TOUCH, Geometry, bead_pairs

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
    tree = cKDTree(g.sites)
    pairs, gaps = bead_pairs(g.sites, radii, tree, ordered=False)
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
        behind = _beads_behind(g, wall, tree)
        if behind:
            warnings.warn(
                f"{who}: wall {wall.name!r} of basin {g.basin!r} has its normal {wall.normal} "
                f"pointing out of the basin: {behind} beads lie one radius behind it and none "
                "in front, so it holds none of them (the normal must point into the basin)",
                GeometryWarning,
                stacklevel=3,
            )


def _beads_behind(g: Geometry, wall, tree: cKDTree) -> int:
    """How many beads a wall would hold with its normal flipped, if it holds none as it is:
    beads one radius (within 1e-6 R) to the skin from its line on the side its normal points
    away from, projecting onto the segment (the core's contact rule,
    granplug.physics.system._wall_contacts)."""
    p0, p1 = np.asarray(wall.start, dtype=float), np.asarray(wall.end, dtype=float)
    length = float(np.hypot(*(p1 - p0)))
    if not length > 0:
        return 0
    radii = g.bead_radii
    near = np.asarray(
        tree.query_ball_point(0.5 * (p0 + p1), 0.5 * length + 2 * float(radii.max())), dtype=int
    )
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


def check_law(law, k: float, radius: float, who: str) -> None:
    """The law's force must be dU/dδ and its stiffness dF/dδ (central differences at sample
    overlaps), for the coefficient ``k`` it gets in this system."""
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
