"""A recording of the run for the Rerun viewer: bead positions, velocities, energies and
events on a ``sim_time`` timeline (s), saved to an ``.rrd`` file or streamed to a viewer.

Entities (coordinates in m, as in the basin's geometry):

- ``crystal/walls``: the walls, static line segments;
- ``crystal/beads``: bead centres, radius and a colour for |v| on a fixed viridis scale (its
  static ``AnyValues`` also hold the bead sites at t = 0, ``site_x_m`` and ``site_y_m``, so
  :func:`granplug.app.recording.load_recording` gives exact displacements' reference);
- ``crystal/strikers``: the exterior strikers' centres (their own radii, orange), logged only
  if the system has strikers; a striker that starts later waits parked behind its target;
- ``crystal/moving_walls``: one segment per moving wall (interior striker), two bead radii
  long through the point of the wall's line nearest the bead it pushes, logged only if the
  system has moving walls; a frozen wall stays put;
- ``crystal/velocity``: one arrow per bead from its centre, its velocity times
  ``arrow_scale_s`` (s);
- ``energy/kinetic`` and ``energy/total``: the energies, J;
- ``probes/bead_<i>/speed``: |v| of each bead ``i`` of option ``probe_beads``, m/s, so one
  bead can be plotted over time;
- ``events``: the callbacks that fired;
- ``info/strikers`` and ``info/scales``: the strikers' initial state and what the colours and
  arrow lengths mean (also static ``AnyValues`` on ``crystal/beads`` and ``crystal/velocity``);
- ``info/run``: static ``AnyValues`` ``status`` (``running`` while the run goes on, then
  ``complete``, ``failed`` or ``interrupted``), ``t_reached_s``, ``samples`` and the
  solver's ``message``.

Every static a reader needs is written (and, for a saved file, flushed) before the first
sample, so a file cut short anywhere after that point still loads up to its last whole sample.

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
from granplug.options import positive

if TYPE_CHECKING:
    import pyarrow as pa
    import rerun as rr
    import rerun.blueprint as rrb

    from granplug import Event, ODEProblem, Solution, State
    from granplug.physics.system import System

MODES = ("save", "spawn", "connect")
TIMELINE = "sim_time"
RUN_ENTITY = "info/run"
COLORMAP = "viridis"
_LUT_SIZE = 256
_SCALARS = "Scalars:scalars"
_WALL_COLOR = 0x808080FF  # packed 0xRRGGBBAA
_ARROW_COLOR = 0xFFFFFFFF
_KINETIC_COLOR = 0x1F77B4FF
_TOTAL_COLOR = 0xD62728FF
_STRIKER_COLOR = 0xFF7F0EFF
_MOVING_WALL_COLOR = 0xE377C2FF
_CRYSTAL = (
    "crystal/walls",
    "crystal/beads",
    "crystal/velocity",
    "crystal/strikers",
    "crystal/moving_walls",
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
    """(n,) uint32 packed 0xRRGGBBAA colours of matplotlib colormap ``name``, low to high."""
    import matplotlib

    rgba = np.rint(matplotlib.colormaps[name](np.linspace(0.0, 1.0, n)) * 255).astype(np.uint32)
    return (rgba[:, 0] << 24) | (rgba[:, 1] << 16) | (rgba[:, 2] << 8) | rgba[:, 3]


class Rerun(Observer):
    """Records the run for the Rerun viewer (see the module doc for what goes where).

    Bead colours map |v| linearly from 0 to ``v_max`` (m/s; faster beads get the top colour);
    a bead moving at ``v_max`` gets an arrow ``arrow`` bead radii long.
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
            "speed at the top of the colour scale, m/s (0 for the fastest striker's v0)",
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
        self.bead_masses = system.masses[: 2 * g.n_beads]
        self._strikers_and_walls(system)
        self.probes = _probe_beads(self.opts["probe_beads"], g.n_beads)
        self.v_max = self.opts["v_max"] or _fastest_striker(system)
        self.arrow_scale = self.opts["arrow"] * g.radius / self.v_max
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
                    labels=[f"{s.kind} striker → bead {s.target}" for s in system.strikers],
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
                [[w.start, w.end] for w in g.walls],
                radii=0.05 * g.radius,
                colors=_WALL_COLOR,
                labels=[w.name for w in g.walls],
            ),
            static=True,
        )
        # Static radii hold for every time; positions and colours are per sample.
        log("crystal/beads", rr.Points2D.from_fields(radii=g.radius), static=True)
        log(
            "crystal/beads",
            rr.AnyValues(
                bead_radius_m=g.radius,
                colormap=COLORMAP,
                color_speed_min_m_s=0.0,
                color_speed_max_m_s=self.v_max,
                site_x_m=np.ascontiguousarray(g.sites[:, 0]),
                site_y_m=np.ascontiguousarray(g.sites[:, 1]),
            ),
            static=True,
        )
        log("crystal/velocity", rr.AnyValues(arrow_scale_s=self.arrow_scale), static=True)
        # Arrows are drawn below points by default, hidden under the beads.
        log(
            "crystal/velocity",
            rr.Arrows2D.from_fields(draw_order=40.0, colors=_ARROW_COLOR),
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
        for i in self.probes:
            log(f"probes/bead_{i}/speed", rr.SeriesLines(names=f"bead {i} |v| (m/s)"), static=True)
        log(
            "info/scales",
            rr.TextDocument(self._scales_text(g.radius), media_type=rr.MediaType.MARKDOWN),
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
        self.rec.send_blueprint(
            _blueprint(probes=bool(self.probes)), make_active=False, make_default=True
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
            self._log_status(status, solution.t_reached, solution.message)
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
            for each in {self.n_beads, len(self.striker_sphere), len(self.mwall_dof), 1}
        }
        # values per sample of each column
        self.per_sample = {
            "centres": 2 * self.n_beads,
            "arrows": 2 * self.n_beads,
            "colors": self.n_beads,
            "strikers": 2 * len(self.striker_sphere),
            "segments": 4 * len(self.mwall_dof),
        }

    def _new_block(self) -> None:
        """Fresh Arrow memory for the next ``batch`` samples' columns (Rerun's writer frees
        each block once written, see _arrow_empty), as numpy arrays to compute into."""
        b, n = self.opts["batch"], self.n_beads
        shapes = {
            "centres": ((b, 2 * n), np.float32),
            "arrows": ((b, 2 * n), np.float32),
            "colors": ((b, n), np.uint32),
            "kinetic": ((b,), np.float64),
            "total": ((b,), np.float64),
        }
        if s := len(self.striker_sphere):
            shapes["strikers"] = ((b, s, 2), np.float32)
        if w := len(self.mwall_dof):
            shapes["segments"] = ((b * w, 2, 2), np.float32)
        for bead in self.probes:
            shapes[f"probe {bead}"] = ((b,), np.float64)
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
        # centres, arrows, |v|² (kept: the kinetic energy is the block's) and colours in
        # one compiled pass over the m samples, the same arithmetic as numpy's
        v2 = self.v2[rows]
        bad = _bead_columns(
            u,
            nq,
            n,
            self.site_flat,
            self.arrow_scale,
            (_LUT_SIZE - 1) / self.v_max,
            self.lut,
            blk["centres"][rows],
            blk["arrows"][rows],
            v2,
            blk["colors"][rows],
        )
        if bad:
            raise ValueError(f"{bad} bead speeds are not a number: no colour for them")
        blk["total"][rows] = self.system.total_energy(u) if total is None else total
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

    def _flush(self) -> None:
        """Send the block's samples: one send_columns call per entity."""
        if self.fill:
            m, self.fill = self.fill, 0
            # ½ Σ M v² of the block's samples in one product over their v² (J)
            kinetic = self.block["kinetic"][:m]
            np.matmul(self.v2[:m], self.bead_masses, out=kinetic)
            kinetic *= 0.5
            self._send(m)
            self.block = None
            if self.opts["mode"] == "save":
                # Rerun's writer thread only logs a full disk and drops the rest: stop the
                # run instead, with the recording whole up to its last written batch.
                _check_space(self.path("path"), m * (32 * self.n_beads + 64), self.rec.flush)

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

        centres = values("centres")
        send(
            "crystal/beads",
            indexes=times,
            columns=[
                _column("Points2D:positions", centres, offsets(n)),
                _column("Points2D:colors", values("colors"), offsets(n)),
            ],
        )
        send(
            "crystal/velocity",
            indexes=times,
            columns=[
                _column("Arrows2D:origins", centres, offsets(n)),
                _column("Arrows2D:vectors", values("arrows"), offsets(n)),
            ],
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
        for entity, name in (("energy/kinetic", "kinetic"), ("energy/total", "total")):
            send(entity, indexes=times, columns=[_column(_SCALARS, values(name), offsets(1))])
        for bead in self.probes:
            send(
                f"probes/bead_{bead}/speed",
                indexes=times,
                columns=[_column(_SCALARS, values(f"probe {bead}"), offsets(1))],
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

    def _scales_text(self, radius: float) -> str:
        return (
            "## Scales\n\n"
            f"- Bead colour: |v| on the {COLORMAP} colormap, linear from 0 m/s (dark purple) "
            f"to {self.v_max:.6g} m/s (yellow); faster beads are yellow too.\n"
            f"- Velocity arrows: vector = v × {self.arrow_scale:.6g} s, so a bead at "
            f"{self.v_max:.6g} m/s has an arrow {self.opts['arrow']:.6g} radii "
            f"({self.opts['arrow'] * radius:.6g} m) long.\n"
            f"- Bead radius: {radius:.6g} m. Coordinates in m; time `{TIMELINE}` in s.\n"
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
            f"needs about {need / 1e6:.2f} MB",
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
def _bead_columns(u, nq, n, sites, scale, per_level, lut, centres, arrows, v2, colors):
    """Per sample s and bead i of states ``u`` (m, ≥ 2 nq): float32 centre (sites + u) and
    arrow (v × scale), float64 v² per component, and the colour ``lut[min(|v| per_level,
    len(lut) − 1)]``, each rounded as numpy rounds them. Returns how many speeds are NaN
    (those get no colour)."""
    top = float(lut.shape[0] - 1)
    bad = 0
    for s in range(u.shape[0]):
        for i in range(n):
            x, y = 2 * i, 2 * i + 1
            centres[s, x] = np.float32(u[s, x] + sites[x])
            centres[s, y] = np.float32(u[s, y] + sites[y])
            vx, vy = u[s, nq + x], u[s, nq + y]
            arrows[s, x] = np.float32(vx * scale)
            arrows[s, y] = np.float32(vy * scale)
            a, b = vx * vx, vy * vy
            v2[s, x], v2[s, y] = a, b
            level = math.sqrt(a + b) * per_level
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


def _fastest_striker(system: System) -> float:
    """The fastest striker's v0 (m/s), else the crystal's characteristic velocity."""
    v = max((s.v0 for s in system.strikers), default=0.0)
    return v if v > 0 else system.scales()[1]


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


def _blueprint(*, probes: bool = False) -> rrb.Blueprint:
    import rerun.blueprint as rrb

    series = [rrb.TimeSeriesView(origin="energy", name="energy (J)")]
    if probes:
        series.append(rrb.TimeSeriesView(origin="probes", name="probed beads |v| (m/s)"))
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(origin="crystal", name="crystal"),
            rrb.Vertical(
                *series,
                rrb.TextLogView(origin="events", name="events"),
                rrb.Tabs(
                    rrb.TextDocumentView(origin="info/scales", name="scales"),
                    rrb.TextDocumentView(origin="info/strikers", name="strikers"),
                ),
            ),
            column_shares=[3, 2],
        ),
    )


@hookimpl
def register_observers(register: Callable[[type[Observer]], None]) -> None:
    register(Rerun)
