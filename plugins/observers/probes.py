"""Time series of chosen beads (the paper's Figs. velocity and accel), to ``probes.csv`` and
``probes.png``.

For each probed bead and sample: |v| (m/s), the velocity (vx, vy) (m/s) and the acceleration
along the strike direction ü·η (m/s²), η the first striker's unit direction (into the basin).
The acceleration comes from the contact forces at the sample, a = F/M, not from differencing
velocities. Memory: four numbers per probed bead per sample, whatever the crystal's size.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from granplug import Observer, Option, ScenarioError, hookimpl
from granplug.app.observers import dpi_option, picture_option

from . import look, look_options, title_of

if TYPE_CHECKING:
    from granplug import ODEProblem, Solution, State
    from granplug.physics.system import System


def _indices(value: list) -> bool:
    return all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in value)


def _points(value: list) -> bool:
    return all(
        isinstance(p, list)
        and len(p) == 2
        and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in p
        )
        for p in value
    )


def _direction(value: list) -> bool:
    return value == [] or (_points([value]) and math.hypot(*value) > 0)


class Probes(Observer):
    """Records |v|, (vx, vy) and ü·η of the chosen beads at every sample.

    Beads are chosen by any of ``beads`` (indices of the built system's beads; an interior
    striker's removed bead renumbers those after it), ``sites`` (points [x, y] in m: the bead
    nearest each, which must lie within one bead radius), ``row`` (k ≥ 1: every bead of row k,
    rows counted along the first striker's direction from its target's row, row 1, as for the
    front speed) and ``line`` (n ≥ 1: the first n beads on the strike line, the straight line
    from the first striker's target along its direction, in order along it). The union is
    probed, in that order, each bead once. With none of them given, every bead of the strike
    line is probed. ``direction`` replaces η (default: the first striker's direction; a run
    without strikers must give it).

    Writes ``path`` (CSV: ``t_s``, then per bead ``bead<i>_speed_m_s``, ``bead<i>_vx_m_s``,
    ``bead<i>_vy_m_s``, ``bead<i>_accel_m_s2``) and ``plot`` (|v| and ü·η against t in ms, one
    line per bead, two panels). Bad choices raise :class:`~granplug.ScenarioError` at the key
    from :meth:`select`, which ``on_start`` calls.
    """

    name = "probes"
    options = {
        "beads": Option(
            list,
            [],
            "indices of the beads to probe",
            check=_indices,
            expect="a list of bead indices (integers ≥ 0)",
        ),
        "sites": Option(
            list,
            [],
            "points [x, y] (m): the bead nearest each, within one radius",
            check=_points,
            expect="a list of points [x, y] (m)",
        ),
        "row": Option(
            int,
            0,
            "probe every bead of row k along the strike direction (row 1 = "
            "the struck bead's row; 0 for none)",
            check=lambda k: k >= 0,
            expect="a row number ≥ 1, or 0 for none",
        ),
        "line": Option(
            int,
            0,
            "probe the first n beads on the strike line from the struck bead (0 for none)",
            check=lambda n: n >= 0,
            expect="a number of beads ≥ 0",
        ),
        "direction": Option(
            list,
            [],
            "unit vector η of the acceleration's direction ([] for the first striker's)",
            check=_direction,
            expect="a non-zero vector [x, y], or [] for the striker's",
        ),
        "path": Option(str, "probes.csv", "CSV file of the time series"),
        "plot": picture_option(
            "probes.png", "picture of |v| and the acceleration: .png, .pdf or .svg ('' for none)"
        ),
        "dpi": dpi_option(),
        **look_options(),
    }

    # --- choosing the beads ---------------------------------------------------------------
    def select(self, system: System) -> np.ndarray:
        """Indices of the probed beads of ``system``, in order; sets :attr:`eta`, the unit
        direction of the recorded acceleration. Raises :class:`~granplug.ScenarioError` whose
        ``key`` is the offending option (``beads``, ``sites``, ``row``, ``line`` or
        ``direction``) for an index, point or row that names no bead of this system."""
        g = system.geometry
        n, radius = g.n_beads, g.radius
        striker = system.strikers[0] if system.strikers else None
        if self.opts["direction"]:
            d = np.asarray(self.opts["direction"], dtype=float)
            self.eta = d / np.hypot(*d)
        elif striker is not None:
            self.eta = np.asarray(striker.direction, dtype=float)
        else:
            raise ScenarioError(
                "probes: the run has no striker, so the acceleration needs an "
                "explicit direction [x, y]",
                key="direction",
            )
        chosen: list[int] = []
        for i in self.opts["beads"]:
            if not 0 <= i < n:
                raise ScenarioError(
                    f"probes: no bead {i} in this basin: its {n} beads are numbered 0 to {n - 1}",
                    key="beads",
                )
            chosen.append(int(i))
        for x, y in self.opts["sites"]:
            dist = np.hypot(g.sites[:, 0] - x, g.sites[:, 1] - y)
            i = int(np.argmin(dist))
            if dist[i] > radius * (1 + 1e-9):
                raise ScenarioError(
                    f"probes: no bead within one radius ({radius:.6g} m) of the site [{x:g}, "
                    f"{y:g}] m; the nearest, bead {i} at [{g.sites[i, 0]:.6g}, "
                    f"{g.sites[i, 1]:.6g}] m, is {dist[i]:.6g} m away",
                    key="sites",
                )
            chosen.append(i)
        k, count = self.opts["row"], self.opts["line"]
        if (k or count) and striker is None:
            raise ScenarioError(
                "probes: the run has no striker to count rows or a strike line from",
                key="row" if k else "line",
            )
        if k:
            members = np.nonzero(system.rows_from(striker.target, striker.direction) == k)[0]
            if not len(members):
                rows = system.rows_from(striker.target, striker.direction)
                raise ScenarioError(
                    f"probes: no bead in row {k}: the rows along the strike "
                    f"direction are 1 to {int(rows.max())}",
                    key="row",
                )
            eta = np.asarray(striker.direction, dtype=float)
            across = (g.sites[members] - g.sites[striker.target]) @ np.array([-eta[1], eta[0]])
            chosen.extend(int(i) for i in members[np.argsort(across, kind="stable")])
        line = strike_line(system) if striker is not None else np.zeros(0, dtype=int)
        if count:
            if count > len(line):
                raise ScenarioError(
                    f"probes: the strike line has only {len(line)} beads, not {count}", key="line"
                )
            chosen.extend(int(i) for i in line[:count])
        if not chosen:
            if not len(line):
                raise ScenarioError(
                    "probes: choose beads (beads, sites, row or line): the run "
                    "has no striker whose strike line could be the default",
                    key="beads",
                )
            chosen = [int(i) for i in line]
        return np.asarray(list(dict.fromkeys(chosen)), dtype=np.intp)

    # --- the observer hooks -----------------------------------------------------------------
    def validate(self, system: System) -> None:
        super().validate(system)
        self.select(system)

    def on_start(self, system: System, problem: ODEProblem) -> None:
        self.system = system
        self.beads = self.select(system)
        self.rows = (
            system.rows_from(system.strikers[0].target, system.strikers[0].direction)[self.beads]
            if system.strikers
            else None
        )
        self.nq = system.nq
        self.force = np.zeros(self.nq)
        # a = F / M: M of bead i is the mass of its x coordinate, masses[2i]
        self.inv_mass = 1.0 / system.masses[2 * self.beads]
        self.t: list[float] = []
        self.rows_data: list[np.ndarray] = []

    def on_sample(self, t: float, state: State) -> None:
        s = self.system
        # the whole state: a dissipative law's forces depend on the velocities too
        s.kernels.forces(np.ascontiguousarray(state.u), self.force, s.data)
        f = self.force.reshape(-1)[: 2 * s.n_beads].reshape(-1, 2)[self.beads]
        accel = (f @ self.eta) * self.inv_mass
        v = state.velocity[self.beads]
        row = np.empty((len(self.beads), 4))
        row[:, 0] = np.hypot(v[:, 0], v[:, 1])
        row[:, 1:3] = v
        row[:, 3] = accel
        self.t.append(t)
        self.rows_data.append(row)

    def series(self) -> dict[str, np.ndarray]:
        """The recorded series: ``t`` (T,) in s, ``beads`` (K,) indices, and (T, K) arrays
        ``speed`` and ``vx``, ``vy`` in m/s and ``accel`` (ü·η) in m/s²."""
        k = len(self.beads)
        data = np.asarray(self.rows_data).reshape(len(self.t), k, 4)
        return {
            "t": np.asarray(self.t),
            "beads": self.beads.copy(),
            "speed": data[:, :, 0],
            "vx": data[:, :, 1],
            "vy": data[:, :, 2],
            "accel": data[:, :, 3],
        }

    def labels(self) -> list[str]:
        """One legend label per probed bead: "bead 5 (row 3)"."""
        if self.rows is None:
            return [f"bead {i}" for i in self.beads]
        return [f"bead {i} (row {r})" for i, r in zip(self.beads, self.rows, strict=True)]

    def on_finish(self, solution: Solution) -> None:
        s = self.series()
        k = len(self.beads)
        columns = [s["t"][:, None]]
        header = ["t_s"]
        block = np.stack([s["speed"], s["vx"], s["vy"], s["accel"]], axis=2).reshape(-1, 4 * k)
        columns.append(block)
        for i in self.beads:
            header += [
                f"bead{i}_speed_m_s",
                f"bead{i}_vx_m_s",
                f"bead{i}_vy_m_s",
                f"bead{i}_accel_m_s2",
            ]
        self.out.mkdir(parents=True, exist_ok=True)
        np.savetxt(
            self.path("path"),
            np.hstack(columns),
            delimiter=",",
            header=",".join(header),
            comments="",
        )
        if self.opts["plot"] and len(s["t"]):
            labels = self.labels()
            self.draw(
                "granplug.app.pictures:probe_panels",
                s["t"],
                dict(zip(labels, s["speed"].T, strict=True)),
                dict(zip(labels, s["accel"].T, strict=True)),
                self.path("plot"),
                dpi=self.opts["dpi"],
                title=title_of(self),
                **look(self),
            )


def strike_line(system: System) -> np.ndarray:
    """Beads on the first striker's strike line, in order along it from the struck bead: those
    whose centre lies within half a radius of the line through the target along η, ahead of
    the target (the target first). Empty without strikers."""
    if not system.strikers:
        return np.zeros(0, dtype=np.intp)
    s = system.strikers[0]
    g = system.geometry
    eta = np.asarray(s.direction, dtype=float)
    rel = g.sites - g.sites[s.target]
    along = rel @ eta
    off = np.abs(rel @ np.array([-eta[1], eta[0]]))
    on = np.nonzero((off <= 0.5 * g.radius) & (along >= -1e-9 * g.radius))[0]
    return on[np.argsort(along[on], kind="stable")].astype(np.intp)


@hookimpl
def register_observers(register: Callable[[type[Observer]], None]) -> None:
    register(Probes)
