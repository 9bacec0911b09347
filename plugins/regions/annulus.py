"""The annulus region: the beads between two circles about one point."""

from __future__ import annotations

from granplug import Option, Region, ScenarioError, hookimpl
from granplug.options import REQUIRED, non_negative, positive
from granplug.physics.regions import centre_option, circle_outline, distance_from


class Annulus(Region):
    """The centres c with ``inner_radius`` < |c − ``centre``| < ``outer_radius``."""

    name = "annulus"
    options = {
        "centre": centre_option("the centre [x, y] of both circles, m"),
        "inner_radius": Option(
            float,
            0.0,
            "radius of the inner circle, m",
            check=non_negative,
            expect="a radius ≥ 0 (m)",
        ),
        "outer_radius": Option(
            float,
            REQUIRED,
            "radius of the outer circle, m",
            check=positive,
            expect="a radius > 0 (m)",
        ),
    }

    def __init__(self, **options):
        super().__init__(**options)
        inner, outer = self.opts["inner_radius"], self.opts["outer_radius"]
        if not outer > inner:
            raise ScenarioError(
                f"{outer!r} is not allowed: expected a radius > inner_radius = {inner!r} m",
                key="outer_radius",
            )

    def contains(self, sites):
        d = distance_from(sites, self.opts["centre"])
        return (d > self.opts["inner_radius"]) & (d < self.opts["outer_radius"])

    def outline(self, extent):
        centre, inner = self.opts["centre"], self.opts["inner_radius"]
        lines = [circle_outline(centre, self.opts["outer_radius"])]
        return lines + ([circle_outline(centre, inner)] if inner > 0 else [])


@hookimpl
def register_regions(register):
    register(Annulus)
