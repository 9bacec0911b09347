"""One striker at the middle bead of an edge (or at the bead nearest ``site``), moving along the
edge's inward normal (docs/model.md, "single")."""

from __future__ import annotations

from granplug import Option, Striker, hookimpl
from granplug.errors import ScenarioError
from granplug.options import is_point


class Single(Striker):
    """A free sphere hitting one boundary bead perpendicularly to its edge."""

    name = "single"
    options = {
        "edge": Option(str, "top", "the struck edge (its middle bead is the target)"),
        "site": Option(
            list,
            None,
            "instead of the middle bead, the bead nearest [x, y] (m)",
            check=is_point,
            expect="a point [x, y] in m",
        ),
    }

    def target(self, builder) -> tuple[int, tuple[float, float]]:
        """The struck bead (the edge's middle one, or the edge bead nearest ``site``) and the
        edge's inward unit normal."""
        g = builder.geometry
        edge = g.edge(self.opts["edge"], key="edge")
        target = edge.middle
        if self.opts["site"] is not None:
            target = g.nearest_site(self.opts["site"])
            if target not in edge.beads:
                raise ScenarioError(
                    f"site {self.opts['site']} is nearest bead {target}, which is not on edge "
                    f"{self.opts['edge']!r}",
                    key="site",
                )
        return target, edge.normal

    def apply(self, builder):
        target, normal = self.target(builder)
        builder.add_striker(target, normal, self.v0, at=self.at, kind=self.name)


@hookimpl
def register_strikers(register):
    register(Single)
