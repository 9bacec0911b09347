"""What a basin plugin produces: bead sites (and, optionally, each bead's own radius), flat
walls, and named edges and corners; and which beads are potential contacts.

Coordinates are in metres, x to the right and y up, with the origin at the basin's centroid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..errors import ScenarioError
from ..options import Option, positive, resolve_options
from .neighbours import NeighbourGrid

SQRT3 = math.sqrt(3.0)

TOUCH = 1e-6
"""Two beads touch when their surface gap is within ``TOUCH`` × (R_i + R_j) of zero, and a bead
touches a wall when its centre is within ``TOUCH`` × R_i of one radius from the wall's line:
the slack of sites computed in floating point."""

CONTACT_SKIN = 0.5
"""A pair of beads is a potential contact when its surface gap is at most ``CONTACT_SKIN`` ×
the smaller radius (plus the touching slack), and a bead and a wall when the gap between them is
at most ``CONTACT_SKIN`` × the bead's radius. The contacts are found once, at t = 0, and the
crystal never rearranges, so a gapped neighbour (a smaller bead on its lattice site) must be in
the list to close its gap when the wave comes. Half the smaller radius holds every lattice
neighbour of a radius spread up to 0.2 (gaps up to 2 × 0.2 R against a skin of 0.5 × 0.8 R)
and keeps out the next lattice sites (gaps from 2√3R − 2R = 1.46R; on a square lattice the
diagonal, 0.83R)."""


@dataclass(frozen=True)
class Wall:
    """A flat wall segment from ``start`` to ``end`` (m) whose unit ``normal`` points into the
    basin. A bead touches it when its centre is one radius from the segment's line and projects
    onto the segment."""

    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    normal: tuple[float, float]


@dataclass(frozen=True)
class Edge:
    """A straight row of boundary beads: ``beads`` ordered along the edge (indices into the
    sites), ``normal`` the edge's inward unit normal."""

    beads: tuple[int, ...]
    normal: tuple[float, float]

    @property
    def middle(self) -> int:
        """The middle bead (for an even count, the one just before the middle)."""
        return self.beads[(len(self.beads) - 1) // 2]


@dataclass(frozen=True)
class Corner:
    """A corner bead and the inward unit bisector of the two edges meeting there."""

    bead: int
    direction: tuple[float, float]


@dataclass
class Geometry:
    """Bead sites (N, 2) in m, the basin's nominal bead ``radius`` (m: the lattice's, whose rows
    the front speed counts), walls, named edges and corners, and ``radii``: each bead's own
    radius, (N,) m, or None when every bead has ``radius``."""

    basin: str
    sites: np.ndarray
    radius: float
    walls: list[Wall]
    edges: dict[str, Edge] = field(default_factory=dict)
    corners: dict[str, Corner] = field(default_factory=dict)
    radii: np.ndarray | None = None

    @property
    def n_beads(self) -> int:
        return len(self.sites)

    def __repr__(self) -> str:
        """One line: basin, bead count and radius, walls, edge and corner names, never the
        sites themselves."""
        size = f"radius={self.radius:.6g} m"
        if self.radii is not None:
            r = self.bead_radii
            size += f", radii {r.min():.6g} to {r.max():.6g} m"
        parts = [repr(self.basin), f"{self.n_beads} beads", size, f"{len(self.walls)} walls"]
        for what, names in (("edges", self.edges), ("corners", self.corners)):
            if names:
                listed = ", ".join(list(names)[:8]) + (", ..." if len(names) > 8 else "")
                parts.append(f"{what} {listed}")
        return f"Geometry({'; '.join(parts)})"

    @property
    def bead_radii(self) -> np.ndarray:
        """(N,) radius of every bead, m: ``radii``, or ``radius`` for each bead if None."""
        if self.radii is None:
            return np.full(self.n_beads, float(self.radius))
        return np.asarray(self.radii, dtype=float).reshape(-1)

    def neighbours(self, bead: int) -> np.ndarray:
        """The beads that are potential contacts of ``bead`` (surface gap within the skin,
        :data:`CONTACT_SKIN`), in index order."""
        radii = self.bead_radii
        gap = np.hypot(*(self.sites - self.sites[bead]).T) - radii - radii[bead]
        near = gap <= CONTACT_SKIN * np.minimum(radii, radii[bead]) + TOUCH * (radii + radii[bead])
        near[bead] = False
        return np.nonzero(near)[0]

    def edge(self, name: str, *, key: str = "edge") -> Edge:
        """The edge called ``name``; an unknown name lists this basin's edges."""
        try:
            return self.edges[name]
        except KeyError:
            raise ScenarioError(
                f"the {self.basin} basin has no edge {name!r}; its edges are: "
                f"{', '.join(self.edges) or '(none)'}",
                key=key,
            ) from None

    def corner(self, name: str, *, key: str = "corner") -> Corner:
        """The corner called ``name``; an unknown name lists this basin's corners."""
        try:
            return self.corners[name]
        except KeyError:
            raise ScenarioError(
                f"the {self.basin} basin has no corner {name!r}; its corners are: "
                f"{', '.join(self.corners) or '(none)'}",
                key=key,
            ) from None

    def nearest_site(self, point: tuple[float, float]) -> int:
        """Index of the bead whose centre is nearest ``point`` (m)."""
        d2 = np.sum((self.sites - np.asarray(point, dtype=float)) ** 2, axis=1)
        return int(np.argmin(d2))


MAX_RADIUS_SPREAD = 0.2
"""Largest ``radius_spread``: a pair of lattice neighbours may then leave a gap of 2 × 0.2 R,
which the skin (:data:`CONTACT_SKIN` × the smaller radius, 0.5 × 0.8 R) still holds."""

RADIUS_SPREAD: dict[str, Option] = {
    "radius_spread": Option(
        float,
        0.0,
        "each bead's radius is R(1 − ε), ε uniform on [0, radius_spread] (beads stay on their "
        "lattice sites: smaller beads leave gaps)",
        check=lambda x: 0.0 <= x <= MAX_RADIUS_SPREAD,
        expect=f"a fraction in [0, {MAX_RADIUS_SPREAD:g}]",
    ),
    "seed": Option(
        int,
        0,
        "seed of the radius spread's random numbers",
        check=lambda n: n >= 0,
        expect="an integer ≥ 0",
    ),
}
"""The options of a basin whose beads may have a spread of radii (the built-in lattice basins):
include them in the basin's ``options`` and pass :meth:`Basin.spread_radii` as its
geometry's ``radii``."""


class Basin:
    """Base class of basin plugins.

    A subclass sets ``name`` and ``options`` (beyond the common ``size`` and ``radius``) and
    implements :meth:`geometry`. The instance holds the validated ``size`` (an int ≥ 2),
    ``radius`` (m) and ``options``.
    """

    name: ClassVar[str] = ""
    size_doc: ClassVar[str] = "beads per edge"
    options: ClassVar[dict[str, Option]] = {}

    common_options: ClassVar[dict[str, Option]] = {
        "size": Option(
            int,
            11,
            "size of the basin in beads (see the basin)",
            check=lambda n: n >= 2,
            expect="an integer ≥ 2",
        ),
        "radius": Option(
            float, 9.025e-3, "bead radius, m", check=positive, expect="a radius > 0 (m)"
        ),
    }

    def __init__(self, size: int = 11, radius: float = 9.025e-3, **options: Any):
        # a basin may redeclare a common option (the circle's size must be odd)
        declared = {k: self.options.get(k, o) for k, o in self.common_options.items()}
        common = resolve_options(declared, {"size": size, "radius": radius}, prefix=self.name)
        self.size, self.radius = common["size"], common["radius"]
        own = {k: v for k, v in self.options.items() if k not in self.common_options}
        self.opts = resolve_options(own, options, prefix=self.name)

    def geometry(self) -> Geometry:
        """The basin's bead sites, walls, edges and corners."""
        raise NotImplementedError

    def spread_radii(self, n: int) -> np.ndarray | None:
        """The radii (n,) m of a basin declaring :data:`RADIUS_SPREAD`'s options: R(1 − ε_i)
        for the sites in order, ε_i uniform on [0, ``radius_spread``] from
        ``numpy.random.default_rng(seed)``; None without a spread (every bead of radius R)."""
        spread = self.opts.get("radius_spread", 0.0)
        if not spread:
            return None
        eps = np.random.default_rng(self.opts.get("seed", 0)).uniform(0.0, spread, n)
        return self.radius * (1.0 - eps)

    def bead_count(self) -> int | None:
        """How many beads :meth:`geometry` will make, computed without making them (so that
        a run too large for the machine's memory is refused before anything is allocated);
        None if the basin cannot tell."""
        return None


def contact_reach(radii: np.ndarray) -> float:
    """The distance in m within which every potential contact pair of beads of these radii
    lies (see :func:`bead_pairs`): the cell of the :class:`NeighbourGrid` that finds them."""
    big = float(np.max(radii))
    return (2.0 + CONTACT_SKIN) * big + 2.0 * TOUCH * big


def bead_pairs(
    sites: np.ndarray,
    radii: np.ndarray,
    grid: NeighbourGrid | None = None,
    *,
    ordered: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of beads that is a potential contact: (P, 2) int64 pairs i < j, sorted by
    (i, j) if ``ordered`` (else in the grid's order, which saves a sort of the whole list),
    and their surface gaps d_ij − R_i − R_j (P,) in m (negative where beads overlap).
    A pair is one when its gap is at most :data:`CONTACT_SKIN` × the smaller radius, plus the
    touching slack :data:`TOUCH` × (R_i + R_j). A grid search (``grid``, of cells at least
    :func:`contact_reach` wide, is made if not given): no N × N distances, memory linear in the
    number of beads."""
    sites = np.asarray(sites, dtype=float).reshape(-1, 2)
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if len(sites) < 2:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0)
    # every pair within the skin of each other lies within this distance
    reach = contact_reach(radii)
    grid = grid if grid is not None else NeighbourGrid(sites, reach)
    pairs = grid.pairs(reach)
    if ordered:
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    ri, rj = radii[pairs[:, 0]], radii[pairs[:, 1]]
    gap = np.linalg.norm(sites[pairs[:, 1]] - sites[pairs[:, 0]], axis=1) - (ri + rj)
    keep = gap <= CONTACT_SKIN * np.minimum(ri, rj) + TOUCH * (ri + rj)
    return pairs[keep], gap[keep]


def lattice_rows(counts: list[int], first_row: int, radius: float) -> tuple[np.ndarray, list]:
    """Sites of a hexagonal lattice given bead counts per row, bottom row first.

    Row ``first_row + k`` sits at y = (first_row + k)·√3R and holds ``counts[k]`` beads centred
    on x = 0 at spacing 2R. Returns the (N, 2) sites and, per row, the array of its bead indices
    (left to right).
    """
    sites, rows, start = [], [], 0
    for k, count in enumerate(counts):
        y = (first_row + k) * SQRT3 * radius
        xs = (np.arange(count) - (count - 1) / 2.0) * 2.0 * radius
        sites.append(np.column_stack([xs, np.full(count, y)]))
        rows.append(np.arange(start, start + count))
        start += count
    return np.vstack(sites), rows


def unit(v: tuple[float, float] | np.ndarray) -> tuple[float, float]:
    """``v`` scaled to unit length, as a tuple."""
    a = np.asarray(v, dtype=float)
    n = float(np.hypot(a[0], a[1]))
    return (float(a[0] / n), float(a[1] / n))
