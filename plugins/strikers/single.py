"""One striker at the middle bead of an edge (or at the bead nearest ``site``), moving along the
edge's inward normal (MODEL.md "single")."""

from __future__ import annotations

from granplug import Option, Striker, hookimpl
from granplug.errors import ScenarioError


def _is_point(p) -> bool:
    return len(p) == 2 and all(isinstance(x, int | float) for x in p)


class Single(Striker):
    """A free sphere hitting one boundary bead perpendicularly to its edge."""

    name = "single"
    options = {
        "edge": Option(str, "top", "the struck edge (its middle bead is the target)"),
        "site": Option(
            list,
            None,
            "instead of the middle bead, the bead nearest [x, y] (m)",
            check=_is_point,
            expect="a point [x, y] in m",
        ),
    }

    def apply(self, builder):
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
        builder.add_striker(target, edge.normal, self.v0, at=self.at, kind=self.name)


@hookimpl
def register_strikers(register):
    register(Single)
