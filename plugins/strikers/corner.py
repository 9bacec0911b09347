"""One striker at a corner bead, moving along the inward bisector of the two edges that meet
there, towards the basin's centre (docs/model.md, "corner")."""

from __future__ import annotations

from typing import TYPE_CHECKING

from granplug import Option, Striker, hookimpl

if TYPE_CHECKING:
    from granplug.physics.system import SystemBuilder


class CornerStriker(Striker):
    """A free sphere hitting a corner bead along the corner's inward bisector."""

    name = "corner"
    options = {
        "corner": Option(
            str,
            "left",
            "the struck corner (the basin lists its corners; "
            "hexagon: left, right, upper-left, upper-right, lower-left, "
            "lower-right)",
        ),
    }

    def apply(self, builder: SystemBuilder) -> None:
        """Add the striker to ``builder``: target the corner bead, direction its bisector."""
        corner = builder.geometry.corner(self.opts.get("corner", "left"), key="corner")
        builder.add_striker(corner.bead, corner.direction, self.v0, at=self.at, kind=self.name)


@hookimpl
def register_strikers(register):
    register(CornerStriker)
