"""The triangular basin (paper §3.2): ``size`` beads per edge, one vertex at the top and the base
horizontal at the bottom."""

from __future__ import annotations

import math

import numpy as np

from granplug import Basin, Corner, Edge, Geometry, Wall, hookimpl, lattice_rows
from granplug.physics.geometry import RADIUS_SPREAD

_S3 = math.sqrt(3.0) / 2.0


class Triangle(Basin):
    """An equilateral triangle of n(n+1)/2 beads (n = ``size``); 21 gives the paper's 231 beads.

    Row k (k = 0 at the base) holds n − k beads; the origin is the centroid of the bead centres,
    (n − 1)/3 row spacings (√3R each, m) above the base row.

    Edges: bottom (left to right, inward normal (0, 1)), left and right (both ordered from the
    base up to the top vertex; inward normals (√3/2, −1/2) and (−√3/2, −1/2)).
    Corners: top, lower-left, lower-right, each with the inward bisector of its two edges, which
    points at the centroid. One flat wall per edge, tangent to its beads, so each corner bead
    touches two walls and the basin has 3n bead–wall contacts.
    """

    name = "triangle"
    size_doc = "beads per edge"
    options = {**RADIUS_SPREAD}

    def bead_count(self) -> int:
        return self.size * (self.size + 1) // 2

    def geometry(self) -> Geometry:
        n, r = self.size, self.radius
        sites, rows = lattice_rows(list(range(n, 0, -1)), 0, r)
        # Only y is shifted: x is already exactly symmetric, and subtracting a numerically
        # computed mean would break the mirror symmetry of the sites at the 1e-18 m level.
        sites[:, 1] -= (n - 1) / 3.0 * math.sqrt(3.0) * r
        edges = {
            "bottom": Edge(tuple(rows[0].tolist()), (0.0, 1.0)),
            "left": Edge(tuple(int(row[0]) for row in rows), (_S3, -0.5)),
            "right": Edge(tuple(int(row[-1]) for row in rows), (-_S3, -0.5)),
        }
        corners = {
            "top": Corner(int(rows[-1][0]), (0.0, -1.0)),
            "lower-left": Corner(int(rows[0][0]), (_S3, 0.5)),
            "lower-right": Corner(int(rows[0][-1]), (-_S3, 0.5)),
        }
        walls = []
        for name, edge in edges.items():
            shift = -r * np.asarray(edge.normal)
            p0 = sites[edge.beads[0]] + shift
            p1 = sites[edge.beads[-1]] + shift
            walls.append(
                Wall(name, (float(p0[0]), float(p0[1])), (float(p1[0]), float(p1[1])), edge.normal)
            )
        return Geometry(
            "triangle", sites, r, walls, edges, corners, radii=self.spread_radii(len(sites))
        )


@hookimpl
def register_basins(register):
    register(Triangle)
