"""Running a scenario: build, integrate with the observers attached, measure, write outputs.

Everything that can fail on bad input (plugin names, options, edges, the system itself) fails
before the output folder is touched; a solver or observer failure mid-run, and a first signal
at any time from the integration to the end of the writing, still writes every sample saved
so far. The folder itself (its lock, the record of what granplug wrote there, the names a run
may write) is :mod:`granplug.app.output_folder`'s.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import logging
import math
import os
import signal
import sys
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path, write_text
from ..errors import Interrupted, OutputError, PhysicsWarning, ScenarioError, SolverError
from ..ode import ODEProblem, Solution, solve
from ..ode.interrupt import StopRequest
from ..ode.progress import phase
from ..physics import measures
from ..physics.overlaps import largest_overlap
from .observers import Observer, State, is_picture
from .output_folder import FolderLock, OutputRecord, claim, output_folder, planned_outputs
from .painter import Painter
from .store import round_samples, save_npz

log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """What a run produced: the system, problem, solution, metrics and output folder."""

    system: Any
    problem: ODEProblem
    solution: Solution
    metrics: dict
    out: Path | None

    def __repr__(self) -> str:
        """One line: the system, the solution, the front speed and where the outputs are."""
        fs = self.metrics.get("front_speed")
        front = f"front_speed={fs:.6g} m/s" if isinstance(fs, int | float) else "no front speed"
        out = f"out={str(self.out)!r}" if self.out is not None else "no outputs"
        return f"RunResult({self.system!r}, {self.solution!r}, {front}, {out})"


class _Adapter:
    """Feeds a system-level observer from the ODE layer's ``on_sample(t, u)``."""

    def __init__(self, system, observer: Observer):
        self.system, self.observer, self.name = system, observer, observer.name

    def on_start(self, problem) -> None:
        self.observer.on_start(self.system, problem)

    def on_sample(self, t, u) -> None:
        self.observer.on_sample(t, State(self.system, t, u))

    def on_event(self, event) -> None:
        self.observer.on_event(event)

    def on_finish(self, solution) -> None:
        self.observer.on_finish(solution)


class _BatchAdapter(_Adapter):
    """An :class:`_Adapter` for an observer with ``on_samples(ts, us)``: batches go to it."""

    def on_samples(self, ts, us) -> None:
        self.observer.on_samples(ts, us)


def observe(system, observers: list[Observer]) -> list[_Adapter]:
    """Wrap system-level observers for :func:`granplug.ode.solve`'s ``observers=``."""
    return [
        (_BatchAdapter if callable(getattr(o, "on_samples", None)) else _Adapter)(system, o)
        for o in observers
    ]


def sample_times(scenario, observers: list[Observer]) -> np.ndarray:
    """The scenario's sample times plus any times the observers ask for."""
    t_end = scenario.data["run"]["t_end"]
    base = scenario.sample_times()
    if np.ndim(base) == 0:
        n = int(math.floor(t_end / base * (1 + 1e-12))) + 1
        times = base * np.arange(n)
    else:
        times = np.asarray(base, dtype=float)
    extra = np.asarray([t for o in observers for t in o.wanted_times(t_end)], dtype=float)
    # an observer's exact time replaces a grid time a rounding error away (275e-6 vs 0.275e-3)
    tol = 1e-9 * (float(np.min(np.diff(times))) if len(times) > 1 else t_end)
    grid = np.append(times, t_end)
    if len(extra):
        near = np.min(np.abs(grid[:, None] - extra[None, :]), axis=1) <= tol
        grid = grid[~near]
    merged = np.sort(np.concatenate([grid, extra]))
    keep = np.r_[True, np.diff(merged) > tol]
    return merged[keep]


_NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)

HERTZ_RANGE = 1e-2
"""The largest overlap δ/R the Hertz contact law is used for. Hertz's theory assumes a contact
radius a much smaller than the sphere's radius; for two equal spheres a² = Rδ/2, so δ/R = 1e-2
is a/R ≈ 0.07 (Johnson, *Contact Mechanics*, 1985, §4.2). The paper's strikes at 0.4 m/s reach
δ/R ≈ 1e-3; steel yields well before the bound, so runs near it are already idealised."""

CORE_OUTPUTS = ("solution.npz", "metrics.json")
"""The files every run writes into its output folder."""


