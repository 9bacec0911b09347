"""The wave-front speed of docs/model.md, measured as the run goes (memory: 10 numbers a sample)."""

from __future__ import annotations

import json

import numpy as np

from granplug import Observer, Option, hookimpl
from granplug.app.observers import dpi_option, picture_option
from granplug.atomic import write_text
from granplug.physics.measures import (
    FRONT_LAST_ROW,
    batch_row_maxima,
    first_peak_time,
    front_speed,
    row_maxima,
    row_members,
)

from . import look, look_options, title_of


class Front(Observer):
    """Tracks m_k(t), the largest |v| in row k (rows counted along the first striker's
    direction from its target's row), for k = 1..10; writes ``front.json`` with the speed
    9h/(t_10 − t_1) in m/s and each row's first-peak time, and ``plot``, the arrival time of
    each row against its number with the measured speed's line."""

    name = "front"
    rows_known: bool | None = None  # set by validate: whether the strikes share a direction
    options = {
        "path": Option(str, "front.json", "JSON file with the front speed and row times"),
        "plot": picture_option(
            "front.png",
            "picture of each row's arrival time against the row, with the front speed: "
            ".png, .pdf or .svg ('' for none)",
        ),
        "dpi": dpi_option(),
        **look_options(),
    }

    def on_start(self, system, problem):
        self.system = system
        self.radius = system.geometry.radius
        self.rows = None
        directions = {tuple(np.round(s.direction, 12)) for s in system.strikers}
        if len(directions) == 1:  # defined for strikes sharing one direction (docs/model.md)
            s = system.strikers[0]
            self.rows = system.rows_from(s.target, s.direction)
            self.members = row_members(self.rows)
        self.t: list[float] = []
        self.m: list[np.ndarray] = []  # blocks of (k, 10) row maxima

    def on_sample(self, t, state):
        if self.rows is not None:
            self.t.append(t)
            self.m.append(row_maxima(state.speed, self.rows)[None, :])

    def on_samples(self, ts, us):
        if self.rows is not None:  # the row maxima of a whole batch, in one compiled pass
            self.t.extend(ts.tolist())
            self.m.append(batch_row_maxima(us, self.system.nq, self.members))

    def maxima(self) -> np.ndarray:
        """(T, 10) m_k(t) of every sample so far, m/s."""
        if not self.m:
            return np.zeros((0, FRONT_LAST_ROW))
        if len(self.m) > 1:
            self.m = [np.concatenate(self.m)]
        return self.m[0]

    def speed(self) -> float:
        if self.rows is None or len(self.t) < 3:
            return float("nan")
        return front_speed(np.asarray(self.t), self.maxima(), self.radius)

    def on_finish(self, solution):
        t = np.asarray(self.t)
        m = self.maxima()
        times = [first_peak_time(t, m[:, k]) for k in range(m.shape[1])] if len(t) else []
        speed = self.speed()
        self.out.mkdir(parents=True, exist_ok=True)
        write_text(
            self.path("path"),
            json.dumps(
                {
                    "front_speed": speed if np.isfinite(speed) else None,
                    "row_peak_times": [x if np.isfinite(x) else None for x in times],
                },
                indent=2,
            ),
        )
        if self.opts["plot"] and self.rows is not None:
            self.draw(
                "granplug.app.pictures:arrival_plot",
                times,
                self.path("plot"),
                row_spacing=float(np.sqrt(3.0) * self.radius),
                speed=speed if np.isfinite(speed) else None,
                dpi=self.opts["dpi"],
                title=title_of(self, "wave front: arrival time per row"),
                **look(self),
            )

    def outputs(self):
        out = super().outputs()
        if self.rows_known is False:  # strikers in several directions: no rows, no picture
            out.pop("plot", None)
        return out

    def validate(self, system):
        directions = {tuple(np.round(s.direction, 12)) for s in system.strikers}
        self.rows_known = len(directions) == 1
        super().validate(system)

    def result(self):
        s = self.speed()
        return {"front_speed": s} if np.isfinite(s) else {}


@hookimpl
def register_observers(register):
    register(Front)
