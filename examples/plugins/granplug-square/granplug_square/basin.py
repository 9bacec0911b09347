"""The square basin: ``size`` × ``size`` beads on a square lattice of spacing 2R between four
flat walls (the square packings of Leonard et al.).

Coordinates are in metres, x to the right and y up, with the origin at the centre of the square.
Each interior bead touches four neighbours at distance 2R (granplug finds these contacts by
itself); each boundary bead also touches the wall beside it, a corner bead two walls.
"""

from __future__ import annotations

import numpy as np
from granplug import Basin, Corner, Edge, Geometry, Wall
from granplug.physics.geometry import unit

#: inward unit normal of each edge (and of the wall beside it)
NORMALS = {
    "top": (0.0, -1.0),
    "bottom": (0.0, 1.0),
    "left": (1.0, 0.0),
    "right": (-1.0, 0.0),
}


class Square(Basin):
    """A square packing of n² beads (n = ``size`` beads per side, radius ``radius`` in m).

    Bead ``row·n + column`` sits at x = (column − (n−1)/2)·2R, y = (row − (n−1)/2)·2R, rows
    counted from the bottom, columns from the left. Edges (beads ordered left to right, or
    bottom to top): top, bottom, left, right. Corners: upper-left, upper-right, lower-left,
    lower-right, each with the inward diagonal as its direction. One wall per edge, one radius
    outside the edge's bead centres, with the edge's inward normal.
    """

    name = "square"
    size_doc = "beads per side"

    def geometry(self) -> Geometry:
        n, r = self.size, self.radius
        coords = (np.arange(n) - (n - 1) / 2.0) * 2.0 * r  # m
        xs, ys = np.meshgrid(coords, coords)  # ys[row, column], row 0 at the bottom
        sites = np.column_stack([xs.ravel(), ys.ravel()])
        index = np.arange(n * n).reshape(n, n)  # index[row, column]
        beads = {
            "top": index[-1, :],
            "bottom": index[0, :],
            "left": index[:, 0],
            "right": index[:, -1],
        }
        edges = {
            name: Edge(tuple(int(b) for b in row), NORMALS[name]) for name, row in beads.items()
        }
        corner_beads = {
            "upper-left": index[-1, 0],
            "upper-right": index[-1, -1],
            "lower-left": index[0, 0],
            "lower-right": index[0, -1],
        }
        corners = {name: Corner(int(b), unit(-sites[b])) for name, b in corner_beads.items()}
        walls = []
        for name, edge in edges.items():
            shift = -r * np.asarray(edge.normal)  # from the bead centres out to the wall, m
            start = sites[edge.beads[0]] + shift
            end = sites[edge.beads[-1]] + shift
            walls.append(
                Wall(
                    name,
                    (float(start[0]), float(start[1])),
                    (float(end[0]), float(end[1])),
                    edge.normal,
                )
            )
        return Geometry(self.name, sites, r, walls, edges, corners)