def run_scenario(
    scenario,
    out: str | Path | None = None,
    *,
    progress: bool | str = "auto",
    overwrite: bool = False,
    painter: bool | str = False,
):
    """See :meth:`granplug.app.scenario.Scenario.run`."""
    if painter not in (True, False, "auto"):
        raise ValueError(f"painter must be True, False or 'auto', not {painter!r}")
    out_dir = output_folder(out) if out is not None else None
    # observers write files: without an output folder a run writes nothing, so none is attached
    observers = scenario.observers(out_dir) if out_dir is not None else []
    # the painter imports matplotlib on another core while the system is built and solved
    apart = Painter.start() if wants_painter(painter) and _draws(out_dir, observers) else None
    try:
        return _run_scenario(scenario, out_dir, observers, progress, overwrite, apart)
    finally:
        if apart is not None:
            apart.close()


def wants_painter(painter: bool | str) -> bool:
    """Whether a run asked for ``painter`` (see :meth:`~granplug.app.scenario.Scenario.run`)
    draws its pictures in a painter process: True always; ``"auto"`` where this process would
    have to import matplotlib to draw them (one that has drawn before draws its next pictures
    sooner itself), unless the environment says ``GRANPLUG_PAINTER=0``."""
    if painter is True:
        return True
    return (
        painter == "auto"
        and "matplotlib.figure" not in sys.modules
        and os.environ.get("GRANPLUG_PAINTER", "1") != "0"
    )


def _draws(out_dir: Path | None, observers: list[Observer]) -> bool:
    """Whether any of ``observers`` writes a picture (a file with a picture's suffix)."""
    return out_dir is not None and any(
        is_picture(path) for observer in observers for path in observer.outputs().values()
    )


def _run_scenario(scenario, out_dir, observers, progress, overwrite, painter):
    system = scenario.build_system()
    check_overlaps(scenario, system)
    problem = scenario.problem(system)
    alg = scenario.algorithm()
    for n, observer in enumerate(observers):
        scenario.check_observer(n, observer, system)
        observer.painter = painter
    times = sample_times(scenario, observers)
    run = _Run(scenario, system, problem, alg, observers, times, progress, painter)
    if out_dir is None:
        return run.result(run.solve(), None)
    planned = planned_outputs(out_dir, list(_outputs(out_dir, observers)), scenario.path)
    with FolderLock(out_dir) as lock:
        # From here to the end of the writing, the first SIGINT or SIGTERM stops the
        # integration at the next sample, or lets the writing finish; a second one aborts,
        # saying which files are missing.
        stop = StopRequest.install()
        stop.on_abort = functools.partial(_aborted, out_dir, list(planned), lock, painter)
        try:
            claim(out_dir, planned, overwrite)
            record = OutputRecord(out_dir, list(planned)).start()
            try:
                return run.into(out_dir, stop, record)
            finally:
                if not record.finished:
                    with contextlib.suppress(OSError):  # the record of the start still holds
                        record.finish()
        finally:
            stop.restore()


