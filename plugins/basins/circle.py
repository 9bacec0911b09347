"""The near-circular basin (paper §3.3): the lattice sites within (size − 1)·R of the centre bead,
held by the paper's tilt, vertical and horizontal walls."""

from __future__ import annotations

import math

import numpy as np

from granplug import Basin, Corner, Edge, Geometry, Option, Wall, hookimpl, lattice_rows
from granplug.physics.geometry import RADIUS_SPREAD

_S3 = math.sqrt(3.0) / 2.0


def _odd_at_least_3(n: int) -> bool:
    return n >= 3 and n % 2 == 1


def circle_row_counts(size: int) -> tuple[list[int], int]:
    """Beads per row of the circle of ``size`` beads in its middle row, bottom row first, and the
    index of the bottom row (rows are numbered k = 0 at the middle, positive upwards).

    A site of row k sits at (m·R, k·√3R) with m ≡ k (mod 2); it is in the basin when
    m² + 3k² ≤ (size − 1)², decided in exact integer arithmetic so that no site on the circle is
    lost or gained by rounding.
    """
    if not _odd_at_least_3(size):
        raise ValueError(
            f"the circle's size (beads in its middle row) must be an odd integer ≥ 3, got {size}: "
            "the middle row runs through the centre bead, so it holds an odd number of beads"
        )
    rho2 = (size - 1) ** 2
    kmax = math.isqrt(rho2 // 3)
    half = []
    for k in range(kmax + 1):
        m = math.isqrt(rho2 - 3 * k * k)
        if m % 2 != k % 2:
            m -= 1
        if m < 0:  # an odd row exactly on the circle holds no site (m = 0 has the wrong parity)
            break
        half.append(m + 1)
    counts = half[:0:-1] + half
    return counts, -(len(half) - 1)


class Circle(Basin):
    """An approximate disc: the lattice sites whose centre is within (size − 1)·R (m) of the
    centre bead, which is the origin. ``size`` (odd) is the number of beads in the middle, longest
    row; 43 gives the paper's 1615 beads in 49 rows.

    Rows are numbered k = 0 (middle) to ±K, positive upwards; c_k is row k's bead count, and a
    missing row beyond the top or bottom counts as c = 0. The walls follow the paper's §3.3 rules,
    each wall tangent to the beads it holds (its line one radius from their centres, inward unit
    normal), so every bead–wall contact starts with zero overlap:

    - tilt: a row whose count differs by exactly one from both neighbours, monotonically
      (c_{k−1}, c_k, c_{k+1} = c ± 1, c, c ∓ 1). The row ends of a run of such rows lie on a
      lattice line at ±60° to the rows; one wall along that line holds each run's end beads, on
      each side. Wall names: ``"tilt right rows 12..16"``.
    - none: a row shorter than both neighbours. Its end bead sits in a one-site notch between the
      longer rows' end beads, held by its neighbours; a wall there would have to cut them.
    - vertical: every other row end (local maxima, steps by 3 or more, the top and bottom rows).
      The wall is the vertical line one radius beyond the end bead. Rows k and k+2 of equal
      count whose middle row k+1 has no end walls share one vertical wall (that row's end bead
      is two radii from the line). Wall names: ``"vertical left rows 3..7"``.
    - horizontal: beads with no neighbour in the row above (or below) get a horizontal wall one
      radius above (below) them, one wall per contiguous run of such beads: the whole top and
      bottom rows, and the outer beads of a row where the next row outwards is at least three
      beads shorter. Wall names: ``"horizontal above row 23 right"``, ``"horizontal below row
      -24"``.

    Wall segments run half a radius past their outermost tangent points (vertical walls: half
    a radius above and below the end bead), which keeps them clear of every other bead.

    Edges: ``top`` and ``bottom`` (the top and bottom rows, left to right, inward normals (0, −1)
    and (0, 1)); ``left`` and ``right`` (the end bead of the middle row, normals (1, 0) and
    (−1, 0)); ``upper-left``, ``upper-right``, ``lower-left``, ``lower-right`` (the end beads of
    the longest tilt run in that quadrant, ordered away from the middle row, with the tilt wall's
    normal; absent for the smallest circles, which have no tilt rows). No corners.
    """

    name = "circle"
    size_doc = "beads in the longest (middle) row, odd"
    options = {
        "size": Option(
            int,
            43,
            "beads in the longest (middle) row of the circle (odd)",
            check=_odd_at_least_3,
            expect="an odd integer ≥ 3",
        ),
        **RADIUS_SPREAD,
    }

    def __init__(self, size: int = 43, radius: float = 9.025e-3, **options):
        super().__init__(size, radius, **options)

    def bead_count(self) -> int:
        return sum(circle_row_counts(self.size)[0])

    def geometry(self) -> Geometry:
        r = self.radius
        counts, first = circle_row_counts(self.size)
        sites, rows = lattice_rows(counts, first, r)
        c = np.asarray(counts)
        below = np.concatenate([[0], c[:-1]])
        above = np.concatenate([c[1:], [0]])
        ks = np.arange(len(c)) + first
        tilt = (np.abs(below - c) == 1) & (np.abs(above - c) == 1) & ((below - c) * (c - above) > 0)
        bare = (c < below) & (c < above)
        vertical = ~tilt & ~bare
        y = ks * math.sqrt(3.0) * r
        margin = 0.5 * r

        walls: list[Wall] = []
        tilt_runs: dict[str, list[tuple[int, int]]] = {"upper": [], "lower": []}
        for j0, j1 in _runs(np.nonzero(tilt)[0]):
            # s = +1 where the rows shorten going up: the ends then step inwards by R per row.
            s = float(np.sign(c[j0] - above[j0]))
            for side, sx in (("right", 1.0), ("left", -1.0)):
                t = np.array([-sx * s * 0.5, _S3])
                nrm = (-sx * _S3, -s * 0.5)
                shift = -r * np.asarray(nrm)
                end = -1 if sx > 0 else 0
                p0 = sites[rows[j0][end]] + shift - margin * t
                p1 = sites[rows[j1][end]] + shift + margin * t
                walls.append(_wall(f"tilt {side} rows {ks[j0]}..{ks[j1]}", p0, p1, nrm))
            tilt_runs["upper" if ks[j0] > 0 else "lower"].append((j0, j1))

        for j0, j1 in _vertical_chains(np.nonzero(vertical)[0], c, bare):
            for side, sx in (("right", 1.0), ("left", -1.0)):
                x = sx * c[j0] * r
                walls.append(
                    _wall(
                        f"vertical {side} rows {ks[j0]}..{ks[j1]}",
                        (x, y[j0] - margin),
                        (x, y[j1] + margin),
                        (-sx, 0.0),
                    )
                )

        for j in range(len(c)):
            for where, outer, sy in (("above", above[j], 1.0), ("below", below[j], -1.0)):
                # A bead at x = m·R has its neighbours of the next row at (m ± 1)·R; that row
                # spans |m'| ≤ c' − 1, so the bead has none there exactly when |m| > c'.
                m_top = c[j] - 1
                yw = y[j] + sy * r
                nrm = (0.0, -sy)
                if outer == 0:
                    walls.append(
                        _wall(
                            f"horizontal {where} row {ks[j]}",
                            (-m_top * r - margin, yw),
                            (m_top * r + margin, yw),
                            nrm,
                        )
                    )
                    continue
                m_lo = outer + 1 if (outer + 1 - m_top) % 2 == 0 else outer + 2
                if m_lo > m_top:
                    continue
                for side, sx in (("right", 1.0), ("left", -1.0)):
                    xa, xb = sx * (m_lo * r - margin), sx * (m_top * r + margin)
                    walls.append(
                        _wall(
                            f"horizontal {where} row {ks[j]} {side}",
                            (min(xa, xb), yw),
                            (max(xa, xb), yw),
                            nrm,
                        )
                    )

        mid = -first
        edges = {
            "top": Edge(tuple(rows[-1].tolist()), (0.0, -1.0)),
            "bottom": Edge(tuple(rows[0].tolist()), (0.0, 1.0)),
            "left": Edge((int(rows[mid][0]),), (1.0, 0.0)),
            "right": Edge((int(rows[mid][-1]),), (-1.0, 0.0)),
        }
        for half, runs in tilt_runs.items():
            if not runs:
                continue
            # The longest run; among equally long ones, the one nearest the middle row.
            j0, j1 = max(runs, key=lambda run: (run[1] - run[0], -abs(ks[run[0]])))
            order = range(j0, j1 + 1) if half == "upper" else range(j1, j0 - 1, -1)
            s = float(np.sign(c[j0] - above[j0]))
            for side, sx, end in (("right", 1.0, -1), ("left", -1.0, 0)):
                edges[f"{half}-{side}"] = Edge(
                    tuple(int(rows[j][end]) for j in order), (-sx * _S3, -s * 0.5)
                )
        corners: dict[str, Corner] = {}
        return Geometry(
            "circle", sites, r, walls, edges, corners, radii=self.spread_radii(len(sites))
        )


def _runs(idx: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of consecutive integers in the sorted ``idx``, as (first, last) pairs."""
    if len(idx) == 0:
        return []
    breaks = np.nonzero(np.diff(idx) != 1)[0]
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _vertical_chains(idx: np.ndarray, c: np.ndarray, bare: np.ndarray) -> list[tuple[int, int]]:
    """Group the vertical rows ``idx`` into chains sharing one wall: rows j and j + 2 of equal
    count with the wall-less row j + 1 between them."""
    chains: list[list[int]] = []
    for j in idx.tolist():
        if chains and j == chains[-1][1] + 2 and c[j] == c[j - 2] and bare[j - 1]:
            chains[-1][1] = j
        else:
            chains.append([j, j])
    return [(a, b) for a, b in chains]


def _wall(name: str, p0, p1, normal) -> Wall:
    return Wall(
        name,
        (float(p0[0]), float(p0[1])),
        (float(p1[0]), float(p1[1])),
        (float(normal[0]), float(normal[1])),
    )


@hookimpl
def register_basins(register):
    register(Circle)
