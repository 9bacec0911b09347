"""Where a crystal's materials meet, as lines to draw over its beads: the outlines of its
material regions clipped to the crystal (:func:`region_outlines`), or the segments between
touching beads of different materials (:func:`material_outlines`). Computed with numpy alone
(on granplug's :class:`~granplug.physics.neighbours.NeighbourGrid`), so that a run whose
pictures the painter process draws (:mod:`granplug.app.painter`) computes them without
importing matplotlib or scipy; :mod:`granplug.app.pictures` re-exports them."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ..physics.neighbours import NeighbourGrid


def material_outlines(sites: np.ndarray, radius: float, materials: Sequence[str]) -> np.ndarray:
    """Where two materials meet: (K, 2, 2) segments (end points in m), one across each pair
    of touching beads (centres at most 2.05 radii apart) of different materials, on the
    perpendicular bisector of their centres and 2R/√3 long — a side of the hexagonal cell
    of a bead in a hexagonal packing, so that on such a packing the segments join into the
    line between the two regions. Empty for a crystal of one material. ``radius`` is the
    lattice's (the basin's nominal radius, whatever the beads' own)."""
    xy = np.asarray(sites, dtype=float).reshape(-1, 2)
    names = np.asarray(list(materials))
    if len(names) != len(xy) or len(set(names.tolist())) < 2:
        return np.zeros((0, 2, 2))
    reach = 2.05 * float(radius)
    pairs = NeighbourGrid(xy, reach).pairs(reach)
    if not len(pairs):
        return np.zeros((0, 2, 2))
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]  # in bead order, drawn alike each time
    pairs = pairs[names[pairs[:, 0]] != names[pairs[:, 1]]]
    a, b = xy[pairs[:, 0]], xy[pairs[:, 1]]
    mid = 0.5 * (a + b)
    d = b - a
    along = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    half = float(radius) / math.sqrt(3.0)
    return np.stack([mid - half * along, mid + half * along], axis=1)


def region_outlines(regions: Iterable[Any], sites: np.ndarray, radius: float) -> list[np.ndarray]:
    """The outlines of material ``regions`` (:class:`granplug.Region` instances, in the
    scenario's order) clipped to the crystal of bead centres ``sites`` (N, 2, m) and bead
    ``radius`` (m): polylines, each a (K, 2) array of points in m, at most R/4 apart.

    Each region's boundary (its ``outline``) is kept where it lies within 2R/√3 of a bead
    centre (in the hexagonal cell of some bead of a hexagonal packing; the cells tile the
    crystal without gaps), so that a line stops at the basin's edge and a circle inside the
    crystal is drawn whole, and where no later region contains it: the later region wins
    there, so that part of the boundary separates nothing."""
    xy = np.asarray(sites, dtype=float).reshape(-1, 2)
    r = float(radius)
    if not len(xy):
        return []
    extent = (tuple(xy.min(axis=0) - 2.0 * r), tuple(xy.max(axis=0) + 2.0 * r))
    reach = 2.0 * r / math.sqrt(3.0) * (1.0 + 1e-9)
    grid = NeighbourGrid(xy, reach)
    regions = list(regions)
    out = []
    for k, region in enumerate(regions):
        for line in region.outline(extent):
            pts = _densify(np.asarray(line, dtype=float).reshape(-1, 2), 0.25 * r)
            near = grid.near(pts, reach)
            for later in regions[k + 1 :]:
                near &= ~np.asarray(later.contains(pts), dtype=bool)
            cuts = np.flatnonzero(np.diff(near.astype(np.int8))) + 1
            for run in np.split(np.arange(len(pts)), cuts):
                if len(run) >= 2 and near[run[0]]:
                    out.append(pts[run])
    return out


def _densify(line: np.ndarray, step: float) -> np.ndarray:
    """The polyline ``line`` (K, 2) with points added along each segment, at most ``step``
    apart."""
    if len(line) < 2:
        return line
    parts = [line[:1]]
    for a, b in zip(line[:-1], line[1:], strict=True):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / step))
        parts.append(a + np.outer(np.arange(1, n + 1) / n, b - a))
    return np.vstack(parts)
