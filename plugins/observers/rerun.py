"""A recording of the run for the Rerun viewer: bead positions, velocities, energies and
events on a ``sim_time`` timeline (s), saved to an ``.rrd`` file or streamed to a viewer.

Entities (coordinates in m, as in the basin's geometry):

- ``crystal/walls``: the walls, static line segments;
- ``crystal/labels``: the walls' names, each three bead radii outside the middle of its wall,
  moved along the wall where a striker starts there, drawn for basins of up to
  :data:`SHOWN_LABELS` walls (else, like a striker's label, shown on hover);
- ``crystal/beads``: bead centres, radii (each bead's own, if the basin gives them) and a
  colour for |v| on a fixed viridis scale whose top is the wave's speed scale
  (:func:`wave_speed_scale`; its static ``AnyValues`` also hold the basin's nominal radius
  ``bead_radius_m``, each bead's ``bead_radii_m`` when they differ, and the bead sites at
  t = 0, ``site_x_m`` and ``site_y_m``, so
  :func:`granplug.app.recording.load_recording` gives exact displacements' reference). The
  centres are the static sites unless option ``displacement`` logs every sample's: a bead
  moves micrometres, about a thousandth of its radius in the paper's strikes, which no view
  of the crystal shows, and the per-sample centres would be a third of the file;
- ``crystal/beads`` also holds each bead's label (static: its index and site (x, y) in mm,
  drawn only on hover) and, unless option ``hover_speed`` is off, its |v| every sample as
  the per-bead component ``speed_m_s`` (float32, m/s, within one colour step, v_max/256).
  Rerun 0.46's hover tooltip names the bead's index (``/crystal/beads[i]``) but lists
  neither; both are the bead's own components in the file;
- ``crystal/colorbar`` and ``crystal/colorbar_ticks``: the colour scale beside the basin,
  right of its rightmost bead: :data:`COLORBAR_STEPS` thick segments from 0 (bottom, at the
  lowest bead's height) to ``v_max`` (top, the highest bead's), and five labels in m/s
  (static);
- ``crystal/strikers``: the exterior strikers' centres (their own radii, orange), logged only
  if the system has strikers; a striker that starts later waits parked behind its target;
- ``crystal/moving_walls``: one segment per moving wall (interior striker), two bead radii
  long through the point of the wall's line nearest the bead it pushes, logged only if the
  system has moving walls; a frozen wall stays put;
- ``crystal/velocity``: one arrow per bead from its site (its centre at t = 0, logged once,
  for the same reason), its velocity times ``arrow_scale_s`` (s), rounded as option
  ``precision`` says (static ``velocity_precision_m_s``: every recorded velocity is within it
  of the solver's);
- ``energy/kinetic`` and ``energy/total``: the energies, J; with a dissipative law also
  ``energy/dissipated``, the energy its dissipative forces have taken out, J; with friction
  also ``energy/rotational``, the spheres' kinetic energy of rotation, J;
- ``crystal/spin`` (with friction only): a dot at each bead's site coloured by its spin ωR
  (m/s, the speed of its surface about its centre), blue clockwise, red counter-clockwise, on
  the scale ±``v_max``; ``spin/max``: the largest |ω|R over the beads, m/s;
- ``probes/bead_<i>/speed``: |v| of each bead ``i`` of option ``probe_beads``, m/s, so one
  bead can be plotted over time;
- ``front/row_max``: m_k(t), the largest |v| in row k (m/s) for the front-speed rows k = 1..10
  of docs/model.md, one series per row (only when the strikes share one direction);
- ``front/arrival/rows`` and ``front/arrival/fit``, logged when the run ends: row k at t_k, the
  time of m_k's first peak (the arrival row against time), and the straight line of the front
  speed 9h/(t_10 − t_1) through (t_1, 1) and (t_10, 10);
- ``events``: the callbacks that fired; a run without any gets one line, "no events in this
  run", at its start time (logged when the run ends; the events view lists no static rows);
- ``info/scenario``, ``info/strikers`` and ``info/scales``: the resolved scenario, the
  strikers' initial state and what the colours and arrow lengths mean (also static
  ``AnyValues`` on ``crystal/beads`` and ``crystal/velocity``); ``info/front``, at the end, the
  front speed and each row's arrival time;
- ``info/view``: static ``AnyValues``: ``view_time_s``, the time to look at first (the
  front's arrival in the crystal's middle row, or option ``view_time``), ``view_time_field``,
  the same as the viewer's time field takes it (``0.42ms``), ``playback_speed``, and, once
  the front is measured, ``crossing_s`` (its time across the crystal) and ``front_middle_s``;
- ``info/run``: static ``AnyValues`` ``status`` (``running`` while the run goes on, then
  ``complete``, ``failed`` or ``interrupted``), ``t_reached_s``, ``samples`` and the
  solver's ``message``.

Every static a reader needs is written (and, for a saved file, flushed) before the first
sample, so a file cut short anywhere after that point still loads up to its last whole sample.
The layout (blueprint) is sent after them; a saved run sends it again when it ends, with the
front plots' time axis narrowed to the front's passage through rows 1 to 10. Its time panel is
on ``sim_time`` and plays from the start, looping, at a speed that takes the front across the
crystal in option ``crossing`` seconds (4 s) of wall time; until the run's end has measured the
front, at one that plays the whole run in 15 times that. Rerun's blueprint has no field for the
time cursor: ``granplug view`` prints the time to type into the viewer's time field.

Samples are sent with one ``send_columns`` call per entity every ``batch`` samples, so a run
of many samples costs a few calls per batch, not one per bead or sample. The states are not
copied: as a batch of samples arrives, one compiled pass writes the bead centres, arrows and
colours straight into the Arrow memory of the block being filled, and the energies come from
the compiled potential kernel over the batch (computed once for this observer and the energy
observer, see :func:`granplug.app.observers.batch_total_energy`). Each column goes to Rerun as a
ready Arrow array of the component's own type (see ``_column``); Rerun's own thread encodes,
compresses and writes them.
:func:`granplug.app.recording.load_recording` reads a saved recording back into arrays.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from granplug import Observer, Option, ScenarioError, hookimpl
from granplug.app.observers import batch_total_energy
from granplug.app.store import quantum
from granplug.options import positive
from granplug.physics.measures import (
    FRONT_LAST_ROW,
    batch_row_maxima,
    first_peak_time,
    front_speed,
    row_members,
)

if TYPE_CHECKING:
    import pyarrow as pa
    import rerun as rr
    import rerun.blueprint as rrb

    from granplug import Event, ODEProblem, Solution, State
    from granplug.physics.system import System

MODES = ("save", "spawn", "connect")
TIMELINE = "sim_time"
RUN_ENTITY = "info/run"
VIEW_ENTITY = "info/view"
SPEED_COMPONENT = "speed_m_s"
"""The per-bead |v| (m/s) on ``crystal/beads``, one float32 a bead a sample."""
COLORMAP = "viridis"
_LUT_SIZE = 256
_SCALARS = "Scalars:scalars"
_WALL_COLOR = 0x808080FF  # packed 0xRRGGBBAA
_ARROW_COLOR = 0xFFFFFFFF
_KINETIC_COLOR = 0x1F77B4FF
_TOTAL_COLOR = 0xD62728FF
_DISSIPATED_COLOR = 0x2CA02CFF
_ROTATIONAL_COLOR = 0x9467BDFF
SPIN_COLORMAP = "coolwarm"
"""The spin dots' colours: blue for clockwise (ω < 0), white for none, red counter-clockwise."""
_STRIKER_COLOR = 0xFF7F0EFF
_MOVING_WALL_COLOR = 0xE377C2FF
_LABEL_COLOR = 0xC8C8C8FF
WAVE_FACTOR = 3.0
"""The colour scale's top is this many times the equipartition speed (see wave_speed_scale)."""
LABEL_OFFSET = 3.0
"""Wall labels sit this many bead radii outside the middle of their wall."""
SHOWN_LABELS = 8
CROSSING_S = 4.0
"""By default the viewer plays the front across the crystal in this many seconds of wall time."""
COLORBAR_STEPS = 32
"""The colour bar beside the basin is this many coloured segments, from 0 to ``v_max``."""
"""Wall labels are drawn for basins of at most this many walls (the hexagon's 6, the
triangle's 3); the circle's 88 short walls would bury each other's: there they show on hover."""
_CRYSTAL = (
    "crystal/walls",
    "crystal/beads",
    "crystal/velocity",
    "crystal/strikers",
    "crystal/moving_walls",
    "crystal/labels",
    "crystal/colorbar",
    "crystal/colorbar_ticks",
)