class _Run:
    """One run's parts, solved and written (:func:`run_scenario`)."""

    def __init__(self, scenario, system, problem, alg, observers, times, progress, painter=None):
        self.scenario, self.system, self.problem, self.alg = scenario, system, problem, alg
        self.observers, self.times, self.progress = observers, times, progress
        self.painter = painter

    def solve(self, stop: StopRequest | None = None, first: list | None = None) -> Solution:
        """The solve, with ``first`` (ODE-layer observers) before the scenario's, and the
        painter (which waits for their pictures) after them."""
        last = [self.painter] if self.painter is not None else []
        return solve(
            self.problem,
            self.alg,
            saveat=self.times,
            observers=[*(first or ()), *observe(self.system, self.observers), *last],
            save_samples=self.scenario.data["run"]["keep_samples"],
            progress=self.progress,
            stop=stop,
        )

    def result(self, sol: Solution, out_dir: Path | None, metrics: dict | None = None):
        if metrics is None:
            metrics = compute_metrics(self.scenario, self.system, sol, self.observers)
        if not sol.success:
            raise SolverError(sol.message, t_reached=sol.t_reached, solution=sol)
        return RunResult(self.system, self.problem, sol, metrics, out_dir)

    def into(self, out_dir: Path, stop: StopRequest, record: OutputRecord):
        """Solve and write every output into ``out_dir``, also after a failure or a signal;
        the ``record`` of what was written last."""
        # solution.npz is written on a thread of its own from the integration's end, while
        # the observers draw and write their files (its deflating runs outside the GIL)
        early = SolutionWriter(out_dir, self.scenario, self.system)
        try:
            sol = self.solve(stop, first=[early])
        except BaseException as err:
            # every output of the samples so far, as after a solver failure
            sol = getattr(err, "solution", None)
            if sol is None:
                with contextlib.suppress(BaseException):  # the first error is the one raised
                    early.join()
                raise
            cause = err.__cause__
            no_room = isinstance(cause, OSError) and cause.errno in _NO_ROOM
            try:
                self.write(out_dir, sol, stop, record, early)
            except OutputError:
                if not no_room:
                    raise
            if no_room:  # the run stopped for want of room: say so, whatever else was kept
                raise OutputError(cause.filename or out_dir, cause) from err
            if stop and not isinstance(err, Interrupted):
                stop.honoured = True
                raise Interrupted(stop.signum, solution=sol, writing=True) from err
            raise
        long = sol.stats.get("wall_time", 0.0) >= 2.0
        shown = self.progress is True or (self.progress == "auto" and long)
        with phase("writing solution.npz and metrics.json", shown):
            metrics = self.write(out_dir, sol, stop, record, early)
        if stop:
            stop.honoured = True
            _note_stop(out_dir, sol, stop, record, metrics)  # if it came after the last look
            raise Interrupted(stop.signum, solution=sol, writing=True)
        return self.result(sol, out_dir, metrics)

    def write(
        self,
        out_dir: Path,
        sol: Solution,
        stop: StopRequest,
        record: OutputRecord,
        early: SolutionWriter | None = None,
    ):
        """``solution.npz`` (or the end of ``early``'s writing of it), ``metrics.json``, then
        the record of every file written; a signal while the record is written is said in
        ``metrics.json`` too (and recorded again)."""
        metrics = write_outputs(
            out_dir, self.scenario, self.system, sol, self.observers, stop, early=early
        )
        with contextlib.suppress(OSError):  # the record of the start still holds
            record.finish()
        _note_stop(out_dir, sol, stop, record, metrics)
        return metrics


def _note_stop(out_dir: Path, sol: Solution, stop, record: OutputRecord, metrics: dict) -> None:
    """If ``stop`` fired since ``metrics.json`` was written, say so in it (and record it)."""
    if not _stopped_while_writing(sol, stop):
        return
    metrics.update(retcode=sol.retcode, message=sol.message)
    with contextlib.suppress(OSError):
        write_text(out_dir / "metrics.json", _metrics_text(metrics))
        record.finish()


def _aborted(
    out_dir: Path, planned: list[Path], lock: FolderLock, painter: Painter | None, signum: int
) -> None:
    """A second signal ends the run at once: say which outputs are not there (the painter
    ended first, so that none appears after it is said to be missing)."""
    if painter is not None:
        painter.kill()
    lock.release()
    inside = out_dir.resolve()
    missing = sorted(p.relative_to(inside).as_posix() for p in planned if not os.path.lexists(p))
    name = signal.Signals(signum).name
    what = f"not written: {', '.join(missing)}" if missing else "every output was there"
    log.error(
        "aborted by %s (a second signal); %s; the files in %s/ are whole (a recording ends "
        "where it was cut)",
        name,
        what,
        out_dir,
    )


