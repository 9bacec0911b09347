"""The hexagonal basin (paper §3.1): ``size`` beads per edge, top and bottom edges horizontal."""

from __future__ import annotations

import math

import numpy as np

from granplug import Basin, Corner, Edge, Geometry, Wall, hookimpl, lattice_rows
from granplug.physics.geometry import RADIUS_SPREAD, unit


class Hexagon(Basin):
    """A regular hexagon of 3n(n−1)+1 beads (n = ``size``); 11 gives the paper's 331 beads.

    Edges: top, bottom, upper-left, upper-right, lower-left, lower-right. Corners: left, right,
    upper-left, upper-right, lower-left, lower-right. One wall per edge.
    """

    name = "hexagon"
    size_doc = "beads per edge"
    options = {**RADIUS_SPREAD}

    def bead_count(self) -> int:
        n = self.size
        return 3 * n * (n - 1) + 1

    def geometry(self) -> Geometry:
        n, r = self.size, self.radius
        counts = [2 * n - 1 - abs(k) for k in range(-(n - 1), n)]
        sites, rows = lattice_rows(counts, -(n - 1), r)
        bottom, top, middle = rows[0], rows[-1], rows[n - 1]
        left = [row[0] for row in rows]
        right = [row[-1] for row in rows]
        edges = {
            "top": Edge(tuple(top.tolist()), (0.0, -1.0)),
            "bottom": Edge(tuple(bottom.tolist()), (0.0, 1.0)),
            "upper-left": Edge(tuple(left[n - 1 :]), unit((math.sqrt(3) / 2, -0.5))),
            "upper-right": Edge(tuple(right[n - 1 :]), unit((-math.sqrt(3) / 2, -0.5))),
            "lower-left": Edge(tuple(left[:n][::-1]), unit((math.sqrt(3) / 2, 0.5))),
            "lower-right": Edge(tuple(right[:n][::-1]), unit((-math.sqrt(3) / 2, 0.5))),
        }
        corner_beads = {
            "left": middle[0],
            "right": middle[-1],
            "upper-left": top[0],
            "upper-right": top[-1],
            "lower-left": bottom[0],
            "lower-right": bottom[-1],
        }
        corners = {name: Corner(int(b), unit(-sites[b])) for name, b in corner_beads.items()}
        walls = []
        for name, edge in edges.items():
            p0 = sites[edge.beads[0]]
            p1 = sites[edge.beads[-1]]
            shift = -r * np.asarray(edge.normal)
            walls.append(Wall(name, tuple(p0 + shift), tuple(p1 + shift), edge.normal))
        return Geometry(
            "hexagon", sites, r, walls, edges, corners, radii=self.spread_radii(len(sites))
        )


@hookimpl
def register_basins(register):
    register(Hexagon)
