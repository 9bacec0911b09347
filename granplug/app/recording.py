"""Reading a granplug recording (a ``.rrd`` file of the ``rerun`` observer) back into arrays.

:func:`load_recording` uses Rerun's own reader (``rerun.chunk.RrdReader``), so a recording can
be analysed without re-running the simulation and without the viewer. The arrays are those of
``solution.npz`` (see ``docs/scenarios.md``), in SI units:

- ``t`` (T,): sample times, s (from the ``sim_time`` timeline, stored in whole ns);
- ``position`` (N, 2): bead centres at t = 0, m;
- ``radius`` (N,): each bead's radius, m (the basin's one radius for every bead, unless its
  beads have their own sizes);
- ``displacement`` (T, N, 2): bead centres at each time minus ``position``, m, only for a
  recording made with the ``rerun`` observer's option ``displacement = true`` (by default it
  logs no centres: the beads are drawn at their sites);
- ``velocity`` (T, N, 2): bead velocities, m/s;
- ``kinetic_energy`` (T,), ``total_energy`` (T,) and ``dissipated_energy`` (T,): J (the last
  zero for a crystal of conservative laws, whose recording logs none).

Precision: velocities are the arrows the recording stores, float32 numbers first rounded as
the observer's option ``precision`` says: each is within the recording's
``velocity_precision`` (m/s, returned; by default 1e-3 of the colour scale's top, 6.6e-5 m/s
in the demo) of the solver's. With ``precision = 0`` only float32's own rounding remains
(relative error ≤ 6e-8; the exponentially small velocities ahead of a wave, below ~1e-37 m/s,
only to ~1e-45 m/s absolutely, as float32 subnormals). The energies are float64 (exact).
Because the centres are float32 numbers of about the basin's size, a displacement carries an
absolute error of about 1e-8 m for the paper's 0.2 m wide hexagon (displacements themselves
are ~1e-5 m). ``solution.npz`` holds both to 1e-5 of their largest values, or exactly.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from ..errors import GranplugError

APPLICATION_ID = "granplug"
"""The application id the ``rerun`` observer gives its recordings."""

BEADS = "/crystal/beads"
VELOCITY = "/crystal/velocity"
KINETIC = "/energy/kinetic"
TOTAL = "/energy/total"
DISSIPATED = "/energy/dissipated"
RUN = "/info/run"
TIMELINE = "sim_time"


class RecordingError(GranplugError, ValueError):
    """A file is not a readable granplug recording; the message says what is wrong with it."""


class RecordingArrays(dict):
    """What :func:`load_recording` returns: a dict of arrays whose missing ``displacement``
    (a recording that logged no bead centres) raises a ``KeyError`` that says so."""

    def __missing__(self, key):
        if key == "displacement":
            raise KeyError(
                "displacement: this recording holds no bead centres (the rerun observer logs "
                "them only with option displacement = true); solution.npz has the "
                "displacements"
            )
        raise KeyError(key)


class IncompleteRecordingWarning(UserWarning):
    """A recording holds fewer samples than its run: the file was cut short (a copy stopped
    early, a run killed while recording) or the run itself failed. The samples it does hold
    are returned."""


def load_recording(path: str | os.PathLike) -> RecordingArrays:
    """The samples of the granplug recording at ``path`` as ``solution.npz``'s arrays.

    Returns a dict (:class:`RecordingArrays`) with ``t`` (T,) in s, ``position`` (N, 2) bead
    centres at t = 0 in m, ``radius`` (N,) each bead's radius in m (absent from a recording
    of an older granplug), ``velocity`` (T, N, 2) in m/s, ``kinetic_energy`` (T,),
    ``total_energy`` (T,) and ``dissipated_energy`` (T,) in J, ``velocity_precision`` (0-d,
    m/s: how far a velocity may be from the solver's; 0 for float32's rounding only),
    ``displacement`` (T, N, 2) in m only if the recording holds every sample's bead centres
    (the ``rerun`` observer's option ``displacement = true``: asking for it otherwise raises a
    ``KeyError`` saying so), plus ``t_position`` (a 0-d array, s): the time at which
    ``position`` holds. That is 0 for every recording granplug writes (the bead sites at t = 0
    are stored in it as static values); a recording made without them (an older granplug)
    falls back to its first sample's centres, which are the t = 0 sites when that sample is
    at t = 0, and otherwise displacements are relative to that first sample's time.

    Only the times present for every entity are returned (a run cut short mid-batch may have
    logged one entity's batch and not the next's). Velocities are the recorded arrows divided
    by their static ``arrow_scale_s``.

    Also returned, as 0-d arrays: ``status``, the run's state as its recording last stated it
    (``"complete"``, ``"failed"``, ``"interrupted"`` by SIGINT or SIGTERM, ``"running"`` for a
    file that ends before its run did, or ``"unknown"`` for a recording of an older granplug,
    which stated none) and ``t_reached`` (s, the time the run reached; NaN for running and
    unknown), and
    ``truncated``, true for a file without the footer Rerun writes when a recording is closed
    (cut short, or its run killed). A recording that is not complete, or is truncated, also
    gives an :class:`IncompleteRecordingWarning` saying how many samples were recovered and
    up to which time: a file cut at any byte after its first sample still loads up to its
    last whole sample.

    Raises :class:`FileNotFoundError` for a missing file and :class:`RecordingError` for a file
    that is not an ``.rrd`` file, is one but not a granplug recording, or ends before its
    first whole sample.
    """
    import pyarrow as pa
    from rerun.chunk import RrdReader

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no recording at {p}")
    if not p.is_file():
        raise RecordingError(f"{p} is not a file")
    try:
        with warnings.catch_warnings(record=True) as caught:
            # An .rrd without its footer (cut short, or its run killed) is still readable:
            # every Rerun version from the lowest granplug supports says so in this warning
            # and reads the whole messages it holds.
            warnings.simplefilter("always")
            reader = RrdReader(p)
            recordings = reader.recordings()
        truncated = any("no footer" in str(w.message) for w in caught)
    except (RuntimeError, ValueError) as err:
        hint = (
            " (the file ends inside a frame: was the run killed while it was recording?)"
            if "exceeds file size" in str(err)
            else ""
        )
        raise RecordingError(f"{p} is not a readable Rerun recording (.rrd): {err}{hint}") from None
    ours = [r for r in recordings if r.application_id == APPLICATION_ID]
    if not ours:
        found = ", ".join(repr(r.application_id) for r in recordings) or "none"
        raise RecordingError(
            f"{p} is not a granplug recording: its recordings' application "
            f"ids are {found}, not {APPLICATION_ID!r}"
        )
    store = ours[0]

    def chunks(entity: str, static: bool) -> list:
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="RRD file has no footer")
                return (
                    reader.stream(store=store).filter(content=entity, is_static=static).to_chunks()
                )
        except (RuntimeError, ValueError) as err:
            raise RecordingError(f"{p}: cannot read {entity}: {err}") from None

    def statics(entity: str) -> dict:
        out: dict = {}
        for c in chunks(entity, True):
            for name, rows in c.to_record_batch().to_pydict().items():
                if name != "rerun.controls.RowId" and rows:
                    out[name] = rows[-1]
        return out

    run = statics(RUN)
    status = run.get("status", ["unknown"])[0]

    def temporal(entity: str, optional: bool = False) -> pa.Table | None:
        batches = [c.to_record_batch() for c in chunks(entity, False)]
        batches = [b for b in batches if TIMELINE in b.schema.names]
        if not batches and optional:
            return None
        if not batches:
            if status == "running" or truncated:
                raise _no_whole_sample(p)
            if status in ("failed", "interrupted"):
                why = run.get("message", [""])[0]
                raise RecordingError(
                    f"{p}: its run {status} before its first sample" + (f": {why}" if why else "")
                )
            raise RecordingError(
                f"{p} is not a granplug recording of a run: it has no samples "
                f"of {entity} on the {TIMELINE!r} timeline"
            )
        # one schema for all batches: a batch may lack a component another has
        return pa.concat_tables(
            [pa.Table.from_batches([b]) for b in batches], promote_options="permissive"
        ).combine_chunks()

    beads = temporal(BEADS)
    arrows = temporal(VELOCITY)
    kinetic = temporal(KINETIC)
    total = temporal(TOTAL)
    tables = {BEADS: beads, VELOCITY: arrows, KINETIC: kinetic, TOTAL: total}
    dissipated = temporal(DISSIPATED, optional=True)  # logged only by dissipative crystals
    if dissipated is not None:
        tables[DISSIPATED] = dissipated
    times = {name: _ns(table) for name, table in tables.items()}
    common = times[BEADS]
    for ns in times.values():
        common = np.intersect1d(common, ns)
    if not len(common):
        raise _no_whole_sample(p)

    def rows(name: str) -> np.ndarray:
        """Row of each common time in ``name``'s table (the last one logged for that time)."""
        ns = times[name]
        order = np.argsort(ns, kind="stable")
        last = order[np.searchsorted(ns[order], common, side="right") - 1]
        return last

    vectors = _points(arrows, "Arrows2D:vectors", rows(VELOCITY), VELOCITY, p)
    n = vectors.shape[1]
    positions = None
    if "Points2D:positions" in beads.column_names:
        positions = _points(beads, "Points2D:positions", rows(BEADS), BEADS, p)
        if positions.shape[1] != n:
            raise RecordingError(
                f"{p}: {VELOCITY} has {n} arrows per sample for {positions.shape[1]} beads"
            )
    arrow_statics = statics(VELOCITY)
    scale = arrow_statics.get("arrow_scale_s")
    if not scale:
        raise RecordingError(
            f"{p}: {VELOCITY} has no static arrow_scale_s, so the arrows "
            "cannot be turned back into velocities"
        )
    velocity = vectors.astype(np.float64) / float(scale[0])

    info = statics(BEADS)
    if info.get("site_x_m") and info.get("site_y_m"):
        position = np.column_stack([info["site_x_m"], info["site_y_m"]]).astype(np.float64)
        if position.shape[0] != n:
            raise RecordingError(f"{p}: {len(position)} bead sites for {n} beads per sample")
        t_position = 0.0
    elif positions is not None:
        position = positions[0].astype(np.float64)
        t_position = float(common[0]) * 1e-9
    else:
        raise RecordingError(f"{p}: {BEADS} has neither bead sites nor bead centres")
    t = common.astype(np.float64) * 1e-9
    ended = ("complete", "failed", "interrupted")
    t_reached = float(run["t_reached_s"][0]) if status in ended else np.nan
    why = {
        "failed": f"its run failed at t = {t_reached:.6g} s: {run.get('message', [''])[0]}",
        "interrupted": f"its run was {run.get('message', ['interrupted'])[0]} at "
        f"t = {t_reached:.6g} s",
        "running": "the file ends before its run did (cut short, or the run was killed)",
        "unknown": "it does not say whether its run finished (an older granplug wrote it)",
    }.get(status)
    if why is None and truncated:
        why = "the file is cut short after its last sample (its footer is missing)"
    if why is not None:
        warnings.warn(
            f"{p}: {why}; recovered {len(t)} samples, t = {t[0]:.6g} … {t[-1]:.6g} s",
            IncompleteRecordingWarning,
            stacklevel=2,
        )
    out = RecordingArrays(
        t=t,
        position=position,
        velocity=velocity,
        velocity_precision=np.asarray(float(arrow_statics.get("velocity_precision_m_s", [0.0])[0])),
        kinetic_energy=_scalars(kinetic, rows(KINETIC)),
        total_energy=_scalars(total, rows(TOTAL)),
        dissipated_energy=(
            _scalars(dissipated, rows(DISSIPATED)) if dissipated is not None else np.zeros(len(t))
        ),
        t_position=np.asarray(t_position),
        status=np.asarray(status),
        t_reached=np.asarray(t_reached),
        truncated=np.asarray(truncated),
    )
    if positions is not None:
        out["displacement"] = positions.astype(np.float64) - position
    if info.get("bead_radii_m"):
        out["radius"] = np.asarray(info["bead_radii_m"], dtype=np.float64)
    elif info.get("bead_radius_m"):
        out["radius"] = np.full(n, float(info["bead_radius_m"][0]))
    return out


