"""Every sample to disk as the run goes (``granplug.app.store``): memory independent of the run's
length, nothing lost if the run stops, and read back lazily with
``granplug.app.store.load_samples``.
"""

from __future__ import annotations

import numpy as np

from granplug import Observer, Option, hookimpl
from granplug.app.store import SampleWriter


class Store(Observer):
    """Writes the full state at every ``every``-th sample into the folder ``path``."""

    name = "store"
    options = {
        "path": Option(str, "samples", "folder of the sample store (inside the output folder)"),
        "every": Option(
            int, 1, "keep every n-th sample", check=lambda n: n >= 1, expect="an integer ≥ 1"
        ),
    }

    def on_start(self, system, problem):
        self.every = self.opts["every"]
        self.k = 0
        meta = {"nq": system.nq, "n_beads": system.n_beads}
        arrays = {
            "position": system.geometry.sites,
            "material": np.array([m.name for m in system.bead_materials]),
        }
        self.writer = SampleWriter(self.path("path"), problem.u0.size, meta, arrays)

    def on_sample(self, t, state):
        if self.k % self.every == 0:
            self.writer.append(t, np.asarray(state.u))
        self.k += 1

    def on_finish(self, solution):
        self.writer.close()


@hookimpl
def register_observers(register):
    register(Store)