def check_overlaps(scenario, system) -> None:
    """Refuse, before the run, overlaps beyond :data:`HERTZ_RANGE`: those the precompression
    sets (between beads and against the walls) and the peak overlap of the fastest strike,
    where the pair law stores the kinetic energy ½μv0² of two colliding beads
    (:meth:`~granplug.physics.system.System.scales`), unless ``run.allow_large_overlap``."""
    if scenario.data["run"]["allow_large_overlap"]:
        return
    radius = system.geometry.radius
    hint = (
        f"beyond the Hertz model's range δ/R ≤ {HERTZ_RANGE:g}; set run.allow_large_overlap "
        "= true (or --allow-large-overlap) to run anyway"
    )
    pre = scenario.data["contact"]["precompression"]
    gaps, radii = system.arrays.wall_gap, system.arrays.wall_radius
    wall = float(np.max((radii - gaps) / radii)) if len(gaps) else 0.0
    if max(pre, wall) > HERTZ_RANGE:
        raise ScenarioError(
            f"precompression = {pre:g} presses touching beads by δ0/R = {pre:.3g} and beads "
            f"against the walls by δ/R = {wall:.3g}, {hint}",
            key="contact.precompression",
            path=scenario.path,
        )
    if not system.strikers and not system.moving_walls:
        return
    delta, v = system.scales()
    peak = delta / radius
    speeds = [s.get("v0", 0.0) for s in scenario.data["strikers"]]
    n = int(np.argmax(speeds)) if speeds else 0  # the fastest striker's table
    if peak > HERTZ_RANGE:
        limit = v * (HERTZ_RANGE / peak) ** 1.25  # the peak overlap grows as v0^(4/5)
        raise ScenarioError(
            f"the strike at v0 = {v:g} m/s presses its bead by about δ/R = {peak:.3g} at its "
            f"peak, {hint} (here v0 up to about {limit:.3g} m/s)",
            key=f"strikers.{n}.v0",
            path=scenario.path,
        )
    if v > 0 and not peak > 1e-30:
        raise ScenarioError(
            f"v0 = {v:g} m/s is too slow to resolve: its strike's peak overlap, "
            f"δ/R = {peak:.3g}, is lost in double precision",
            key=f"strikers.{n}.v0",
            path=scenario.path,
        )


def _outputs(out_dir: Path, observers: list[Observer]):
    """``(path, who writes it, its key path or None)`` for every file of the run."""
    for name in CORE_OUTPUTS:
        yield out_dir / name, f"the run itself ({name})", None
    for n, observer in enumerate(observers):
        for key, path in observer.outputs().items():
            yield path, f"observers.{n}.{key} ({observer.name})", f"observers.{n}.{key}"


