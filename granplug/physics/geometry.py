"""What a basin plugin produces: bead sites, flat walls, and named edges and corners.

Coordinates are in metres, x to the right and y up, with the origin at the basin's centroid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..errors import ScenarioError
from ..options import Option, positive, resolve_options

SQRT3 = math.sqrt(3.0)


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
    """Bead sites (N, 2) in m, the bead ``radius``, walls, and named edges and corners."""

    basin: str
    sites: np.ndarray
    radius: float
    walls: list[Wall]
    edges: dict[str, Edge] = field(default_factory=dict)
    corners: dict[str, Corner] = field(default_factory=dict)

    @property
    def n_beads(self) -> int:
        return len(self.sites)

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

    def bead_count(self) -> int | None:
        """How many beads :meth:`geometry` will make, computed without making them (so that
        a run too large for the machine's memory is refused before anything is allocated);
        None if the basin cannot tell."""
        return None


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
