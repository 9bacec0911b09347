"""One striker at the middle bead of an edge (or at the bead nearest ``site``), moving along the
edge's inward normal turned by ``angle`` degrees (docs/model.md, "angled").

Sign convention: a positive ``angle`` turns the normal clockwise as seen with x to the right and
y up. The top edge's inward normal (0, −1) turned by θ is (−sin θ, −cos θ): at +30° the striker
moves down and to the left.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from granplug_plugins.strikers.single import Single

from granplug import Option, hookimpl

if TYPE_CHECKING:
    from granplug.physics.system import SystemBuilder

MAX_ANGLE = 90.0
"""|angle| must stay below this (degrees): at 90° the striker would move along the edge."""


def _acute(angle: float) -> bool:
    return abs(angle) < MAX_ANGLE


def turn_clockwise(v: tuple[float, float], degrees: float) -> tuple[float, float]:
    """``v`` rotated clockwise by ``degrees`` (x right, y up), as a tuple."""
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1])


class Angled(Single):
    """A free sphere hitting one boundary bead at ``angle`` degrees from the edge's inward
    normal (positive = clockwise)."""

    name = "angled"
    options = {
        **Single.options,
        "angle": Option(
            float,
            0.0,
            "degrees from the edge's inward normal, positive = clockwise (x right, y up)",
            check=_acute,
            expect=f"an angle in degrees with |angle| < {MAX_ANGLE:g}",
        ),
    }

    def apply(self, builder: SystemBuilder) -> None:
        """Add the striker to ``builder``: target the edge's middle bead (or the edge bead
        nearest ``site``), direction the inward normal turned clockwise by ``angle`` (checked
        with the other options, also for a striker made in Python)."""
        target, normal = self.target(builder)
        direction = turn_clockwise(normal, self.opts["angle"])
        builder.add_striker(target, direction, self.v0, at=self.at, kind=self.name)


@hookimpl
def register_strikers(register):
    register(Angled)
