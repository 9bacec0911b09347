"""The band region: the beads between two parallel straight lines (a layer)."""

from __future__ import annotations

import numpy as np

from granplug import Option, Region, hookimpl
from granplug.options import REQUIRED, positive
from granplug.physics.regions import line_outline, normal_option, unit_normal


class Band(Region):
    """The centres c with ``offset`` < c·n̂ < ``offset`` + ``width``, n̂ the normalised
    ``normal``: a layer of that width whose lower edge (along n̂) is the line c·n̂ =
    ``offset``."""

    name = "band"
    options = {
        "normal": normal_option("a vector [nx, ny] across the band (normalised)"),
        "offset": Option(float, 0.0, "the band's lower edge is the line c·n̂ = offset, m"),
        "width": Option(
            float, REQUIRED, "the band's width along n̂, m", check=positive, expect="a width > 0 (m)"
        ),
    }

    def __init__(self, **options):
        super().__init__(**options)
        self.normal = unit_normal(self.opts["normal"])

    def contains(self, sites):
        s = np.asarray(sites, dtype=float) @ self.normal - self.opts["offset"]
        return (s > 0.0) & (s < self.opts["width"])

    def outline(self, extent):
        low = self.opts["offset"]
        return line_outline(self.normal, low, extent) + line_outline(
            self.normal, low + self.opts["width"], extent
        )


@hookimpl
def register_regions(register):
    register(Band)
