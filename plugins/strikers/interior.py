"""The interior six-wall striker (paper §4, docs/model.md): the bead at ``site`` is replaced by six
flat walls, one facing each neighbour where the removed bead touched it. Each wall has the
removed bead's mass, moves along its own normal starting at v0 outwards, pushes its neighbour by
the wall law (wall material = the removed bead's) and is pushed back; when it comes back to its
initial position moving inwards it freezes there, an event located by the integrator. With beads
of their own sizes, the removed bead's radius places the walls (each at the removed bead's
surface, so a smaller neighbour starts with its gap) and its mass is the walls'; the neighbours
are the removed bead's potential contacts (gap within the skin)."""

from __future__ import annotations

import numpy as np

from granplug import Option, Striker, hookimpl
from granplug.errors import ScenarioError
from granplug.options import is_point


class Interior(Striker):
    """Six walls bursting out of the site of a removed interior bead."""

    name = "interior"
    options = {
        "site": Option(
            list,
            [0.0, 0.0],
            "the bead nearest [x, y] (m) is replaced",
            check=is_point,
            expect="a point [x, y] in m",
        ),
    }

    def apply(self, builder):
        g = builder.geometry
        if self.at != 0.0:
            raise ScenarioError("an interior striker starts at t = 0", key="at")
        point = np.asarray(self.opts["site"], dtype=float)
        target = g.nearest_site(point)
        if np.hypot(*(g.sites[target] - point)) > g.radius:
            raise ScenarioError(
                f"no bead within one radius of {self.opts['site']} (m): the "
                "site is outside the basin",
                key="site",
            )
        neighbours = g.neighbours(target)
        if len(neighbours) != 6:
            raise ScenarioError(
                f"the bead nearest {self.opts['site']} has {len(neighbours)} neighbours, not 6: "
                "an interior striker needs a site inside the crystal, off the boundary",
                key="site",
            )
        material = builder.bead_materials[target]
        radius = float(g.bead_radii[target])
        mass = material.sphere_mass(radius)
        builder.remove_bead(target)
        for b in neighbours:
            d = g.sites[b] - g.sites[target]
            dist = float(np.hypot(*d))
            normal = d / dist  # from the removed site towards neighbour b
            builder.add_moving_wall(
                int(b),
                (float(normal[0]), float(normal[1])),
                self.v0,
                mass=mass,
                material=material,
                gap=dist - radius,  # the wall stands where the removed bead's surface was
                kind=self.name,
            )


@hookimpl
def register_strikers(register):
    register(Interior)
