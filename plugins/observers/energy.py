"""The energy ledger over time, streamed to ``energy.csv`` (and ``energy.png``): kinetic, total
(kinetic + elastic) and dissipated energy, with the rotation's and the friction's parts."""

from __future__ import annotations

import numpy as np

from granplug import Observer, Option, hookimpl
from granplug.app.observers import batch_total_energy, dpi_option, picture_option
from granplug.atomic import atomic_path
from granplug.physics.measures import energy_drift

from . import look, look_options, title_of

COLUMNS = (
    "t_s",
    "kinetic_energy_J",
    "total_energy_J",
    "dissipated_energy_J",
    "rotational_energy_J",
    "friction_work_J",
)
"""energy.csv's columns: time; the beads' kinetic energy of translation (the paper's); the
total mechanical energy of every body and contact (rotation included); the energy the
dissipative forces have taken out; and of these, the spheres' kinetic energy of rotation and
the friction's share of the dissipated energy (both 0 without friction)."""


class Energy(Observer):
    """Records the energy ledger at every sample: the basin's kinetic energy, the total
    (mechanical) energy and the energy the dissipative forces have taken out (0 with
    conservative, frictionless laws), with the rotation's and the friction's parts; writes a
    CSV (t in s, energies in J) and a plot, and reports the maximum kinetic energy, the
    dissipated energy (and the friction's part) and the drift of the ledger total +
    dissipated, which the model conserves (measured between the events that change the energy
    on purpose)."""

    name = "energy"
    options = {
        "path": Option(str, "energy.csv", "CSV file of t and the energy ledger (COLUMNS)"),
        "plot": picture_option(
            "energy.png",
            "picture of the energies and the total's relative drift: .png, .pdf or .svg "
            "('' for none)",
        ),
        "dpi": dpi_option(),
        **look_options(),
    }

    def on_start(self, system, problem):
        self.system = system
        self.t: list[float] = []
        self.rows: list[np.ndarray] = []  # (k, 5) blocks of the ledger, COLUMNS[1:]
        self.event_times: list[float] = []

    def on_sample(self, t, state):
        self.on_samples(np.array([t]), state.u[None, :])

    def on_samples(self, ts, us):
        # a batch at once: the potential energy of every row in one compiled loop
        # (System.total_energy over a stack), computed once per batch for every observer that
        # asks (the rerun recording logs it too)
        s = self.system
        self.t.extend(ts.tolist())
        block = np.empty((len(ts), len(COLUMNS) - 1))
        block[:, 0] = np.atleast_1d(s.kinetic_energy(us))
        block[:, 1] = batch_total_energy(s, us)
        block[:, 2] = np.atleast_1d(s.dissipated_energy(us))
        block[:, 3] = np.atleast_1d(s.rotational_energy(us))
        block[:, 4] = np.atleast_1d(s.friction_work(us))
        self.rows.append(block)

    def on_event(self, event):
        self.event_times.append(event.t)

    def ledger(self) -> np.ndarray:
        """(T, 5) the recorded energies, J, in the order of COLUMNS[1:]."""
        return np.vstack(self.rows) if self.rows else np.zeros((0, len(COLUMNS) - 1))

    def on_finish(self, solution):
        energies = self.ledger()
        data = np.column_stack([self.t, energies])
        self.out.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path("path")) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(COLUMNS), comments="")
        if self.opts["plot"]:
            series, drift = ledger_series(energies, self.system)
            self.draw(
                "granplug.app.pictures:energy_plot",
                np.asarray(self.t),
                series,
                self.path("plot"),
                drift=drift,
                event_times=self.event_times,
                dpi=self.opts["dpi"],
                title=title_of(self, "energies"),
                **look(self),
            )

    def result(self):
        if not self.t:
            return {}
        e = self.ledger()
        ledger = e[:, 1] + e[:, 2]
        out = {
            "max_kinetic_energy": float(np.max(e[:, 0])),
            "energy_dissipated": float(e[-1, 2]),
            "energy_drift": energy_drift(ledger, np.asarray(self.t), self.event_times),
        }
        if self.system.n_rot:
            out["energy_friction"] = float(e[-1, 4])
            out["max_rotational_energy"] = float(np.max(e[:, 3]))
        return out


def ledger_series(energies: np.ndarray, system) -> tuple[dict, str]:
    """What the energy picture draws (name -> energies) from ``energies`` (T, 5) in the order
    of COLUMNS[1:], and the name whose drift it shows: the kinetic and total energy; with
    friction the rotational energy; and for a dissipative crystal the dissipated energy (with
    the friction's part, if there is friction and another dissipation) and the ledger total +
    dissipated, the conserved quantity."""
    series = {"kinetic": energies[:, 0], "total": energies[:, 1]}
    if system.n_rot:
        series["rotational"] = energies[:, 3]
    if not system.dissipative:
        return series, "total"
    series["dissipated"] = energies[:, 2]
    if system.n_rot and system.n_work > 1:
        series["of which by friction"] = energies[:, 4]
    series["total + dissipated"] = energies[:, 1] + energies[:, 2]
    return series, "total + dissipated"


@hookimpl
def register_observers(register):
    register(Energy)
