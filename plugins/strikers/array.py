"""One striker per bead of an edge, all with the same speed and the edge's inward normal
(docs/model.md "array"; 11 strikers on an edge of the paper's hexagon)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from granplug import Option, Striker, hookimpl

if TYPE_CHECKING:
    from granplug.physics.system import SystemBuilder


class Array(Striker):
    """A row of free spheres, one hitting each bead of an edge perpendicularly to it. The
    spheres touch only their own targets: neighbouring strikers do not push each other."""

    name = "array"
    options = {
        "edge": Option(str, "top", "the struck edge (every one of its beads is a target)"),
    }

    def apply(self, builder: SystemBuilder) -> None:
        """Add one striker per bead of the edge to ``builder``, each at ``v0`` (m/s) along the
        edge's inward normal."""
        edge = builder.geometry.edge(self.opts.get("edge", "top"), key="edge")
        for bead in edge.beads:
            builder.add_striker(bead, edge.normal, self.v0, at=self.at, kind=self.name)


@hookimpl
def register_strikers(register):
    register(Array)