def _bead_list(value: list) -> bool:
    return all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in value)


class _TimeColumn:
    """A ready Arrow column of times for ``send_columns`` (a ``rr.TimeColumnLike``)."""

    def __init__(self, timeline: str, times: pa.Array):
        self.timeline, self.times = timeline, times

    def timeline_name(self) -> str:
        return self.timeline

    def as_arrow_array(self) -> pa.Array:
        return self.times


def _sim_time(t: np.ndarray | list[float]) -> _TimeColumn:
    """A ``sim_time`` duration column for times ``t`` (s), rounded to the nanosecond."""
    import pyarrow as pa

    # Rerun truncates float seconds to ns (3e-6 s would land on 2999 ns): round first.
    ns, array = _arrow_empty((len(t),), np.int64)
    np.rint(np.asarray(t, dtype=float) * 1e9, out=ns, casting="unsafe")
    return _TimeColumn(TIMELINE, array.view(pa.duration("ns")))


def speed_colors(name: str = COLORMAP, n: int = _LUT_SIZE) -> np.ndarray:
    """(n,) uint32 packed 0xRRGGBBAA colours of matplotlib colormap ``name``, low to high.

    Kept in granplug's cache folder once computed (a file per colormap, size and matplotlib
    version, see :func:`granplug.physics.kernels.cache_dir`), so that a recording does not
    import matplotlib into the run's process (about 0.2 s) for three small tables."""
    path = _colors_file(name, n)
    if path is not None:
        try:
            cached = np.load(path, allow_pickle=False)
        except (OSError, ValueError):
            pass
        else:
            if cached.shape == (n,) and cached.dtype == np.uint32:
                return cached
    import matplotlib

    rgba = np.rint(matplotlib.colormaps[name](np.linspace(0.0, 1.0, n)) * 255).astype(np.uint32)
    lut = (rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3]
    if path is not None:
        from granplug.atomic import atomic_path

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp, open(tmp, "wb") as f:
                np.save(f, lut, allow_pickle=False)
        except OSError:  # a read-only cache: computed again next time
            pass
    return lut


def _colors_file(name: str, n: int):
    """Where :func:`speed_colors` keeps colormap ``name`` at ``n`` colours, or None (no cache
    folder, or no matplotlib version to key it by)."""
    import re

    from granplug.physics.kernels import cache_dir

    folder = cache_dir()
    version = _matplotlib_version()
    if folder is None or version is None or not re.fullmatch(r"[\w.+-]+", f"{name}{version}"):
        return None
    return folder.parent / "colormaps" / f"{name}-{n}-matplotlib-{version}.npy"


@functools.cache
def _matplotlib_version() -> str | None:
    """matplotlib's installed version, from its metadata (without importing it): looked up
    once per process (about 30 ms), not once per colour table."""
    import importlib.metadata

    try:
        return importlib.metadata.version("matplotlib")
    except importlib.metadata.PackageNotFoundError:
        return None


