"""The energy ledger over time, streamed to ``energy.csv`` (and ``energy.png``): kinetic, total
(kinetic + elastic) and dissipated energy."""

from __future__ import annotations

import numpy as np

from granplug import Observer, Option, hookimpl
from granplug.app.observers import batch_total_energy, dpi_option, picture_option
from granplug.atomic import atomic_path
from granplug.physics.measures import energy_drift


class Energy(Observer):
    """Records the basin's kinetic energy, the total (mechanical) energy and the energy the
    dissipative forces have taken out (0 with conservative laws) at every sample; writes a CSV
    (t in s, energies in J) and a plot, and reports the maximum kinetic energy, the dissipated
    energy and the drift of the ledger total + dissipated, which the model conserves
    (measured between the events that change the energy on purpose)."""

    name = "energy"
    options = {
        "path": Option(str, "energy.csv", "CSV file of t, kinetic, total and dissipated energy"),
        "plot": picture_option(
            "energy.png",
            "picture of the energies and the total's relative drift: .png, .pdf or .svg "
            "('' for none)",
        ),
        "dpi": dpi_option(),
    }

    def on_start(self, system, problem):
        self.system = system
        self.t: list[float] = []
        self.ke: list[float] = []
        self.te: list[float] = []
        self.we: list[float] = []
        self.event_times: list[float] = []

    def on_sample(self, t, state):
        self.t.append(t)
        self.ke.append(state.kinetic_energy)
        self.te.append(state.total_energy)
        self.we.append(float(self.system.dissipated_energy(state.u)))

    def on_samples(self, ts, us):
        # a batch at once: kinetic energy as one product, the potential energy of every row
        # in one compiled loop (System.total_energy over a stack), computed once per batch
        # for every observer that asks (the rerun recording logs it too)
        self.t.extend(ts.tolist())
        self.ke.extend(np.atleast_1d(self.system.kinetic_energy(us)).tolist())
        self.te.extend(batch_total_energy(self.system, us).tolist())
        self.we.extend(np.atleast_1d(self.system.dissipated_energy(us)).tolist())

    def on_event(self, event):
        self.event_times.append(event.t)

    def on_finish(self, solution):
        data = np.column_stack([self.t, self.ke, self.te, self.we])
        self.out.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path("path")) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(COLUMNS), comments="")
        if self.opts["plot"]:
            from granplug.app.pictures import energy_plot

            series, drift = ledger_series(self.ke, self.te, self.we, self.system.dissipative)
            energy_plot(
                np.asarray(self.t),
                series,
                self.path("plot"),
                drift=drift,
                event_times=self.event_times,
                dpi=self.opts["dpi"],
            )

    def result(self):
        if not self.t:
            return {}
        ledger = np.asarray(self.te) + np.asarray(self.we)
        return {
            "max_kinetic_energy": float(np.max(self.ke)),
            "energy_dissipated": self.we[-1],
            "energy_drift": energy_drift(ledger, np.asarray(self.t), self.event_times),
        }


COLUMNS = ("t_s", "kinetic_energy_J", "total_energy_J", "dissipated_energy_J")
"""energy.csv's columns: time, the beads' kinetic energy, the total (mechanical) energy of
every body and contact, and the energy the dissipative forces have taken out."""


def ledger_series(kinetic, total, dissipated, dissipative: bool) -> tuple[dict, str]:
    """What the energy picture draws (name -> energies) and the name whose drift it shows: the
    kinetic and total energy, and for a dissipative crystal the dissipated energy and the
    ledger total + dissipated too (the conserved quantity)."""
    series = {"kinetic": np.asarray(kinetic), "total": np.asarray(total)}
    if not dissipative:
        return series, "total"
    series["dissipated"] = np.asarray(dissipated)
    series["total + dissipated"] = series["total"] + series["dissipated"]
    return series, "total + dissipated"


@hookimpl
def register_observers(register):
    register(Energy)
