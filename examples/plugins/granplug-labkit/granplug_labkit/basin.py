"""The striped basin: a rectangular crystal whose rows alternate between big beads (radius R)
and small beads (radius ``ratio`` × R), each small bead nestled in the hollow between two big
beads below and two above.

Coordinates are in metres, x to the right and y up, with the origin at the crystal's centre.

The packing, row by row from the bottom (row 0), rows numbered j = 0 … rows − 1 (``rows`` odd,
so the first and last rows are big):

- a big row (j even) holds ``size`` beads of radius R at x = (k − (size − 1)/2)·2R, touching
  their neighbours in the row;
- a small row (j odd) holds ``size − 1`` beads of radius r = ``ratio``·R in the hollows, at
  x = (k − (size − 2)/2)·2R, each touching the two big beads below it and the two above it;
- so the rows are h = √((R + r)² − R²) apart (√3R for r = R: the hexagonal packing), and two
  big beads one above the other, 2h apart, do not overlap while r ≥ (√2 − 1)R, the smallest
  ``ratio`` allowed (there they touch: a square lattice of big beads with a small one in each
  cell). The small beads of a row are 2R apart: they touch each other only at r = R. For r
  between (√2 − 1)R and R the big beads of rows j and j + 2 leave a gap 2h − 2R; granplug
  lists those pairs as potential contacts when the gap is within its contact skin (half the
  smaller radius: for ``ratio`` up to about 0.6), so that they push on each other if the gap
  closes.

Four flat walls hold the crystal, each touching the beads it faces: the floor and the ceiling
one radius R below the bottom row and above the top row (both big), and the side walls one
radius outside the end beads of the big rows. The small rows end short of the side walls (a gap
of 2R − r): their end beads are held by their big neighbours.

Edges: ``top`` and ``bottom`` (the top and bottom rows, left to right), ``left`` and ``right``
(the end beads of the big rows, bottom to top). Corners: ``upper-left``, ``upper-right``,
``lower-left``, ``lower-right`` (the end beads of the top and bottom rows), with the inward
diagonal as direction.

granplug's front speed counts rows √3R apart (the hexagonal lattice's): for this basin it is
the front speed only at ``ratio`` = 1, and a rescaled one (by √3R/h) otherwise.
"""

from __future__ import annotations

import math

import numpy as np
from granplug import Basin, Corner, Edge, Geometry, Option, Wall

SMALLEST_RATIO = math.sqrt(2.0) - 1.0
"""Below this r/R the big beads of rows j and j + 2 would overlap."""


def _odd_at_least_3(n: int) -> bool:
    return n >= 3 and n % 2 == 1


class Striped(Basin):
    """Rows of big (R) and small (``ratio`` × R) beads in turn, ``size`` beads per big row and
    ``size`` − 1 per small row, ``rows`` rows (odd), big rows first and last."""

    name = "striped"
    size_doc = "beads per big row"
    options = {
        "rows": Option(
            int,
            7,
            "rows of beads, big and small in turn (odd)",
            check=_odd_at_least_3,
            expect="an odd integer ≥ 3",
        ),
        "ratio": Option(
            float,
            0.5,
            "radius of the small beads over the big beads' (R)",
            check=lambda x: SMALLEST_RATIO <= x <= 1.0,
            expect=f"a ratio in [{SMALLEST_RATIO:.6f}, 1] (√2 − 1 to 1)",
        ),
    }

    def bead_count(self) -> int:
        rows, n = self.opts["rows"], self.size
        return (rows + 1) // 2 * n + (rows - 1) // 2 * (n - 1)

    def geometry(self) -> Geometry:
        n, big, rows = self.size, self.radius, self.opts["rows"]
        small = self.opts["ratio"] * big
        h = math.sqrt((big + small) ** 2 - big**2)  # row spacing, m
        sites, radii, members = [], [], []
        for j in range(rows):
            count = n if j % 2 == 0 else n - 1
            xs = (np.arange(count) - (count - 1) / 2.0) * 2.0 * big
            y = (j - (rows - 1) / 2.0) * h
            members.append(list(range(len(sites), len(sites) + count)))
            sites.extend((float(x), y) for x in xs)
            radii.extend([big if j % 2 == 0 else small] * count)
        sites = np.array(sites)
        big_rows = members[::2]
        beads = {
            "top": members[-1],
            "bottom": members[0],
            "left": [row[0] for row in big_rows],
            "right": [row[-1] for row in big_rows],
        }
        normals = {
            "top": (0.0, -1.0),
            "bottom": (0.0, 1.0),
            "left": (1.0, 0.0),
            "right": (-1.0, 0.0),
        }
        edges = {name: Edge(tuple(b), normals[name]) for name, b in beads.items()}
        walls = []
        for name, edge in edges.items():
            shift = -big * np.asarray(edge.normal)  # the edge's beads are all big: one R out
            start, end = sites[edge.beads[0]] + shift, sites[edge.beads[-1]] + shift
            walls.append(Wall(name, tuple(map(float, start)), tuple(map(float, end)), edge.normal))
        s = 1.0 / math.sqrt(2.0)
        corners = {
            "upper-left": Corner(members[-1][0], (s, -s)),
            "upper-right": Corner(members[-1][-1], (-s, -s)),
            "lower-left": Corner(members[0][0], (s, s)),
            "lower-right": Corner(members[0][-1], (-s, s)),
        }
        return Geometry(self.name, sites, big, walls, edges, corners, radii=np.array(radii))