def compute_metrics(
    scenario,
    system,
    sol: Solution,
    observers: list[Observer],
    energies: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> dict:
    """``metrics.json``'s content: front speed, energies, drift, solver statistics, scenario.
    ``energies`` are the kinetic, total and dissipated energy per sample, if already
    computed. The drift is the energy ledger's, total + dissipated."""
    calls = system_calls(sol)
    m: dict[str, Any] = {
        "title": scenario.title,
        "n_beads": system.n_beads,
        "n_contacts": system.n_contacts,
        "n_wall_contacts": system.n_wall_contacts,
        "retcode": sol.retcode,
        "message": sol.message,
        "t_reached": sol.t_reached,
        "front_speed": None,
        "max_kinetic_energy": None,
        "energy_drift": None,
        "energy_dissipated": None,
        "solver": {"name": sol.alg, **sol.stats, **calls},
        "events": [{"t": e.t, "name": e.name, "index": e.index, **e.info} for e in sol.events],
    }
    reasons = {}
    if len(sol.t) > 1:
        ke, te, we = energies if energies is not None else _energies(system, sol)
        m["max_kinetic_energy"] = float(np.max(ke))
        m["energy_drift"] = measures.energy_drift(te + we, sol.t, [e.t for e in sol.events])
        m["energy_dissipated"] = float(we[-1])
        if system.n_rot:  # the friction's share of it, and the spheres' rotation
            m["energy_friction"] = float(system.friction_work(sol.u[-1]))
            m["max_rotational_energy"] = float(np.max(system.rotational_energy(sol.u)))
        if not np.max(np.abs(te)) > measures.ENERGY_FLOOR:
            reasons["energy_drift"] = (
                f"no energy to speak of: the total energy never exceeds {measures.ENERGY_FLOOR:g} J"
            )
        if _one_direction(system):
            s = system.strikers[0]
            rows = system.rows_from(s.target, s.direction)
            # the rows' maxima straight from the states (only the rows' beads, no |v| array)
            speed = measures.batch_row_maxima(sol.u, system.nq, measures.row_members(rows))
            m["front_speed"] = measures.front_speed(sol.t, speed, system.geometry.radius)
            if int(rows.max()) < measures.FRONT_LAST_ROW:
                reasons["front_speed"] = (
                    f"the crystal has {int(rows.max())} rows along the strike, fewer than "
                    f"{measures.FRONT_LAST_ROW}"
                )
            else:
                reasons["front_speed"] = (
                    f"the front's first peak did not reach row {measures.FRONT_LAST_ROW} "
                    "before the run ended"
                )
        elif system.strikers:
            reasons["front_speed"] = "the strikers do not share one direction"
        else:
            reasons["front_speed"] = "no striker"
    else:
        why = (
            "the run kept only its last sample (run.keep_samples = false): the energy and "
            "front observers measure it as the run goes"
            if sol.stats.get("samples", len(sol.t)) > 1
            else "fewer than two samples"
        )
        for key in ("max_kinetic_energy", "energy_drift", "energy_dissipated", "front_speed"):
            reasons[key] = why
    # from a single sample, a drift or a front's speed is no measure, whoever computes it
    unmeasured = {"energy_drift", "front_speed"} if sol.stats.get("samples", 2) < 2 else set()
    for o in observers:
        for key, value in o.result().items():
            if key in unmeasured:
                continue
            if m.get(key) is None or _nonfinite(m[key]):
                m[key] = value
                reasons.setdefault(key, f"not a finite number from observer {o.name!r}")
    if len(sol.t):
        m["max_overlap_per_radius"] = float(largest_overlap(sol.u, system.nq, system.data))
        if m["max_overlap_per_radius"] > HERTZ_RANGE:
            warnings.warn(
                f"the largest overlap reached, δ/R = {m['max_overlap_per_radius']:.3g}, leaves "
                f"the Hertz model's range δ/R ≤ {HERTZ_RANGE:g}",
                PhysicsWarning,
                stacklevel=2,
            )
    m["scenario"] = scenario.data
    return _nulls(m, reasons)


def _nonfinite(x) -> bool:
    return isinstance(x, float) and not math.isfinite(x)


def _nulls(d: dict, reasons: dict[str, str]) -> dict:
    """``d`` with every non-finite number (at any depth) replaced by None, and beside each
    top-level key left None, ``<key>_reason`` from ``reasons`` (JSON has no NaN or inf)."""

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        if isinstance(x, np.ndarray):
            return clean(x.tolist())
        if isinstance(x, float | np.floating) and not math.isfinite(x):
            return None
        return x

    out = {}
    for key, value in d.items():
        out[key] = clean(value)
        if out[key] is None and key in reasons:
            out[f"{key}_reason"] = reasons[key]
    return out


def _one_direction(system) -> bool:
    """The front speed is defined (docs/model.md) for strikes that share one direction."""
    dirs = {tuple(np.round(s.direction, 12)) for s in system.strikers}
    return len(dirs) == 1


def system_calls(sol: Solution) -> dict:
    calls = getattr(sol.p, "calls", None)
    if calls is None:
        return {}
    return {"rhs_calls": int(calls[0]), "jvp_calls": int(calls[1])}


def _energies(system, sol: Solution) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The beads' kinetic, the total and the dissipated energy (J) of every sample."""
    if not len(sol.t):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return tuple(
        np.atleast_1d(f(sol.u))
        for f in (system.kinetic_energy, system.total_energy, system.dissipated_energy)
    )


class SolutionWriter:
    """An observer of the ODE layer that writes ``solution.npz`` on a thread of its own as
    soon as the solve hands it the finished solution (``on_finish``, called before the
    scenario's observers'), so that the file is deflated while they draw; :meth:`join` waits
    for it and gives the samples' energies it computed, or raises what stopped the writing.
    The observers still see the samples as before; ``solution.npz`` holds the same arrays."""

    name = "solution.npz"

    def __init__(self, out_dir: Path, scenario, system):
        self.out_dir, self.scenario, self.system = out_dir, scenario, system
        self.thread: threading.Thread | None = None
        self.solution: Solution | None = None
        self.energies: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.error: BaseException | None = None

    def on_finish(self, solution: Solution) -> None:
        self.solution = solution
        self.thread = threading.Thread(
            target=self._write, name="granplug-solution-npz", daemon=True
        )
        self.thread.start()

    def _write(self) -> None:
        try:
            self.energies = write_solution(self.out_dir, self.scenario, self.system, self.solution)
        except BaseException as err:  # raised again in the caller's thread by join()
            self.error = err

    def join(self, sol: Solution | None = None):
        """The energies of the samples written (None if the writing never started, or
        started from a solution other than ``sol``), once the file is whole; an error of the
        writing is raised here."""
        if self.thread is None:
            return None
        self.thread.join()
        self.thread = None
        if self.error is not None:
            err, self.error = self.error, None
            raise err
        return self.energies if sol is None or sol is self.solution else None


def write_solution(out_dir, scenario, system, sol) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Write ``solution.npz`` into ``out_dir``; returns the kinetic, total and dissipated
    energy of every sample (stored in it). An error writing it is an
    :class:`~granplug.errors.OutputError`."""
    energies = _energies(system, sol)
    rows = (
        system.rows_from(system.strikers[0].target, system.strikers[0].direction)
        if system.strikers
        else np.full(system.n_beads, -1)
    )
    path = out_dir / "solution.npz"
    run = scenario.data["run"]
    dtype, precision = run["sample_dtype"], run["sample_precision"]
    # Rounded samples are stored time-major (Fortran order), where deflate finds a tenth more
    # to compress; unrounded ones compress better bead-major, as they come (measured on the
    # demo: 28.9 against 31.8 MB rounded, 48 against 41 MB unrounded).
    order = "F" if dtype == "float32" and precision > 0 else "K"
    try:
        with atomic_path(path) as tmp:
            save_npz(
                tmp,
                {
                    "t": sol.t,
                    "position": system.geometry.sites,
                    "displacement": round_samples(
                        system.displacement(sol.u), dtype, precision, order=order
                    ),
                    "velocity": round_samples(
                        system.velocity(sol.u), dtype, precision, order=order
                    ),
                    "kinetic_energy": energies[0],
                    "total_energy": energies[1],
                    "dissipated_energy": energies[2],
                    "radius": system.geometry.bead_radii,
                    "material": np.array([m.name for m in system.bead_materials]),
                    "row": rows,
                    **_rotation(system, sol, dtype, precision, order),
                },
                compress=run["compress"],
            )
    except OSError as err:
        raise OutputError(path, err) from None
    return energies


def write_outputs(out_dir, scenario, system, sol, observers, stop=None, *, early=None) -> dict:
    """Write ``solution.npz`` and then ``metrics.json`` into ``out_dir``; returns the metrics.
    A stop request ``stop`` (:class:`~granplug.ode.interrupt.StopRequest`) that fires while
    they are written lets both finish, and ``metrics.json`` then says the run was
    interrupted. ``early``, a :class:`SolutionWriter` the solve ran, has written
    ``solution.npz`` already (or is writing it): this waits for it."""
    energies = early.join(sol) if early is not None else None
    if energies is None:
        energies = write_solution(out_dir, scenario, system, sol)
    path = out_dir / "metrics.json"
    try:
        _stopped_while_writing(sol, stop)
        metrics = compute_metrics(scenario, system, sol, observers, energies)
        inside = out_dir.resolve()
        metrics["outputs"] = [
            p.resolve().relative_to(inside).as_posix() for p, _, _ in _outputs(out_dir, observers)
        ]
        write_text(path, _metrics_text(metrics))
        if _stopped_while_writing(sol, stop):  # metrics.json says so too
            metrics.update(retcode=sol.retcode, message=sol.message)
            write_text(path, _metrics_text(metrics))
    except OSError as err:
        raise OutputError(path, err) from None
    return metrics


def _metrics_text(metrics: dict) -> str:
    return json.dumps(metrics, indent=2, default=_json, allow_nan=False)


def _stopped_while_writing(sol: Solution, stop) -> bool:
    """Mark ``sol`` interrupted if ``stop`` fired after it was last marked; True if so."""
    if not stop or sol.retcode == "Interrupted":
        return False
    sol.retcode = "Interrupted"
    sol.message = (
        f"interrupted by {stop.name} after the integration ended, while the outputs were "
        "written (each finished)"
    )
    return True


def _rotation(system, sol: Solution, dtype: str, precision: float, order: str) -> dict:
    """solution.npz's arrays of the beads' rotation (a crystal with friction): ``angle`` and
    ``angular_velocity`` (T, N), rad and rad/s, rounded as the displacements are; none for a
    frictionless crystal."""
    if not system.n_rot:
        return {}
    return {
        "angle": round_samples(system.angle(sol.u), dtype, precision, order=order),
        "angular_velocity": round_samples(
            system.angular_velocity(sol.u), dtype, precision, order=order
        ),
    }


def _json(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)
