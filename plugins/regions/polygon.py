"""The polygon region: the beads inside a simple polygon given by its vertices."""

from __future__ import annotations

import numpy as np

from granplug import Option, Region, ScenarioError, hookimpl
from granplug.options import REQUIRED, is_point


class Polygon(Region):
    """The centres c inside the simple polygon whose corners are ``vertices`` (in either
    order; the last joins the first)."""

    name = "polygon"
    options = {
        "vertices": Option(
            list,
            REQUIRED,
            "the polygon's corners [[x, y], ...] in order around it, m",
            check=lambda v: len(v) >= 3 and all(isinstance(p, list) and is_point(p) for p in v),
            expect="a list of at least 3 points [x, y]",
        ),
    }

    def __init__(self, **options):
        super().__init__(**options)
        self.vertices = np.asarray(self.opts["vertices"], dtype=float)
        n = len(self.vertices)
        for k in range(n):
            if np.all(self.vertices[k] == self.vertices[(k + 1) % n]):
                raise ScenarioError(
                    f"vertices {k} and {(k + 1) % n} are the same point: expected the corners "
                    "of a simple polygon, in order around it",
                    key="vertices",
                )
        crossing = _crossing_edges(self.vertices)
        if crossing is not None:
            i, j = crossing
            raise ScenarioError(
                f"the polygon's edges {i} and {j} (from vertex {i} and from vertex {j}) meet: "
                "expected the corners of a simple polygon, in order around it",
                key="vertices",
            )

    def contains(self, sites):
        p = np.asarray(sites, dtype=float).reshape(-1, 2)
        px, py = p[:, 0], p[:, 1]
        a, b = self.vertices, np.roll(self.vertices, -1, axis=0)
        inside = np.zeros(len(p), dtype=bool)
        # even-odd rule: count the edges crossed by the ray from each centre towards +x
        for (ax, ay), (bx, by) in zip(a, b, strict=True):
            if ay == by:
                continue  # a horizontal edge: the ray never crosses it
            spans = (ay > py) != (by > py)
            x_cross = ax + (py - ay) * (bx - ax) / (by - ay)
            inside ^= spans & (px < x_cross)
        return inside

    def outline(self, extent):
        return [np.vstack([self.vertices, self.vertices[:1]])]


def _crossing_edges(v: np.ndarray) -> tuple[int, int] | None:
    """The first pair of edges of the closed polygon ``v`` (no two consecutive corners the
    same) that touch, other than neighbours at their shared corner, or None if it is simple.
    Edge k runs from v[k] to v[k + 1]."""
    n = len(v)
    a, b = v, np.roll(v, -1, axis=0)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                # neighbours share one corner; they meet elsewhere only if they fold back
                if _cross(b[i] - a[i], b[j] - a[j]) == 0 and np.dot(b[i] - a[i], b[j] - a[j]) < 0:
                    return i, j
                continue
            if _segments_touch(a[i], b[i], a[j], b[j]):
                return i, j
    return None


def _cross(u: np.ndarray, w: np.ndarray) -> float:
    return float(u[0] * w[1] - u[1] * w[0])


def _segments_touch(p, q, r, s) -> bool:
    """Whether the closed segments pq and rs share a point."""
    d1, d2 = np.sign(_cross(q - p, r - p)), np.sign(_cross(q - p, s - p))
    d3, d4 = np.sign(_cross(s - r, p - r)), np.sign(_cross(s - r, q - r))
    if d1 * d2 < 0 and d3 * d4 < 0:
        return True  # they cross
    # otherwise they touch only if an end point of one lies on the other
    return any(
        d == 0 and np.all(np.minimum(a, b) <= c) and np.all(c <= np.maximum(a, b))
        for a, b, c, d in ((p, q, r, d1), (p, q, s, d2), (r, s, p, d3), (r, s, q, d4))
    )


@hookimpl
def register_regions(register):
    register(Polygon)
