"""The paper's snapshot figure: |v| of every bead at chosen times, drawn as coloured discs.

Memory: one speed per bead per panel time, whatever the number of samples.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from granplug import Observer, Option, hookimpl
from granplug.app.observers import dpi_option, picture_option

from . import look, look_options, title_of

PAPER_TIMES = [0.275e-3, 0.525e-3, 0.775e-3, 1.20e-3, 1.50e-3, 10.0e-3]


def _times_ok(times) -> bool:
    return all(
        isinstance(t, int | float) and not isinstance(t, bool) and np.isfinite(t) and t >= 0
        for t in times
    )


def _close(t: float, target: float) -> bool:
    return abs(t - target) <= 1e-12 + 1e-9 * target


def _us(t: float) -> str:
    """``t`` (s) in µs for a file name: 0.275e-3 -> "275", 5e-7 -> "0.5"."""
    return f"{t * 1e6:.6g}"


class Snapshots(Observer):
    """Keeps |v| (m/s) of every bead at the panel ``times`` (or its spin |ω|R, ``colour``)
    and draws them, one panel per time
    reached (the paper's Fig. WaveHexUpOnestriker by default), on one shared colour scale or
    one per panel (``scale``), lettered (a), (b), ... (``letters``), with the outline of every
    material region drawn over the beads (or, for a crystal of several materials given bead by
    bead, the line where they meet). The format (PNG, PDF, SVG) follows the file's suffix.
    Times beyond the run's end are left out; if none was reached, nothing is written."""

    name = "snapshots"
    options = {
        "times": Option(
            list,
            PAPER_TIMES,
            "times of the panels, s",
            check=_times_ok,
            expect="a list of times ≥ 0 (s)",
        ),
        "path": picture_option(
            "snapshots.png", "picture of the panels: .png, .pdf or .svg", optional=False
        ),
        "each": Option(
            bool, False, "also write one picture per time, snapshot_<t in µs>us.<path's suffix>"
        ),
        "ncols": Option(int, 3, "panels per row", check=lambda n: n >= 1, expect="an integer ≥ 1"),
        "dpi": dpi_option(),
        "letters": Option(bool, True, "letter the panels (a), (b), ... before their times"),
        "scale": Option(
            str,
            "shared",
            "colour scale: 'shared' (0 to the fastest bead of all panels, one colour bar) or "
            "'panel' (each panel to its own fastest bead, one colour bar each)",
            check=lambda s: s in ("shared", "panel"),
            expect="'shared' or 'panel'",
        ),
        "colour": Option(
            str,
            "speed",
            "what the discs' colours show: 'speed' (|v|, m/s) or 'spin' (|ω|R, the speed of a "
            "bead's surface about its centre, m/s; zero without friction)",
            check=lambda s: s in ("speed", "spin"),
            expect="'speed' or 'spin'",
        ),
        "arrows": Option(
            str,
            "first",
            "where the strikers' arrows are drawn: 'first' (the first panel, where the strike "
            "starts the wave), 'all' panels or 'none'",
            check=lambda s: s in ("first", "all", "none"),
            expect="'first', 'all' or 'none'",
        ),
        **look_options(),
        "outline": Option(
            bool,
            True,
            "draw the outline of every material region, clipped to the crystal (without "
            "regions: the line between beads of different materials, if any)",
        ),
    }

    @property
    def times(self) -> list[float]:
        """The panel times (s), sorted, without repeats."""
        return [float(t) for t in np.unique(np.asarray(self.opts["times"], dtype=float))]

    def wanted_times(self, t_end):
        return [t for t in self.times if t <= t_end]

    def on_start(self, system, problem):
        self.system = system
        g = system.geometry
        self.sites, self.radius = g.sites, g.bead_radii  # each disc at its own size
        # what the pictures need of the walls and strikers, as plain data (the painter
        # process draws them without importing the physics)
        self.walls = [
            SimpleNamespace(start=np.array(w.start), end=np.array(w.end)) for w in g.walls
        ]
        self.strikers = [
            SimpleNamespace(target=int(s.target), direction=np.array(s.direction, dtype=float))
            for s in system.strikers
        ]
        names = [m.name for m in system.bead_materials]
        self.outlines = np.zeros((0, 2, 2))
        self.outline_label = None
        kinds = " | ".join(dict.fromkeys(names))
        if self.opts["outline"] and system.regions:
            from granplug.app.outlines import region_outlines

            self.outlines = region_outlines(system.regions, g.sites, g.radius)
            self.outline_label = f"outlines of the material regions ({kinds})"
        elif self.opts["outline"] and len(set(names)) > 1:
            from granplug.app.outlines import material_outlines

            self.outlines = material_outlines(g.sites, g.radius, names)
            self.outline_label = f"where the materials meet ({kinds})"
        self.targets = self.times
        # panel index -> (|t - target|, speeds): a sample saved twice within the tolerance
        # (grid time and requested time a rounding apart) keeps the nearer one.
        self.captured: dict[int, tuple[float, np.ndarray]] = {}

    def on_sample(self, t, state):
        for k, target in enumerate(self.targets):
            if not _close(t, target):
                continue
            gap = abs(t - target)
            if k not in self.captured or gap < self.captured[k][0]:
                self.captured[k] = (gap, self._values(state.u))

    def on_samples(self, ts, us):
        # only the rows near a panel time are looked at (_close over the whole batch at once)
        near = np.zeros(len(ts), dtype=bool)
        for target in self.targets:
            near |= np.abs(ts - target) <= 1e-12 + 1e-9 * target
        for m in np.flatnonzero(near):
            t = float(ts[m])
            for k, target in enumerate(self.targets):
                if _close(t, target):
                    gap = abs(t - target)
                    if k not in self.captured or gap < self.captured[k][0]:
                        self.captured[k] = (gap, self._values(us[m]))

    def _values(self, u: np.ndarray) -> np.ndarray:
        """What the discs show at state ``u``, per bead (m/s): |v|, or the spin |ω|R."""
        if self.opts["colour"] == "spin":
            radii = self.system.sphere_radius[: self.system.n_beads]
            return np.abs(self.system.angular_velocity(u)) * radii
        return np.array(self.system.speed(u), copy=True)

    def reached(self) -> list[tuple[float, np.ndarray]]:
        """(panel time in s, the colour's value per bead in m/s) of every panel time the run
        reached."""
        return [(self.targets[k], self.captured[k][1]) for k in sorted(self.captured)]

    def on_finish(self, solution):
        panels = self.reached()
        if not panels:
            return
        self.out.mkdir(parents=True, exist_ok=True)
        draw = {
            "walls": self.walls,
            "strikers": self.strikers,
            "dpi": self.opts["dpi"],
            "outlines": self.outlines,
            "outline_label": self.outline_label,
            "label": r"$|\omega| R$ (m/s)" if self.opts["colour"] == "spin" else "$|v|$ (m/s)",
            "arrows": self.opts["arrows"],
            **look(self),
        }
        times = [t for t, _ in panels]
        speeds = np.array([v for _, v in panels])
        self.draw(
            "granplug.app.pictures:snapshot_panels",
            self.sites,
            self.radius,
            times,
            speeds,
            self.path("path"),
            ncols=self.opts["ncols"],
            letters=self.opts["letters"],
            scale=self.opts["scale"],
            title=title_of(self),
            **draw,
        )
        if self.opts["each"]:
            suffix = self.path("path").suffix.lower()
            for t, v in panels:
                self.draw(
                    "granplug.app.pictures:snapshot_panels",
                    self.sites,
                    self.radius,
                    [t],
                    v[None, :],
                    self.out / f"snapshot_{_us(t)}us{suffix}",
                    **draw,
                )


@hookimpl
def register_observers(register):
    register(Snapshots)
