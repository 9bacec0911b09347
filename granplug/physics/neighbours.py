"""Which beads are near which: a uniform grid of square cells over the bead sites.

The contacts are found once, at t = 0 (:func:`granplug.physics.geometry.bead_pairs`, the
bead–wall contacts of :mod:`granplug.physics.system`, the checks of
:mod:`granplug.app.validate`). A grid whose cells are as wide as the contact reach answers
those questions in time and memory linear in the number of beads, with numpy alone: a run does
not import scipy to build its crystal (scipy's k-d tree comes with its whole ``scipy.spatial``
package, about 0.4 s of every ``granplug run``; docs/performance.md, "Time to result").
"""

from __future__ import annotations

import numpy as np

# The cell offsets (dx, dy) a pair search looks at: the cell itself and four of its eight
# neighbours, so that every pair of neighbouring cells is looked at once.
_HALF_STENCIL = ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))


class NeighbourGrid:
    """The (N, 2) ``sites`` in m, binned into square cells of side ``cell`` m.

    :meth:`pairs` finds every pair of sites within a distance of at most ``cell`` of each
    other, :meth:`ball` every site within any distance of a point. Distances are compared as
    squares, (Δx² + Δy²) ≤ r²."""

    def __init__(self, sites: np.ndarray, cell: float) -> None:
        cell = float(cell)
        if not (np.isfinite(cell) and cell > 0):
            raise ValueError(f"the grid's cell must be a finite length > 0 m, got {cell!r}")
        self.sites = np.ascontiguousarray(sites, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(self.sites)):
            raise ValueError("the grid's sites must be finite")
        self.cell = cell
        n = len(self.sites)
        self.origin = self.sites.min(axis=0) if n else np.zeros(2)
        ij = np.floor((self.sites - self.origin) / cell).astype(np.int64)
        self.nx, self.ny = (int(ij[:, 0].max()) + 1, int(ij[:, 1].max()) + 1) if n else (0, 0)
        key = ij[:, 0] * self.ny + ij[:, 1]  # a cell's number, column by column
        self.order = np.argsort(key, kind="stable")  # the sites cell by cell
        self.keys = key[self.order]
        self._ij = ij[self.order]
        self._sorted = self.sites[self.order]  # the sites cell by cell: near ones near in memory
        # Where each cell's sites start in that order, as a table over every cell when the
        # cells are not many more than the sites (a compact crystal), else found by search.
        cells = self.nx * self.ny
        self._start = (
            np.searchsorted(self.keys, np.arange(cells + 1)) if cells <= 4 * n + 1024 else None
        )

    def _ranges(self, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the sites of cells ``k`` (each < nx·ny) start and stop in the grid's order."""
        if self._start is not None:
            return self._start[k], self._start[k + 1]
        return np.searchsorted(self.keys, k, "left"), np.searchsorted(self.keys, k, "right")

    def pairs(self, r: float) -> np.ndarray:
        """Every pair of sites at most ``r`` m apart (``r`` ≤ the cell): (P, 2) int64 rows
        (i, j), i < j, in no particular order."""
        r = float(r)
        if r > self.cell:
            raise ValueError(
                f"pairs within {r!r} m need cells at least that wide ({self.cell!r} m)"
            )
        n = len(self.sites)
        found = [np.zeros((0, 2), dtype=np.int64)]
        if n < 2:
            return found[0]
        at = np.arange(n)
        ix, iy = self._ij[:, 0], self._ij[:, 1]
        for dx, dy in _HALF_STENCIL:
            jx, jy = ix + dx, iy + dy
            # a row beyond the grid's would be the next column's
            ok = (jy >= 0) & (jy < self.ny) & (jx < self.nx)
            a = at[ok]
            lo, hi = self._ranges(jx[ok] * self.ny + jy[ok])
            if dx == 0 and dy == 0:
                lo = a + 1  # within a cell, each pair once: the later sites of a's own cell
            first, second = _candidates(a, lo, hi)
            if not len(first):
                continue
            d = self._sorted[second] - self._sorted[first]
            near = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= r * r
            i, j = self.order[first[near]], self.order[second[near]]
            found.append(np.stack([np.minimum(i, j), np.maximum(i, j)], axis=1))
        return np.concatenate(found).astype(np.int64, copy=False)

    def near(self, points: np.ndarray, r: float) -> np.ndarray:
        """Whether each of the (K, 2) ``points`` (m) has a site at most ``r`` m from it
        (``r`` ≤ the cell): a (K,) bool array, False for a point that is not finite."""
        r = float(r)
        if r > self.cell:
            raise ValueError(
                f"sites within {r!r} m need cells at least that wide ({self.cell!r} m)"
            )
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        found = np.zeros(len(pts), dtype=bool)
        at = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
        if not len(self.sites) or not len(at):
            return found
        ij = np.floor((pts[at] - self.origin) / self.cell).astype(np.int64)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                jx, jy = ij[:, 0] + dx, ij[:, 1] + dy
                ok = (jx >= 0) & (jx < self.nx) & (jy >= 0) & (jy < self.ny)
                lo, hi = self._ranges(jx[ok] * self.ny + jy[ok])
                owner, site = _candidates(at[ok], lo, hi)
                d = self._sorted[site] - pts[owner]
                found[owner[d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= r * r]] = True
        return found

    def ball(self, centre, r: float) -> np.ndarray:
        """The sites at most ``r`` m from ``centre`` (x, y): their indices, ascending."""
        c = np.asarray(centre, dtype=float).reshape(2)
        r = float(r)
        if not len(self.sites) or not r >= 0 or not np.all(np.isfinite(c)):
            return np.zeros(0, dtype=np.int64)
        if r == np.inf:
            return np.arange(len(self.sites), dtype=np.int64)
        lo = np.floor((c - r - self.origin) / self.cell)
        hi = np.floor((c + r - self.origin) / self.cell)
        x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
        x1, y1 = min(int(hi[0]), self.nx - 1), min(int(hi[1]), self.ny - 1)
        if x0 > x1 or y0 > y1:
            return np.zeros(0, dtype=np.int64)
        columns = np.arange(x0, x1 + 1) * self.ny
        start, _ = self._ranges(columns + y0)
        _, stop = self._ranges(columns + y1)
        at = np.concatenate([np.arange(a, b) for a, b in zip(start, stop, strict=True)])
        d = self._sorted[at] - c
        inside = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= r * r
        return np.sort(self.order[at[inside]]).astype(np.int64, copy=False)


def _candidates(owners: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
    """Each owner paired with every position from its ``lo`` up to its ``hi`` (the sites of a
    cell, in the grid's order): (owner per pair, position per pair)."""
    count = np.maximum(hi - lo, 0)
    first = np.repeat(owners, count)
    second = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    second += np.repeat(lo, count)
    return first, second
