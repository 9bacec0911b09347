"""An ellipse of another bead material: a region shape for ``[[materials.regions]]``."""

from __future__ import annotations

import math

import numpy as np
from granplug import Option, Region
from granplug.options import REQUIRED, is_point
from granplug.physics.regions import centre_option


def _semi_axes_ok(v: list) -> bool:
    return is_point(v) and v[0] > 0 and v[1] > 0


class Ellipse(Region):
    """The centres c inside the ellipse about ``centre`` with semi-axes ``semi_axes`` = [a, b]
    (m), its a-axis turned ``angle`` degrees anticlockwise from +x: (c′_x/a)² + (c′_y/b)² < 1,
    c′ = c − centre in the ellipse's own axes. An open set: a centre on the ellipse is
    outside."""

    name = "ellipse"
    options = {
        "centre": centre_option("the ellipse's centre [x, y], m"),
        "semi_axes": Option(
            list,
            REQUIRED,
            "the semi-axes [a, b], m: a along the ellipse's first axis, b across it",
            check=_semi_axes_ok,
            expect="two lengths [a, b] > 0 (m)",
        ),
        "angle": Option(float, 0.0, "the first axis's angle from +x, anticlockwise, degrees"),
    }

    def _axes(self) -> tuple[np.ndarray, np.ndarray]:
        phi = math.radians(self.opts["angle"])
        return np.array([math.cos(phi), math.sin(phi)]), np.array([-math.sin(phi), math.cos(phi)])

    def contains(self, sites):
        d = np.asarray(sites, dtype=float).reshape(-1, 2) - np.asarray(self.opts["centre"])
        u, w = self._axes()
        a, b = self.opts["semi_axes"]
        return (d @ u / a) ** 2 + (d @ w / b) ** 2 < 1.0

    def outline(self, extent):
        t = np.linspace(0.0, 2.0 * math.pi, 361)
        u, w = self._axes()
        a, b = self.opts["semi_axes"]
        points = np.outer(a * np.cos(t), u) + np.outer(b * np.sin(t), w)
        return [np.asarray(self.opts["centre"], dtype=float) + points]
