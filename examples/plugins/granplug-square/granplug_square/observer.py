"""The arrival observer: when the wave first reaches every bead, written to ``arrival.csv``."""

from __future__ import annotations

import csv

import numpy as np
from granplug import Observer, Option


class Arrival(Observer):
    """For every bead, the first time (s) its speed exceeds ``threshold`` (m/s), NaN if it
    never does.

    The time is interpolated linearly between the two saved samples that bracket the crossing
    (a bead already faster than the threshold at the first sample arrives then). The observer
    keeps two numbers per bead (the previous speed and the arrival time), whatever the run's
    length. ``arrival.csv`` has one row per bead: ``bead`` (its index), ``x``, ``y`` (its
    site, m) and ``arrival_time`` (s, ``nan`` if never).
    """

    name = "arrival"
    options = {
        "threshold": Option(
            float,
            1e-3,
            "speed a bead must exceed to count as reached, m/s",
            check=lambda v: v > 0,
            expect="a speed > 0 (m/s)",
        ),
        "path": Option(str, "arrival.csv", "CSV file of the arrival times"),
    }

    def on_start(self, system, problem):
        self.sites = np.array(system.geometry.sites)
        self.arrival = np.full(system.n_beads, np.nan)
        self.t_prev: float | None = None
        self.s_prev = np.zeros(system.n_beads)

    def on_sample(self, t, state):
        speed = state.speed  # valid during this call only: the comparison copies what it needs
        threshold = self.opts["threshold"]
        new = np.isnan(self.arrival) & (speed > threshold)
        if new.any():
            if self.t_prev is None:
                self.arrival[new] = t
            else:
                s0, s1 = self.s_prev[new], speed[new]
                frac = (threshold - s0) / (s1 - s0)  # s0 ≤ threshold < s1
                self.arrival[new] = self.t_prev + np.clip(frac, 0.0, 1.0) * (t - self.t_prev)
        self.t_prev = t
        self.s_prev[:] = speed

    def on_finish(self, solution):
        self.out.mkdir(parents=True, exist_ok=True)
        with self.path("path").open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["bead", "x", "y", "arrival_time"])
            for i, ((x, y), t) in enumerate(zip(self.sites, self.arrival, strict=True)):
                writer.writerow([i, repr(float(x)), repr(float(y)), repr(float(t))])

    def result(self):
        """``arrived_beads``: how many beads the wave reached (for ``metrics.json``)."""
        return {"arrived_beads": int(np.count_nonzero(np.isfinite(self.arrival)))}