class Rerun(Observer):
    """Records the run for the Rerun viewer (see the module doc for what goes where).

    Bead colours map |v| linearly from 0 to ``v_max`` (m/s; faster beads get the top colour),
    by default the wave's speed scale (:func:`wave_speed_scale`); a bead moving at ``v_max``
    gets an arrow ``arrow`` bead radii long.
    """

    name = "rerun"
    options = {
        "path": Option(str, "run.rrd", "the .rrd file of mode 'save', in the output folder"),
        "mode": Option(
            str,
            "save",
            "'save' to the file, 'spawn' a viewer or 'connect' to one",
            check=lambda m: m in MODES,
            expect="one of " + ", ".join(MODES),
        ),
        "url": Option(
            str,
            "",
            "viewer URL for mode 'connect' ('' for Rerun's default, "
            "rerun+http://127.0.0.1:9876/proxy)",
        ),
        "every": Option(int, 1, "log every n-th sample", check=positive, expect="an integer ≥ 1"),
        "batch": Option(
            int,
            256,
            "samples per send_columns batch (bounds the memory held)",
            check=positive,
            expect="an integer ≥ 1",
        ),
        "v_max": Option(
            float,
            0.0,
            "speed at the top of the colour scale, m/s (0: the wave's speed scale, three "
            "times the speed at which the strikers' kinetic energy, shared equally, would "
            "move every bead)",
            check=lambda v: v >= 0,
            expect="a speed ≥ 0 (m/s)",
        ),
        "arrow": Option(
            float,
            2.0,
            "length of the velocity arrow of a bead moving at v_max, in bead radii",
            check=positive,
            expect="a length > 0",
        ),
        "displacement": Option(
            bool,
            False,
            "also log every sample's bead centres, so that load_recording returns "
            "displacements (off: beads are drawn at their sites, and the file is about a "
            "third smaller)",
        ),
        "precision": Option(
            float,
            1e-3,
            "velocity arrows rounded to within this fraction of v_max (the default is a "
            "quarter of one of the 256 colour steps; rounded arrows compress, and 1e-3 halves "
            "them); 0: as float32 holds them",
            check=lambda p: 0 <= p < 1,
            expect="a fraction ≥ 0 and < 1",
        ),
        "crossing": Option(
            float,
            CROSSING_S,
            "seconds of wall time in which the viewer plays the front across the crystal "
            "(sets the time panel's playback speed)",
            check=positive,
            expect="a duration > 0 (s)",
        ),
        "hover_speed": Option(
            bool,
            True,
            "also log each bead's |v| every sample (speed_m_s on crystal/beads, within a "
            "colour step), a component of each bead; a fifth of the file (off: only the "
            "colour says |v|)",
        ),
        "view_time": Option(
            float,
            0.0,
            "the time (s) the recording names as the one to look at first (info/view, and "
            "granplug view's hint); 0: the front's arrival in the crystal's middle row",
            check=lambda t: t >= 0,
            expect="a time ≥ 0 (s)",
        ),
        "probe_beads": Option(
            list,
            [],
            "bead indices whose |v| (m/s) is also logged as its own "
            "scalar series, probes/bead_<i>/speed",
            check=_bead_list,
            expect="a list of bead indices (integers ≥ 0)",
        ),
    }

    def outputs(self):
        return super().outputs() if self.opts["mode"] == "save" else {}

    def validate(self, system: System) -> None:
        super().validate(system)
        _probe_beads(self.opts["probe_beads"], system.n_beads)

    def on_start(self, system: System, problem: ODEProblem) -> None:
        import rerun as rr  # imported here: loading it costs ~0.4 s, paid only by runs using it

        g = system.geometry
        self.system = system
        self.n_beads = g.n_beads
        self.nq = system.nq
        self.dissipative = system.dissipative
        self.spinning = system.n_rot > 0
        self.bead_masses = system.masses[: 2 * g.n_beads]
        self._strikers_and_walls(system)
        self.probes = _probe_beads(self.opts["probe_beads"], g.n_beads)
        if self.opts["v_max"]:
            self.v_max, self.v_max_why = self.opts["v_max"], "option `v_max`"
        else:
            self.v_max, self.v_max_why = wave_speed_scale(system)
        self.arrow_scale = self.opts["arrow"] * g.radius / self.v_max
        self.centres = self.opts["displacement"]
        # Arrows rounded to multiples of a power of two: the velocities they stand for are
        # within precision v_max of the solver's (velocity_precision, m/s; 0 unrounded).
        precision = self.opts["precision"]
        self.quantum = quantum(precision, self.v_max * self.arrow_scale) if precision > 0 else 0.0
        self.velocity_precision = 0.5 * self.quantum / self.arrow_scale
        # the hover's |v|: within a colour step, v_max / 256 (rounded to a power of two m/s)
        self.speed_quantum = quantum(1.0 / _LUT_SIZE, self.v_max)
        self.front_members, self.front_rows, self.front_seen = _front_rows(system), 0, []
        if self.front_members is not None:
            self.front_rows = len(self.front_members[1]) - 1
        self.crystal_rows = _crystal_rows(system)
        # Until the front is measured (the run's end): the whole run in 15 crossings' time.
        self.t_end = float(problem.tspan[1])
        self.playback_speed = (self.t_end - float(problem.tspan[0])) / (15 * self.opts["crossing"])
        self.view_time = self.opts["view_time"] or float(problem.tspan[0])
        self.n_events, self.t_start = 0, float(problem.tspan[0])
        self.lut = speed_colors()
        self.site_flat = g.sites.reshape(-1)  # (2N,) x0, y0, x1, ... m
        self.samples = 0
        self._start_batches()

        # Not rr.init's global stream: several runs in one process each get their own.
        self.rec = rr.RecordingStream(application_id="granplug")
        mode = self.opts["mode"]
        if mode == "save":
            self.out.mkdir(parents=True, exist_ok=True)
            self.rec.save(self.path("path"))
        elif mode == "spawn":
            self.rec.spawn()
        else:
            self.rec.connect_grpc(self.opts["url"] or None)

        # First, so that any file holding this run's data says whether the run finished.
        self._log_status("running", problem.tspan[0])
        log = self.rec.log
        for entity in _CRYSTAL:
            # Rerun's 2D view draws y downwards; the basin's y points up.
            if entity == "crystal/strikers" and not len(self.striker_sphere):
                continue
            if entity == "crystal/moving_walls" and not len(self.mwall_dof):
                continue
            log(entity, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
        if len(self.striker_sphere):
            log(
                "crystal/strikers",
                rr.Points2D.from_fields(
                    radii=system.sphere_radius[self.striker_sphere],
                    colors=_STRIKER_COLOR,
                    # shown on hover only: drawn, a label would sit on its wall's label
                    labels=[f"{s.kind} striker → bead {s.target}" for s in system.strikers],
                    show_labels=False,
                    draw_order=35.0,
                ),
                static=True,
            )
        if len(self.mwall_dof):
            log(
                "crystal/moving_walls",
                rr.LineStrips2D.from_fields(
                    radii=0.1 * g.radius, colors=_MOVING_WALL_COLOR, draw_order=35.0
                ),
                static=True,
            )
        log(
            "crystal/walls",
            rr.LineStrips2D(
                [[w.start, w.end] for w in g.walls], radii=0.05 * g.radius, colors=_WALL_COLOR
            ),
            static=True,
        )
        if g.walls:
            # Labels on the strips would sit at the walls' middles, under the beads: each goes
            # on an invisible point outside its wall instead.
            log(
                "crystal/labels",
                rr.Points2D(
                    _label_sites(g, system.sphere_sites[self.striker_sphere]),
                    radii=0.0,
                    colors=_LABEL_COLOR,
                    labels=[w.name for w in g.walls],
                    show_labels=len(g.walls) <= SHOWN_LABELS,
                ),
                static=True,
            )
        self._log_colorbar(g)
        # Static radii hold for every time; colours (and, with option displacement, the
        # centres) are per sample. Static data wins over temporal in Rerun: the sites are
        # static only when no sample logs centres.
        # each disc at its size: one radius for all, or each bead's own
        radii = g.radius if g.radii is None else g.bead_radii.astype(np.float32)
        # Hovering a bead shows its label: its index and site (the hover's own coordinates
        # are the view's, y flipped); its |v| is the per-sample speed_m_s (see _send).
        hover = dict(radii=radii, labels=bead_labels(g.sites), show_labels=False)
        if self.centres:
            log("crystal/beads", rr.Points2D.from_fields(**hover), static=True)
        else:
            log(
                "crystal/beads",
                rr.Points2D.from_fields(positions=g.sites.astype(np.float32), **hover),
                static=True,
            )
        own = {} if g.radii is None else {"bead_radii_m": np.ascontiguousarray(g.bead_radii)}
        log(
            "crystal/beads",
            rr.AnyValues(
                **own,
                bead_radius_m=g.radius,
                colormap=COLORMAP,
                color_speed_min_m_s=0.0,
                color_speed_max_m_s=self.v_max,
                site_x_m=np.ascontiguousarray(g.sites[:, 0]),
                site_y_m=np.ascontiguousarray(g.sites[:, 1]),
            ),
            static=True,
        )
        log(
            "crystal/velocity",
            rr.AnyValues(
                arrow_scale_s=self.arrow_scale,
                # 0: float32's own rounding only (option precision = 0)
                velocity_precision_m_s=self.velocity_precision,
            ),
            static=True,
        )
        # Arrows are drawn below points by default, hidden under the beads; a shaft a tenth of
        # a bead thick stays visible when the whole crystal is in view.
        log(
            "crystal/velocity",
            rr.Arrows2D.from_fields(
                origins=g.sites.astype(np.float32),
                draw_order=40.0,
                colors=_ARROW_COLOR,
                radii=0.1 * g.radius,
            ),
            static=True,
        )
        log(
            "energy/kinetic",
            rr.SeriesLines(names="kinetic energy (J)", colors=_KINETIC_COLOR),
            static=True,
        )
        log(
            "energy/total",
            rr.SeriesLines(names="total energy (J)", colors=_TOTAL_COLOR),
            static=True,
        )
        if self.dissipative:
            log(
                "energy/dissipated",
                rr.SeriesLines(names="dissipated energy (J)", colors=_DISSIPATED_COLOR),
                static=True,
            )
        if self.spinning:
            self.spin_lut = speed_colors(SPIN_COLORMAP)
            self.spin_start = system.nq + int(system.arrays.rot_dof[0])
            self.bead_radii = np.asarray(system.sphere_radius[: g.n_beads], dtype=float)
            log(
                "crystal/spin",
                rr.Points2D.from_fields(
                    positions=g.sites.astype(np.float32),
                    radii=0.35 * self.bead_radii,
                    draw_order=45.0,
                ),
                static=True,
            )
            log(
                "crystal/spin",
                rr.AnyValues(
                    colormap=SPIN_COLORMAP,
                    color_spin_min_m_s=-self.v_max,
                    color_spin_max_m_s=self.v_max,
                ),
                static=True,
            )
            log("spin/max", rr.SeriesLines(names="max |ω|R (m/s)"), static=True)
            log(
                "energy/rotational",
                rr.SeriesLines(names="rotational energy (J)", colors=_ROTATIONAL_COLOR),
                static=True,
            )
        for i in self.probes:
            log(f"probes/bead_{i}/speed", rr.SeriesLines(names=f"bead {i} |v| (m/s)"), static=True)
        if self.front_rows:
            k = self.front_rows
            log(
                "front/row_max",
                rr.SeriesLines(
                    names=[f"row {r} max |v| (m/s)" for r in range(1, k + 1)],
                    colors=speed_colors("plasma", k + 1)[:k],  # no yellow: the last is row k
                ),
                static=True,
            )
        log(
            "info/scales",
            rr.TextDocument(self._scales_text(g), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        log(
            "info/scenario",
            rr.TextDocument(
                _scenario_text(self.scenario, system), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        log(
            "info/strikers",
            rr.TextDocument(_strikers_text(system), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        if mode == "save":
            # Everything a reader needs goes to the file before the first sample, so a file
            # cut anywhere after it still reads up to its last whole sample; the blueprint
            # (only the viewer's layout) follows.
            self.rec.flush()
        self._log_view()
        self.rec.send_blueprint(
            _blueprint(
                probes=bool(self.probes),
                front=bool(self.front_rows),
                playback_speed=self.playback_speed,
            ),
            make_active=False,
            make_default=True,
        )

    def on_sample(self, t: float, state: State) -> None:
        k = self.samples
        self.samples += 1
        if k % self.opts["every"]:
            return
        # state.u is valid only during this call: its columns are computed from it now
        self._take(np.array([t]), state.u[None, :], None)

    def on_samples(self, ts: np.ndarray, us: np.ndarray) -> None:
        """A batch of samples: the columns of every ``every``-th are computed from it at once,
        into the send blocks (same samples, same order as :meth:`on_sample`); the states
        themselves are not copied."""
        every = self.opts["every"]
        first = (-self.samples) % every  # index in this batch of the next kept sample
        self.samples += len(ts)
        if first >= len(ts):
            return
        if every == 1:  # the batch the energy observer also gets: its energy is computed once
            self._take(ts, us, batch_total_energy(self.system, us))
        else:
            self._take(ts[first::every], us[first::every], None)

    def on_event(self, event: Event) -> None:
        import rerun as rr

        self.n_events += 1
        info = ", ".join(f"{k} = {v}" for k, v in event.info.items())
        text = f"{event.name}[{event.index}] at t = {event.t:.9g} s" + (f": {info}" if info else "")
        self.rec.send_columns(
            "events",
            indexes=[_sim_time([event.t])],
            columns=rr.TextLog.columns(text=[text], level=["INFO"]),
        )

    def on_finish(self, solution: Solution) -> None:
        try:
            self._flush()
            status = {"Interrupted": "interrupted"}.get(
                solution.retcode, "complete" if solution.success else "failed"
            )
            # The status first: what follows (the front's arrival, the layout again: ~80 kB)
            # may not fit where a full disk stopped the run.
            self._log_status(status, solution.t_reached, solution.message)
            self._log_front()
            if not self.n_events:
                import rerun as rr

                # At the run's start (the events view does not list static entries), so it
                # is there whatever the time; logged when the run is over, once none came.
                self.rec.send_columns(
                    "events",
                    indexes=[_sim_time([self.t_start])],
                    columns=rr.TextLog.columns(text=["no events in this run"], level=["INFO"]),
                )
            # Raises if a viewer never answered (modes spawn and connect).
            self.rec.flush()
        finally:
            # Closing the sink writes the .rrd footer; without it the file stays incomplete
            # until the stream is garbage-collected.
            self.rec.disconnect()

    # --- internals ----------------------------------------------------------------------
    def _log_status(self, status: str, t_reached: float, message: str = "") -> None:
        """The run's state as the static ``info/run`` values: ``running`` (logged at the
        start, so a file whose run never finished says so), then ``complete``, ``failed`` or
        ``interrupted`` (SIGINT or SIGTERM)
        with the time reached (s), the number of samples sent and the solver's message."""
        import rerun as rr

        self.rec.log(
            RUN_ENTITY,
            rr.AnyValues(
                status=status,
                t_reached_s=float(t_reached),
                samples=-(-self.samples // self.opts["every"]),  # those recorded
                message=message,
            ),
            static=True,
        )

    def _start_batches(self) -> None:
        import pyarrow as pa

        b = self.opts["batch"]
        self.fill = 0
        self.block: dict[str, np.ndarray] | None = None  # the block being filled
        self.arrays: dict[str, pa.Array] = {}  # its columns, the same memory as Arrow arrays
        # Scratch reused from batch to batch: Rerun only ever gets arrays computed from them.
        self.t = np.empty(b)
        self.v2 = np.empty((b, 2 * self.n_beads))
        # Sample k's instances are rows offsets[k] to offsets[k + 1] of a column; a batch of
        # m samples uses the first m + 1. Held here for the whole run, so Rerun's writer never
        # frees them (see _arrow_empty).
        k = np.arange(b + 1, dtype=np.int32)
        self.offsets = {
            each: pa.array(k * each)
            for each in {
                self.n_beads,
                len(self.striker_sphere),
                len(self.mwall_dof),
                1,
                self.front_rows,
            }
        }
        # values per sample of each column
        self.per_sample = {
            "centres": 2 * self.n_beads,
            "arrows": 2 * self.n_beads,
            "colors": self.n_beads,
            "speeds": self.n_beads,
            "spin": self.n_beads,
            "strikers": 2 * len(self.striker_sphere),
            "segments": 4 * len(self.mwall_dof),
            "front": self.front_rows,
        }

    def _new_block(self) -> None:
        """Fresh Arrow memory for the next ``batch`` samples' columns (Rerun's writer frees
        each block once written, see _arrow_empty), as numpy arrays to compute into."""
        b, n = self.opts["batch"], self.n_beads
        shapes = {
            "centres": ((b, 2 * n if self.centres else 0), np.float32),
            "arrows": ((b, 2 * n), np.float32),
            "colors": ((b, n), np.uint32),
            "speeds": ((b, n if self.opts["hover_speed"] else 0), np.float32),
            "kinetic": ((b,), np.float64),
            "total": ((b,), np.float64),
        }
        if self.dissipative:
            shapes["dissipated"] = ((b,), np.float64)
        if self.spinning:
            shapes["spin"] = ((b, n), np.uint32)
            shapes["spin max"] = ((b,), np.float64)
            shapes["rotational"] = ((b,), np.float64)
        if s := len(self.striker_sphere):
            shapes["strikers"] = ((b, s, 2), np.float32)
        if w := len(self.mwall_dof):
            shapes["segments"] = ((b * w, 2, 2), np.float32)
        for bead in self.probes:
            shapes[f"probe {bead}"] = ((b,), np.float64)
        if self.front_rows:
            shapes["front"] = ((b, self.front_rows), np.float64)
        self.block, self.arrays = {}, {}
        for name, (shape, dtype) in shapes.items():
            self.block[name], self.arrays[name] = _arrow_empty(shape, dtype)

    def _take(self, ts: np.ndarray, us: np.ndarray, total: np.ndarray | None) -> None:
        """Samples ``us`` (k, n) at times ``ts`` (k,) s into the send blocks, each block sent
        once full; ``total`` is their total energy (J), if already known."""
        b = self.opts["batch"]
        start = 0
        while start < len(ts):
            if self.block is None:
                self._new_block()
            i = self.fill
            m = min(len(ts) - start, b - i)
            rows = slice(start, start + m)
            self._compute(i, ts[rows], us[rows], None if total is None else total[rows])
            self.fill += m
            start += m
            if self.fill == b:
                self._flush()

    def _compute(self, i: int, t: np.ndarray, u: np.ndarray, total: np.ndarray | None) -> None:
        """The columns of samples ``u`` (m, n) at times ``t`` (m,) s into rows i to i + m of
        the block: positions, colours, arrows and energies of the m samples at once, computed
        in float64 and rounded once into the block's float32 arrays."""
        m, n, nq = len(t), self.n_beads, self.nq
        blk = self.block
        rows = slice(i, i + m)
        self.t[rows] = t
        # centres, arrows, |v|² (kept: the kinetic energy is the block's), colours and the
        # hover's |v| (within a colour step) in one compiled pass over the m samples, the
        # same arithmetic as numpy's
        v2 = self.v2[rows]
        bad = _bead_columns(
            u,
            nq,
            n,
            self.site_flat,
            self.arrow_scale,
            self.quantum,
            (_LUT_SIZE - 1) / self.v_max,
            self.lut,
            blk["centres"][rows],
            blk["arrows"][rows],
            v2,
            blk["colors"][rows],
            blk["speeds"][rows],
            self.speed_quantum,
        )
        if bad:
            raise ValueError(f"{bad} bead speeds are not a number: no colour for them")
        blk["total"][rows] = self.system.total_energy(u) if total is None else total
        if self.dissipative:
            blk["dissipated"][rows] = self.system.dissipated_energy(u)
        if self.spinning:
            spin = u[:, self.spin_start : self.spin_start + n] * self.bead_radii  # ωR, m/s
            top = len(self.spin_lut) - 1
            level = np.clip(np.rint((spin / self.v_max + 1.0) * (0.5 * top)), 0, top)
            blk["spin"][rows] = self.spin_lut[level.astype(np.intp)]
            blk["spin max"][rows] = np.max(np.abs(spin), axis=1)
            blk["rotational"][rows] = self.system.rotational_energy(u)
        if s := len(self.striker_sphere):
            np.add(
                self.striker_site,
                u[:, self.striker_q].reshape(m, s, 2),
                out=blk["strikers"][rows],
                casting="same_kind",
            )
        if w := len(self.mwall_dof):
            blk["segments"][i * w : (i + m) * w] = self._wall_segments(u[:, self.mwall_dof])
        for bead in self.probes:
            np.sqrt(v2[:, 2 * bead] + v2[:, 2 * bead + 1], out=blk[f"probe {bead}"][rows])
        if self.front_rows:  # m_k(t) of rows 1..10, one compiled pass over those rows' beads
            blk["front"][rows] = batch_row_maxima(u, nq, self.front_members)

    def _flush(self) -> None:
        """Send the block's samples: one send_columns call per entity."""
        if self.fill:
            m, self.fill = self.fill, 0
            # ½ Σ M v² of the block's samples in one product over their v² (J)
            kinetic = self.block["kinetic"][:m]
            np.matmul(self.v2[:m], self.bead_masses, out=kinetic)
            kinetic *= 0.5
            if self.front_rows:  # kept for the arrival times at the end: 10 numbers a sample
                self.front_seen.append((self.t[:m].copy(), self.block["front"][:m].copy()))
            self._send(m)
            self.block = None
            if self.opts["mode"] == "save":
                # Rerun's writer thread only logs a full disk and drops the rest: stop the
                # run instead, with the recording whole up to its last written batch.
                # On a small file system _check_space waits for Rerun's writer first; the run's
                # end adds ~0.1 MB (status, front arrival, layout), which its reserve keeps.
                per_bead = 36 if self.opts["hover_speed"] else 32
                need = m * (per_bead * self.n_beads + 64 + 8 * self.front_rows)
                _check_space(self.path("path"), need, self.rec.flush)

    def _send(self, m: int) -> None:
        """Send the block's first ``m`` samples, every column already computed, as ready
        Arrow arrays (see _column)."""
        n = self.n_beads
        times = [_sim_time(self.t[:m])]
        send = self.rec.send_columns
        full = m == self.opts["batch"]

        def values(name: str):
            array = self.arrays[name]
            return array if full else array.slice(0, m * self.per_sample.get(name, 1))

        def offsets(each: int):
            return self.offsets[each].slice(0, m + 1)

        columns = [_column("Points2D:colors", values("colors"), offsets(n))]
        if self.opts["hover_speed"]:
            columns.append(_speed_column(values("speeds"), offsets(n)))
        if self.centres:
            columns.insert(0, _column("Points2D:positions", values("centres"), offsets(n)))
        send("crystal/beads", indexes=times, columns=columns)
        send(
            "crystal/velocity",
            indexes=times,
            columns=[_column("Arrows2D:vectors", values("arrows"), offsets(n))],
        )
        if s := len(self.striker_sphere):
            send(
                "crystal/strikers",
                indexes=times,
                columns=[_column("Points2D:positions", values("strikers"), offsets(s))],
            )
        if w := len(self.mwall_dof):
            send(
                "crystal/moving_walls",
                indexes=times,
                columns=[_column("LineStrips2D:strips", values("segments"), offsets(w))],
            )
        if self.spinning:
            send(
                "crystal/spin",
                indexes=times,
                columns=[_column("Points2D:colors", values("spin"), offsets(n))],
            )
            send(
                "spin/max",
                indexes=times,
                columns=[_column(_SCALARS, values("spin max"), offsets(1))],
            )
        energies = [
            "kinetic",
            "total",
            *(["dissipated"] if self.dissipative else []),
            *(["rotational"] if self.spinning else []),
        ]
        for name in energies:
            send(
                f"energy/{name}",
                indexes=times,
                columns=[_column(_SCALARS, values(name), offsets(1))],
            )
        for bead in self.probes:
            send(
                f"probes/bead_{bead}/speed",
                indexes=times,
                columns=[_column(_SCALARS, values(f"probe {bead}"), offsets(1))],
            )
        if k := self.front_rows:
            send(
                "front/row_max",
                indexes=times,
                columns=[_column(_SCALARS, values("front"), offsets(k))],
            )

    def _strikers_and_walls(self, system: System) -> None:
        """Index arrays of the exterior strikers and the moving walls into the state vector,
        and their reference geometry (m)."""
        self.striker_sphere = np.array([s.sphere for s in system.strikers], dtype=np.intp)
        # Striker s's centre: sphere_sites[s.sphere] + u[2 s.sphere : 2 s.sphere + 2].
        self.striker_site = system.sphere_sites[self.striker_sphere].reshape(-1, 2)
        self.striker_q = (2 * self.striker_sphere[:, None] + np.arange(2)).ravel()
        walls = system.moving_walls
        self.mwall_dof = np.array([w.dof for w in walls], dtype=np.intp)
        normal = np.array([w.normal for w in walls], dtype=float).reshape(-1, 2)
        # A wall's line, at displacement u[dof] along its normal, passes through
        # sites[bead] - (gap - u[dof]) normal: gap is the bead-to-wall distance at u = 0.
        self.mwall_normal = normal
        self.mwall_gap = np.asarray(system.arrays.mwall_gap, dtype=float)
        self.mwall_site = system.geometry.sites[[w.bead for w in walls]].reshape(-1, 2)
        tangent = np.column_stack([-normal[:, 1], normal[:, 0]])
        # The segment, two bead radii long, from -R to +R along the wall's line.
        self.mwall_half = system.geometry.radius * tangent

    def _wall_segments(self, q: np.ndarray) -> np.ndarray:
        """(m·M, 2, 2) float32 end points (m) of the M moving walls' segments for their
        displacements ``q`` (m, M) along their normals (m)."""
        foot = self.mwall_site - (self.mwall_gap - q)[..., None] * self.mwall_normal
        ends = np.stack([foot - self.mwall_half, foot + self.mwall_half], axis=-2)
        return ends.astype(np.float32).reshape(-1, 2, 2)

    def _log_front(self) -> None:
        """At the end: each front row's arrival time t_k (m_k's first peak, docs/model.md) as
        the series ``front/arrival/rows`` (row k at t_k), the front speed's line through
        (t_1, 1) and (t_10, 10), the ``info/front`` text, and (saved runs) the layout again with
        the front plots' time axis on the front's passage."""
        if not self.front_rows or not self.front_seen:
            return
        import rerun as rr

        t = np.concatenate([a for a, _ in self.front_seen])
        m = np.concatenate([b for _, b in self.front_seen])
        self.front_seen = [(t, m)]
        arrival = np.array([first_peak_time(t, m[:, k]) for k in range(m.shape[1])])
        rows = np.arange(1, len(arrival) + 1, dtype=float)
        found = np.isfinite(arrival)
        log = self.rec.log
        log(
            "front/arrival/rows",
            rr.SeriesPoints(names="arrival (row)", markers="circle"),
            static=True,
        )
        if found.any():
            self.rec.send_columns(
                "front/arrival/rows",
                indexes=[_sim_time(arrival[found])],
                columns=rr.Scalars.columns(scalars=rows[found]),
            )
        speed = front_speed(t, m, self.system.geometry.radius) if len(t) >= 3 else float("nan")
        if np.isfinite(speed):
            log(
                "front/arrival/fit",
                rr.SeriesLines(names=f"front speed {speed:.4g} m/s", colors=_TOTAL_COLOR),
                static=True,
            )
            self.rec.send_columns(
                "front/arrival/fit",
                indexes=[_sim_time([arrival[0], arrival[FRONT_LAST_ROW - 1]])],
                columns=rr.Scalars.columns(scalars=[1.0, float(FRONT_LAST_ROW)]),
            )
        log(
            "info/front",
            rr.TextDocument(_front_text(arrival, speed), media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        crossing = front_crossing(arrival, self.crystal_rows)
        if crossing is not None:
            self.crossing_s, self.middle_s = crossing
            self.playback_speed = self.crossing_s / self.opts["crossing"]
            if not self.opts["view_time"]:
                self.view_time = self.middle_s
            self._log_view()
        if self.opts["mode"] == "save" and found.any():
            # The front crosses rows 1..10 in a small part of a long run: its plots show that
            # part. make_active, since a viewer opening the file has already taken the first.
            self.rec.send_blueprint(
                _blueprint(
                    probes=bool(self.probes),
                    front=True,
                    front_until=1.25 * arrival[found].max(),
                    playback_speed=self.playback_speed,
                ),
                make_active=True,
                make_default=True,
            )

    def _log_view(self) -> None:
        """The static ``info/view`` values: ``view_time_s``, the time to look at first (the
        front's arrival in the middle row once measured, or option ``view_time``),
        ``view_time_field``, that time as the viewer's time field takes it (``0.31ms``),
        ``playback_speed`` (the time panel's, simulated seconds per second), and, once the
        front is measured, ``crossing_s`` and ``front_middle_s`` (s)."""
        import rerun as rr

        extra = {}
        if getattr(self, "crossing_s", None) is not None:
            extra = {"crossing_s": self.crossing_s, "front_middle_s": self.middle_s}
        self.rec.log(
            VIEW_ENTITY,
            rr.AnyValues(
                view_time_s=float(self.view_time),
                view_time_field=time_field(self.view_time),
                playback_speed=float(self.playback_speed),
                **extra,
            ),
            static=True,
        )

    def _log_colorbar(self, g) -> None:
        """The colour bar: :data:`COLORBAR_STEPS` coloured segments from 0 (bottom) to
        ``v_max`` (top) to the right of the basin, and tick labels in m/s beside them
        (static; see :func:`colorbar_geometry`)."""
        import rerun as rr

        bar = colorbar_geometry(g.sites, g.radius, self.v_max)
        levels = np.rint(np.linspace(0, _LUT_SIZE - 1, COLORBAR_STEPS)).astype(np.intp)
        # Thick line segments, not boxes: Rerun draws a 2-D box as its outline only.
        self.rec.log(
            "crystal/colorbar",
            rr.LineStrips2D(
                bar["segments"], radii=bar["half_width"], colors=self.lut[levels], draw_order=20.0
            ),
            static=True,
        )
        self.rec.log(
            "crystal/colorbar_ticks",
            rr.Points2D(
                bar["tick_sites"],
                radii=0.0,
                colors=_LABEL_COLOR,
                labels=bar["tick_labels"],
                show_labels=True,
            ),
            static=True,
        )

    def _scales_text(self, g) -> str:
        radius = g.radius
        rounded = (
            f", rounded so that each velocity is within "
            f"{self.velocity_precision:.3g} m/s of the solver's (option "
            "`precision`)"
            if self.quantum
            else ""
        )
        centres = (
            "- Bead centres: every sample's (option `displacement`).\n"
            if self.centres
            else "- Beads are drawn at their sites (t = 0): they move about a thousandth of a "
            "radius, which no view shows; option `displacement` records their centres.\n"
        )
        return (
            "## Scales\n\n"
            f"- Bead colour: |v| on the {COLORMAP} colormap, linear from 0 m/s (dark purple) "
            f"to {self.v_max:.4g} m/s (yellow), {self.v_max_why}; faster beads are yellow "
            "too.\n"
            f"- Velocity arrows: vector = v × {self.arrow_scale:.6g} s, so a bead at "
            f"{self.v_max:.6g} m/s has an arrow {self.opts['arrow']:.6g} radii "
            f"({self.opts['arrow'] * radius:.6g} m) long{rounded}.\n"
            f"{centres}"
            f"- {_radius_text(g)}. Coordinates in m; time `{TIMELINE}` in s.\n"
        )


def _radius_text(g) -> str:
    """The beads' radius, or the range of their own radii about the basin's nominal one."""
    if g.radii is None:
        return f"Bead radius: {g.radius:.6g} m"
    r = g.bead_radii
    return (
        f"Bead radii: {r.min():.6g} to {r.max():.6g} m, each bead drawn at its own (the "
        f"basin's nominal radius, whose lattice rows the front speed counts: {g.radius:.6g} m)"
    )


# Room kept free when the run stops for a full disk: the recording's final status and footer.
_RESERVE = 256 * 1024


def _check_space(path, need: int, flush=None) -> None:
    """Raise ENOSPC when the file system of ``path`` has room for less than ``need`` bytes
    (the next batch) and the recording's final status and footer.

    Rerun's writer thread may not have written all that was sent yet, so the free space seen
    can be more than will be left. On a file system with room for fewer than eight batches,
    ``flush()`` first waits for it at every batch: what is pending is then at most one batch,
    which the previous check made room for. (Rerun's flush never returns once its writer has
    failed on a full disk, so it must not be called with more pending than fits.)"""
    import errno
    import os

    def free_bytes() -> int:
        st = os.statvfs(path.parent)
        return st.f_bavail * st.f_frsize

    free = free_bytes()
    if flush is not None and free < 8 * need:
        flush()
        free = free_bytes()
    if free < need + _RESERVE:
        raise OSError(
            errno.ENOSPC,
            f"No space left on device: {free / 1e6:.2f} MB free, the recording's next batch "
            f"needs about {need / 1e6:.2f} MB and its end keeps {_RESERVE / 1e6:.2f} MB",
            str(path),
        )


@functools.cache
def _components() -> dict[str, tuple[rr.ComponentDescriptor, type, pa.DataType]]:
    """Descriptor, batch class and Arrow type of each component the samples log."""
    import rerun as rr

    c = rr.components
    found = {
        "Points2D:positions": (rr.Points2D.descriptor_positions(), c.Position2DBatch),
        "Points2D:colors": (rr.Points2D.descriptor_colors(), c.ColorBatch),
        "Arrows2D:origins": (rr.Arrows2D.descriptor_origins(), c.Position2DBatch),
        "Arrows2D:vectors": (rr.Arrows2D.descriptor_vectors(), c.Vector2DBatch),
        "LineStrips2D:strips": (rr.LineStrips2D.descriptor_strips(), c.LineStrip2DBatch),
        "Scalars:scalars": (rr.Scalars.descriptor_scalars(), c.ScalarBatch),
    }
    # Each batch class's Arrow type, as its own conversion makes it.
    examples = {
        c.Position2DBatch: [[0.0, 0.0]],
        c.ColorBatch: [0],
        c.Vector2DBatch: [[0.0, 0.0]],
        c.LineStrip2DBatch: [[[0.0, 0.0], [1.0, 1.0]]],
        c.ScalarBatch: [0.0],
    }
    return {
        name: (d, batch, batch(examples[batch]).as_arrow_array().type)
        for name, (d, batch) in found.items()
    }


@nb.njit(cache=True, nogil=True)
def _bead_columns(
    u, nq, n, sites, scale, quantum, per_level, lut, centres, arrows, v2, colors, speeds, step
):
    """Per sample s and bead i of states ``u`` (m, ≥ 2 nq): float32 centre (sites + u; only
    if ``centres`` has columns) and arrow (v × scale, first rounded to the nearest multiple of
    ``quantum`` if that is > 0), float64 v² per component, the colour ``lut[min(|v|
    per_level, len(lut) − 1)]`` and (only if ``speeds`` has columns) the float32 |v| rounded
    to the nearest multiple of ``step``, each rounded as numpy rounds them. Returns how many
    speeds are NaN (those get no colour)."""
    top = float(lut.shape[0] - 1)
    keep = centres.shape[1] > 0
    hover = speeds.shape[1] > 0
    bad = 0
    for s in range(u.shape[0]):
        for i in range(n):
            x, y = 2 * i, 2 * i + 1
            if keep:
                centres[s, x] = np.float32(u[s, x] + sites[x])
                centres[s, y] = np.float32(u[s, y] + sites[y])
            vx, vy = u[s, nq + x], u[s, nq + y]
            if quantum > 0:
                arrows[s, x] = np.float32(np.rint(vx * scale / quantum) * quantum)
                arrows[s, y] = np.float32(np.rint(vy * scale / quantum) * quantum)
            else:
                arrows[s, x] = np.float32(vx * scale)
                arrows[s, y] = np.float32(vy * scale)
            a, b = vx * vx, vy * vy
            v2[s, x], v2[s, y] = a, b
            speed = math.sqrt(a + b)
            if hover:
                speeds[s, i] = np.float32(np.rint(speed / step) * step)
            level = speed * per_level
            if level != level:
                bad += 1
                continue
            colors[s, i] = lut[int(min(level, top))]
    return bad


def _arrow_empty(shape: tuple[int, ...], dtype: type) -> tuple[np.ndarray, pa.Array]:
    """An uninitialised numpy array of ``shape`` to compute into, and the flat Arrow array of
    the same memory, which Arrow allocated.

    Rerun's writer threads free the arrays they are sent once written. Freeing an Arrow array
    that wraps numpy memory (what ``pa.array`` of a numpy array makes) must take the GIL,
    which stalls the writer and interrupts the solver; Arrow's own memory is freed without it.
    """
    import pyarrow as pa

    size = int(np.prod(shape))
    buffer = pa.allocate_buffer(size * np.dtype(dtype).itemsize)
    array = pa.Array.from_buffers(pa.from_numpy_dtype(dtype), size, [None, buffer])
    return np.frombuffer(buffer, dtype=dtype).reshape(shape), array


def _column(component: str, values: pa.Array, offsets: pa.Array) -> rr.ComponentColumn:
    """A ``send_columns`` column of ``component`` (e.g. ``"Points2D:positions"``) whose k-th
    sample holds rows ``offsets[k]`` to ``offsets[k + 1]`` of ``values``, a flat float32
    array of x, y pairs (points, vectors, or two per line segment), or uint32 colours or
    float64 scalars.

    The Arrow array shares ``values``' memory and has the batch class's own type, so Rerun
    takes it as it is (its conversion of numpy input costs ~2 ms per column of 10⁵ points).
    """
    import pyarrow as pa
    import rerun as rr

    descriptor, batch, arrow_type = _components()[component]
    if pa.types.is_fixed_size_list(arrow_type):
        array = pa.FixedSizeListArray.from_arrays(values, type=arrow_type)
    elif pa.types.is_list(arrow_type):
        points = pa.FixedSizeListArray.from_arrays(values, type=arrow_type.value_type)
        array = pa.ListArray.from_arrays(_pairs(len(points) // 2), points, type=arrow_type)
    else:
        array = values
    # Offsets as an Arrow array (not numpy): ComponentColumn hands them to
    # pa.ListArray.from_arrays, which uses them as they are.
    return rr.ComponentColumn(descriptor, batch(array), offsets=offsets)


def _speed_column(values: pa.Array, offsets: pa.Array) -> rr.ComponentColumn:
    """The beads' |v| (float32, m/s) as the per-bead component ``speed_m_s`` of
    ``crystal/beads``."""
    import rerun as rr

    batch = rr.AnyBatchValue(rr.ComponentDescriptor(SPEED_COMPONENT), values)
    return rr.ComponentColumn(batch.component_descriptor(), batch, offsets=offsets)


def _pairs(count: int) -> pa.Array:
    """Offsets 0, 2, 4, ... of ``count`` two-point line strips."""
    values, array = _arrow_empty((count + 1,), np.int32)
    values[:] = np.arange(0, 2 * count + 1, 2, dtype=np.int32)
    return array


def _probe_beads(beads: list[int], n_beads: int) -> list[int]:
    """``beads`` without repeats, in order; a ScenarioError at ``probe_beads`` for an index
    that is not a bead of the built system."""
    bad = [i for i in beads if not 0 <= i < n_beads]
    if bad:
        raise ScenarioError(
            f"rerun: no bead {bad[0]} in this basin: its {n_beads} beads are "
            f"numbered 0 to {n_beads - 1}",
            key="probe_beads",
        )
    return list(dict.fromkeys(int(i) for i in beads))


def wave_speed_scale(system: System) -> tuple[float, str]:
    """The default top of the colour scale (m/s), and a sentence saying how it was chosen.

    With E the kinetic energy the strikers and moving walls start with and M the beads' total
    mass, v_e = √(2E/M) is the speed every bead would have if E were shared equally among
    them as kinetic energy; the scale's top is :data:`WAVE_FACTOR` × v_e. Known before the
    run, so every sample gets its colours as it comes. Measured on six of the paper's
    scenarios (edge, corner, array, interior and two-material strikes; hexagon, circle and
    triangle), the front's amplitude across the crystal's middle rows is 2–4 v_e and half of
    all samples have no bead faster than 1.9–3.1 v_e: the front stays bright from the first
    rows to the far walls, the beads next to the strike are saturated. Velocities scale as
    v0 in the Hertz model, so the scale follows v0 exactly. A crystal without strikers
    (precompression alone) takes its characteristic velocity (``System.scales``)."""
    m = system.masses
    energy = sum(0.5 * m[2 * s.sphere] * s.v0**2 for s in system.strikers)
    energy += sum(0.5 * w.mass * w.v0**2 for w in system.moving_walls)
    beads = float(np.sum(m[: 2 * system.n_beads : 2]))
    if energy > 0 and beads > 0:
        v_e = math.sqrt(2.0 * energy / beads)
        return WAVE_FACTOR * v_e, (
            f"the wave's scale {WAVE_FACTOR:g} v_e, v_e = √(2E/M) = {v_e:.4g} m/s with "
            f"E = {energy:.4g} J the strikers' kinetic energy and M = {beads:.4g} kg the "
            f"beads' mass ({system.n_beads} beads)"
        )
    v = float(system.scales()[1])
    return v, "the crystal's characteristic velocity (no striker energy to scale by)"


def _front_rows(system: System) -> tuple[np.ndarray, np.ndarray] | None:
    """The beads of the front rows 1..10 (fewer if the crystal has fewer) counted along the
    strike direction, for :func:`granplug.physics.measures.batch_row_maxima`; ``None`` unless every
    striker strikes in the same direction (as for the front speed, docs/model.md)."""
    directions = {tuple(np.round(s.direction, 12)) for s in system.strikers}
    if len(directions) != 1:
        return None
    s = system.strikers[0]
    rows = system.rows_from(s.target, s.direction)
    return row_members(rows, min(FRONT_LAST_ROW, int(rows.max())))


def _crystal_rows(system: System) -> int:
    """How many lattice rows the crystal has along the strike direction, counted from the
    struck row (0 without a common strike direction)."""
    directions = {tuple(np.round(s.direction, 12)) for s in system.strikers}
    if len(directions) != 1:
        return 0
    s = system.strikers[0]
    return int(system.rows_from(s.target, s.direction).max())


def front_crossing(arrival: np.ndarray, rows: int) -> tuple[float, float] | None:
    """(crossing, middle) in s: the time the front takes across all ``rows`` of the crystal
    and the time it reaches the middle row, from the arrival times t_k of the front rows
    (``arrival[k - 1]``, NaN where not reached). The crossing is at the pace of the straight
    line through the first and the last reached row (the front speed's line when row 10 is
    reached); the middle row's time is its own arrival when it is a front row, else the last
    reached row's arrival plus that pace per row beyond it. ``None`` with fewer than two rows
    reached or a crystal of fewer than two rows."""
    arrival = np.asarray(arrival, dtype=float)
    (reached,) = np.nonzero(np.isfinite(arrival))
    if rows < 2 or len(reached) < 2:
        return None
    first, last = reached[0], reached[-1]
    per_row = (arrival[last] - arrival[first]) / (last - first)
    if not per_row > 0:
        return None
    mid = (rows + 1) // 2  # the middle row, counted from the struck row (1)
    if mid <= len(arrival) and np.isfinite(arrival[mid - 1]):
        middle = arrival[mid - 1]
    else:
        middle = arrival[last] + (mid - (last + 1)) * per_row
    return float((rows - 1) * per_row), float(middle)


def time_field(t: float) -> str:
    """Time ``t`` (s) as Rerun's time field takes it: a number with its unit, in ms (the
    field refuses a bare number of seconds such as ``0.0003``), e.g. ``0.31ms``."""
    return f"{t * 1e3:.4g}ms"


def bead_labels(sites: np.ndarray) -> list[str]:
    """Each bead's hover label: its index and its site (x, y) in mm."""
    return [f"bead {i} at ({x * 1e3:.2f}, {y * 1e3:.2f}) mm" for i, (x, y) in enumerate(sites)]


def colorbar_geometry(sites: np.ndarray, radius: float, v_max: float) -> dict:
    """Where the colour bar goes (m, the basin's coordinates): :data:`COLORBAR_STEPS`
    vertical segments (``segments``, (steps, 2, 2), each drawn ``half_width`` thick on
    either side) stacked from the lowest bead's height (0 m/s) to the highest's (``v_max``),
    :data:`LABEL_OFFSET` + 4 radii right of the rightmost bead (clear of the wall labels);
    five tick labels in m/s beside them (the top one "≥": faster beads have the top colour)
    and the bar's title above it."""
    lo, hi = float(sites[:, 1].min()), float(sites[:, 1].max())
    x = float(sites[:, 0].max()) + (LABEL_OFFSET + 4.0) * radius
    edges = np.linspace(lo, hi, COLORBAR_STEPS + 1)
    segments = np.stack(
        [
            np.column_stack([np.full(COLORBAR_STEPS, x), edges[:-1]]),
            np.column_stack([np.full(COLORBAR_STEPS, x), edges[1:]]),
        ],
        axis=1,
    )
    ticks = np.linspace(0.0, 1.0, 5)
    tick_sites = np.column_stack([np.full(5, x + 4.0 * radius), lo + ticks * (hi - lo)])
    labels = [f"{f * v_max:.3g} m/s" for f in ticks]
    labels[0] = "0 m/s"
    labels[-1] = f"≥ {v_max:.3g} m/s"
    tick_sites = np.vstack([tick_sites, [x, hi + 3.0 * radius]])
    labels.append("bead colour: |v|")
    return {
        "segments": segments,
        "half_width": radius,
        "tick_speeds": ticks * v_max,
        "tick_sites": tick_sites,
        "tick_labels": labels,
    }


def _label_sites(g, avoid: np.ndarray) -> np.ndarray:
    """(W, 2) positions (m) of the walls' labels: :data:`LABEL_OFFSET` radii outside the
    middle of each wall (against its inward normal); a label that would come within that
    distance of a point of ``avoid`` (the strikers' starting centres, m) moves along its
    wall, towards the wall's start, until it is clear."""
    r = g.radius
    avoid = np.asarray(avoid, dtype=float).reshape(-1, 2)
    sites = []
    for w in g.walls:
        start, end = np.asarray(w.start, dtype=float), np.asarray(w.end, dtype=float)
        along = (end - start) / max(float(np.hypot(*(end - start))), 1e-300)
        site = 0.5 * (start + end) - LABEL_OFFSET * r * np.asarray(w.normal)
        for _ in range(8):
            if not len(avoid) or np.hypot(*(avoid - site).T).min() >= LABEL_OFFSET * r:
                break
            site = site - 2.0 * r * along
        sites.append(site)
    return np.array(sites, dtype=float).reshape(-1, 2)


def _front_text(arrival: np.ndarray, speed: float) -> str:
    lines = ["## Front\n"]
    if np.isfinite(speed):
        lines.append(
            f"Front speed **{speed:.4g} m/s** = 9h / (t_10 − t_1), h = √3R (docs/model.md).\n"
        )
    else:
        lines.append("No front speed: the front did not reach row 10 in this run.\n")
    lines += ["| row | arrival t_k (ms) |", "|---|---|"]
    lines += [
        f"| {k} | {t * 1e3:.5g} |" if np.isfinite(t) else f"| {k} | not reached |"
        for k, t in enumerate(arrival, start=1)
    ]
    return "\n".join(lines) + "\n"


def _scenario_text(scenario: dict | None, system: System) -> str:
    """The ``info/scenario`` panel: the built crystal in one line, then the resolved
    scenario (every key, defaults filled in) as TOML."""
    parts = [
        f"{system.n_beads} beads",
        f"{system.n_contacts} contacts",
        f"{system.n_wall_contacts} wall contacts",
        f"{len(system.strikers)} striker{'' if len(system.strikers) == 1 else 's'}",
    ]
    if system.moving_walls:
        parts.append(f"{len(system.moving_walls)} moving walls")
    title = (scenario or {}).get("title") or "Scenario"
    text = f"## {title}\n\n{system.geometry.basin} basin: {', '.join(parts)}.\n"
    if scenario is None:
        return text + "\n(run outside a scenario: no scenario to show)\n"
    return (
        text
        + "\nThe resolved scenario (defaults filled in):\n\n```toml\n"
        + _toml(scenario)
        + "```\n"
    )


def _toml_value(v) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, dict):
        return (
            "{ "
            + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items() if x is not None)
            + " }"
        )
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(str(v), ensure_ascii=False)


def _toml(data: dict) -> str:
    """``data`` (a resolved scenario) as TOML text; keys set to None become comments."""
    out, later = [], []
    for key, value in data.items():
        if isinstance(value, dict):
            later.append(([f"[{key}]"], value))
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            later.extend(([f"[[{key}]]"], item) for item in value)
        elif value is None:
            out.append(f"# {key}: not set")
        else:
            out.append(f"{key} = {_toml_value(value)}")
    for (header,), table in later:
        out += ["", header]
        for key, value in table.items():
            out.append(f"# {key}: not set" if value is None else f"{key} = {_toml_value(value)}")
    return "\n".join(out) + "\n"


def _strikers_text(system: System) -> str:
    if not system.strikers:
        return "## Strikers\n\nnone\n"
    rows = [
        f"| {s.kind} | {s.target} | ({s.direction[0]:.4g}, {s.direction[1]:.4g}) | {s.v0:.6g} "
        f"| {s.at:.6g} | {s.radius:.6g} | {s.material.name} |"
        for s in system.strikers
    ]
    return (
        "\n".join(
            [
                "## Strikers at t = 0\n",
                "| kind | target bead | direction | v0 (m/s) | starts at (s) | radius (m) "
                "| material |",
                "|---|---|---|---|---|---|---|",
                *rows,
            ]
        )
        + "\n"
    )


def _time_range(until: float | None):
    import rerun.blueprint as rrb

    if until is None:
        return None
    return rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
        end=rrb.TimeRangeBoundary.absolute(seconds=float(until)),
    )


def _time_panel(playback_speed: float) -> rrb.TimePanel:
    """The time panel: on ``sim_time`` from the start (before any sample arrives the viewer
    would otherwise show its ``log_time``, an empty timeline spanning ±292 years), at
    ``playback_speed``, looping over the whole run, and playing where the Rerun API still
    takes a play state (0.38 does; 0.46's blueprint has none, and a recording that logs one
    anyway fails ``rerun rrd verify``)."""
    import inspect

    import rerun.blueprint as rrb

    settings = dict(
        state="collapsed",
        timeline=TIMELINE,
        playback_speed=float(playback_speed),
        loop_mode="all",  # from the end back to the start: a late look still sees the front
    )
    if "play_state" in inspect.signature(rrb.TimePanel.__init__).parameters:
        settings["play_state"] = "playing"
    return rrb.TimePanel(**settings)


def _blueprint(
    *,
    probes: bool = False,
    front: bool = False,
    front_until: float | None = None,
    playback_speed: float = 1.0,
) -> rrb.Blueprint:
    """The layout: the crystal on the left; on the right the energies (and probes, and the
    front rows' maxima, as tabs), the arrival row against time, the events and the text
    panels; the time panel on ``sim_time``, playing at ``playback_speed``. ``front_until``
    (s) narrows the arrival plot's time axis to [0, front_until], and the rows' maxima's to
    1.6 times that, so that their legend, top right, sits beyond the first peaks."""
    import rerun.blueprint as rrb

    ranges = _time_range(front_until)
    series = [rrb.TimeSeriesView(origin="energy", name="energy (J)")]
    if front:
        series.append(
            rrb.TimeSeriesView(
                origin="front/row_max",
                name="front rows: max |v| (m/s)",
                time_ranges=_time_range(None if front_until is None else 1.6 * front_until),
                # the first peaks are high and early (top left): the legend goes top right
                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop),
            )
        )
    if probes:
        series.append(rrb.TimeSeriesView(origin="probes", name="probed beads |v| (m/s)"))
    right = [rrb.Tabs(*series, active_tab=0) if len(series) > 1 else series[0]]
    if front:
        right.append(
            rrb.TimeSeriesView(
                origin="front/arrival",
                name="front: row reached against time",
                time_ranges=ranges,
                # the rows rise from bottom left to top right: the legend goes above row 1
                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.LeftTop),
            )
        )
    texts = [
        rrb.TextDocumentView(origin="info/scenario", name="scenario"),
        rrb.TextDocumentView(origin="info/scales", name="scales"),
        rrb.TextDocumentView(origin="info/strikers", name="strikers"),
    ]
    if front:
        texts.append(rrb.TextDocumentView(origin="info/front", name="front"))
    right += [rrb.TextLogView(origin="events", name="events"), rrb.Tabs(*texts, active_tab=0)]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="crystal", name="crystal"),
            rrb.Vertical(*right, row_shares=[3, 3, 1.5, 3] if front else [3, 1.5, 3]),
            column_shares=[3, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        _time_panel(playback_speed),
    )


@hookimpl
def register_observers(register: Callable[[type[Observer]], None]) -> None:
    register(Rerun)
