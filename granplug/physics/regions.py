"""Material regions: shapes in the plane that give the beads whose centres lie inside them a
material of their own (``[[materials.regions]]``, docs/model.md "Materials").

A region plugin states its ``name`` and ``options`` and implements :meth:`Region.contains`
(which bead centres it holds) and :meth:`Region.outline` (its boundary, for pictures). The
scenario applies the regions in order, each giving its material to the beads it contains, so
where regions overlap the later one wins.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from ..errors import ScenarioError
from ..options import REQUIRED, Option, is_point, resolve_options

Extent = tuple[tuple[float, float], tuple[float, float]]
"""A box ``((x_min, y_min), (x_max, y_max))`` in m."""

CIRCLE_POINTS = 361
"""Points of the closed polyline that draws a circle (one per degree)."""


class Region:
    """Base class of region shapes.

    A subclass sets ``name`` and ``options`` (its keys of a ``[[materials.regions]]`` table,
    besides ``material`` and ``shape``) and implements :meth:`contains` and :meth:`outline`.
    The instance holds the checked options, with defaults filled in, as ``self.opts``.
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}

    def __init__(self, **options: Any):
        # the same checks and defaults as a scenario table, for regions made in Python
        self.opts = resolve_options(self.options, options, prefix=self.name)

    def contains(self, sites: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 2) points ``sites`` (bead centres, m) lie in the
        region. Regions are open sets: a centre exactly on the boundary is outside, though
        rounding decides for one within about 1e-16 m of it."""
        raise NotImplementedError

    def outline(self, extent: Extent) -> list[np.ndarray]:
        """The region's boundary as polylines, each a (K, 2) array of points in m, covering at
        least the part of the boundary inside ``extent`` (an unbounded boundary, such as a
        half-plane's line, is cut at the box; a bounded one may be given whole). Pictures
        draw them clipped to the crystal."""
        raise NotImplementedError

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.opts.items())
        return f"{type(self).__name__}({opts})"


# --- option checks and boundaries shared by the shapes -----------------------------------------


def nonzero_vector(v: list) -> bool:
    """A vector [x, y] of two numbers, not both zero."""
    return is_point(v) and math.hypot(*v) > 0


def normal_option(doc: str) -> Option:
    """A required option: a non-zero vector [nx, ny] (normalise it with :func:`unit_normal`)."""
    return Option(list, REQUIRED, doc, check=nonzero_vector, expect="a non-zero vector [nx, ny]")


def centre_option(doc: str) -> Option:
    """An option: a point [x, y] in m, by default the basin's origin."""
    return Option(list, [0.0, 0.0], doc, check=is_point, expect="a point [x, y]")


def unit_normal(v: list) -> np.ndarray:
    """``v`` normalised, as a float array of 2."""
    n = np.asarray(v, dtype=float)
    return n / np.hypot(*n)


def line_outline(normal: np.ndarray, offset: float, extent: Extent) -> list[np.ndarray]:
    """The line {p : p·normal = offset} (``normal`` a unit vector) cut at the box ``extent``:
    one segment (2, 2) in m, or none if the line misses the box."""
    (x0, y0), (x1, y1) = extent
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    side = corners @ normal - offset
    points = []
    for k in range(4):
        a, b = side[k], side[(k + 1) % 4]
        if a == 0.0:
            points.append(corners[k])
        elif a * b < 0.0:
            s = a / (a - b)
            points.append(corners[k] + s * (corners[(k + 1) % 4] - corners[k]))
    if len(points) < 2:
        return []
    pts = np.array(points)
    along = pts @ np.array([-normal[1], normal[0]])
    return [np.array([pts[np.argmin(along)], pts[np.argmax(along)]])]


def circle_outline(centre: np.ndarray, radius: float) -> np.ndarray:
    """The circle of ``radius`` (m) about ``centre`` as a closed (CIRCLE_POINTS, 2) polyline."""
    phi = np.linspace(0.0, 2.0 * math.pi, CIRCLE_POINTS)
    return np.asarray(centre, dtype=float) + radius * np.column_stack([np.cos(phi), np.sin(phi)])


def distance_from(sites: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(N,) distances (m) of the (N, 2) ``sites`` from ``centre``."""
    d = np.asarray(sites, dtype=float).reshape(-1, 2) - np.asarray(centre, dtype=float)
    return np.hypot(d[:, 0], d[:, 1])


def assign_materials(
    sites: np.ndarray, base: Any, regions: list[Region], materials: list[Any]
) -> list[Any]:
    """One material per site of the (N, 2) ``sites``: ``base``, except in the regions, each
    of which gives ``materials[k]`` to the sites ``regions[k]`` contains; where regions
    overlap the later one wins. A region left holding no site (outside them all, or covered
    by later regions) is a :class:`ScenarioError` keyed ``regions.<k>``."""
    sites = np.asarray(sites, dtype=float).reshape(-1, 2)
    n = len(sites)
    owner = np.full(n, -1)
    claimed = []
    for k, region in enumerate(regions):
        inside = np.asarray(region.contains(sites))
        if inside.shape != (n,) or inside.dtype != bool:
            raise ScenarioError(
                f"region {region.name!r}: contains() gave {inside.dtype} of shape "
                f"{inside.shape} for {n} sites; expected ({n},) booleans",
                key=f"regions.{k}",
            )
        owner[inside] = k
        claimed.append(int(np.count_nonzero(inside)))
    for k, region in enumerate(regions):
        if np.any(owner == k):
            continue
        if not claimed[k]:
            why = "no bead centre of this basin lies in it"
        else:
            later = sorted({int(j) for j in owner[region.contains(sites)]})
            named = ", ".join(str(j) for j in later)
            why = (
                f"each of its {claimed[k]} beads is in a later region ({named}), and the later wins"
            )
        raise ScenarioError(f"the {region.name} region holds no bead: {why}", key=f"regions.{k}")
    beads = [base] * n
    for i in np.flatnonzero(owner >= 0):
        beads[i] = materials[owner[i]]
    return beads