def _no_whole_sample(path: Path) -> RecordingError:
    return RecordingError(
        f"{path} ends before its first whole sample: the file was cut short, or its run "
        "was stopped before the first batch of samples was written"
    )


def _ns(table) -> np.ndarray:
    import pyarrow as pa

    return table.column(TIMELINE).cast(pa.int64()).to_numpy()


def _points(table, column: str, rows: np.ndarray, entity: str, path: Path) -> np.ndarray:
    """(len(rows), N, 2) float32 array of the list-of-[x, y] column at ``rows``."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if column not in table.column_names:
        raise RecordingError(f"{path}: {entity} has no {column} component")
    col = table.column(column).take(pa.array(rows, type=pa.int64())).combine_chunks()
    lengths = pc.list_value_length(col).to_numpy(zero_copy_only=False)
    if len(lengths) and (np.any(lengths != lengths[0])):
        raise RecordingError(f"{path}: the number of beads changes between samples of {entity}")
    n = int(lengths[0]) if len(lengths) else 0
    flat = col.flatten().flatten().to_numpy(zero_copy_only=False)
    return np.asarray(flat, dtype=np.float32).reshape(len(rows), n, 2)


def _scalars(table, rows: np.ndarray) -> np.ndarray:
    import pyarrow as pa

    col = table.column("Scalars:scalars").take(pa.array(rows, type=pa.int64())).combine_chunks()
    return np.asarray(col.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
