"""The disc region: the beads within a radius of a point."""

from __future__ import annotations

from granplug import Option, Region, hookimpl
from granplug.options import REQUIRED, positive
from granplug.physics.regions import centre_option, circle_outline, distance_from


class Disc(Region):
    """The centres c with |c − ``centre``| < ``radius``."""

    name = "disc"
    options = {
        "centre": centre_option("the disc's centre [x, y], m"),
        "radius": Option(
            float, REQUIRED, "the disc's radius, m", check=positive, expect="a radius > 0 (m)"
        ),
    }

    def contains(self, sites):
        return distance_from(sites, self.opts["centre"]) < self.opts["radius"]

    def outline(self, extent):
        return [circle_outline(self.opts["centre"], self.opts["radius"])]


@hookimpl
def register_regions(register):
    register(Disc)
