"""The half-plane region: the beads on one side of a straight line (the paper's two-material
crystals, §5)."""

from __future__ import annotations

import numpy as np

from granplug import Option, Region, hookimpl
from granplug.physics.regions import line_outline, normal_option, unit_normal


class HalfPlane(Region):
    """The centres c with c·n̂ > ``offset``, n̂ the normalised ``normal``."""

    name = "half-plane"
    options = {
        "normal": normal_option("a vector [nx, ny] pointing into the region (normalised)"),
        "offset": Option(float, 0.0, "the boundary line is c·n̂ = offset, m"),
    }

    def __init__(self, **options):
        super().__init__(**options)
        self.normal = unit_normal(self.opts["normal"])

    def contains(self, sites):
        return np.asarray(sites, dtype=float) @ self.normal > self.opts["offset"]

    def outline(self, extent):
        return line_outline(self.normal, self.opts["offset"], extent)


@hookimpl
def register_regions(register):
    register(HalfPlane)
