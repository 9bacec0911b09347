"""Kinetic and total energy over time, streamed to ``energy.csv`` (and ``energy.png``)."""

from __future__ import annotations

import numpy as np

from granplug import Observer, Option, hookimpl
from granplug.app.observers import batch_total_energy, dpi_option, picture_option
from granplug.atomic import atomic_path
from granplug.physics.measures import energy_drift


class Energy(Observer):
    """Records the basin's kinetic energy and the total energy at every sample; writes a CSV
    (t in s, energies in J) and a plot, and reports the maximum kinetic energy and the energy
    drift (measured between the events that change the energy on purpose)."""

    name = "energy"
    options = {
        "path": Option(str, "energy.csv", "CSV file of t, kinetic and total energy"),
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
        self.event_times: list[float] = []

    def on_sample(self, t, state):
        self.t.append(t)
        self.ke.append(state.kinetic_energy)
        self.te.append(state.total_energy)

    def on_samples(self, ts, us):
        # a batch at once: kinetic energy as one product, the potential energy of every row
        # in one compiled loop (System.total_energy over a stack), computed once per batch
        # for every observer that asks (the rerun recording logs it too)
        self.t.extend(ts.tolist())
        self.ke.extend(np.atleast_1d(self.system.kinetic_energy(us)).tolist())
        self.te.extend(batch_total_energy(self.system, us).tolist())

    def on_event(self, event):
        self.event_times.append(event.t)

    def on_finish(self, solution):
        data = np.column_stack([self.t, self.ke, self.te])
        self.out.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path("path")) as tmp:
            np.savetxt(
                tmp, data, delimiter=",", header="t_s,kinetic_energy_J,total_energy_J", comments=""
            )
        if self.opts["plot"]:
            from granplug.app.pictures import energy_plot

            energy_plot(
                np.asarray(self.t),
                {"kinetic": np.asarray(self.ke), "total": np.asarray(self.te)},
                self.path("plot"),
                drift="total",
                event_times=self.event_times,
                dpi=self.opts["dpi"],
            )

    def result(self):
        if not self.t:
            return {}
        return {
            "max_kinetic_energy": float(np.max(self.ke)),
            "energy_drift": energy_drift(np.asarray(self.te), np.asarray(self.t), self.event_times),
        }


@hookimpl
def register_observers(register):
    register(Energy)
