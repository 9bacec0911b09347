"""Exceptions raised by granplug, each naming what went wrong in the user's terms."""

from __future__ import annotations


class GranplugError(Exception):
    """Base class of every error granplug raises on purpose."""


class ScenarioError(GranplugError, ValueError):
    """A scenario (TOML file or Python dict) is malformed or holds an impossible value.

    ``path`` is the file (or ``None``), ``key`` the dotted key path the problem is at.
    """

    def __init__(self, message: str, *, key: str | None = None, path: str | None = None):
        self.key = key
        self.path = path
        self.message = message
        where = ""
        if path:
            where += f"{path}: "
        if key:
            where += f"[{key}] "
        super().__init__(f"{where}{message}")


class PluginError(GranplugError):
    """A plugin is broken, registered twice, or asked for by a name nobody registered."""


class UnknownNameError(PluginError, KeyError):
    """No plugin registered ``name`` in the asked-for ``kind``; ``known`` lists what is."""

    def __init__(self, kind: str, name: str, known: list[str]):
        self.kind = kind
        self.name = name
        self.known = known
        listing = ", ".join(sorted(known)) or "(none)"
        super().__init__(f"unknown {kind} {name!r}; known {kind}s: {listing}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class SolverError(GranplugError, RuntimeError):
    """The integrator stopped before the end of the time span.

    ``solution`` holds every sample saved up to ``t_reached``.
    """

    def __init__(self, message: str, *, t_reached: float, solution=None):
        self.t_reached = t_reached
        self.solution = solution
        super().__init__(f"{message} (integration reached t = {t_reached:.6g} s)")


class NoWorkersError(GranplugError, RuntimeError):
    """A Dask ensemble's scheduler had no worker for longer than the ensemble waits
    (``EnsembleDask(no_workers_timeout=...)``); ``done`` trajectories of ``total`` had
    finished (a sweep keeps their rows)."""

    def __init__(self, message: str, *, done: int, total: int):
        self.done, self.total = done, total
        super().__init__(message)


class OutputError(GranplugError, OSError):
    """An output file could not be written (a full disk, a folder gone); ``path`` names it.
    The outputs already written are whole and stay (see :mod:`granplug.atomic`)."""

    def __init__(self, path, cause: OSError):
        self.path = path
        self.cause = cause
        super().__init__(f"cannot write {path}: {cause.strerror or cause}")


class ObserverError(GranplugError):
    """An observer raised; ``observer`` names it and ``solution`` keeps the samples saved so far."""

    def __init__(self, observer: str, cause: BaseException, *, solution=None):
        self.observer = observer
        self.solution = solution
        super().__init__(f"observer {observer!r} failed: {type(cause).__name__}: {cause}")


class GeometryWarning(UserWarning):
    """A basin's geometry runs but is likely not what its plugin meant: a wall whose normal
    points out of the basin, so that it holds none of the beads lying against it."""


class PhysicsWarning(UserWarning):
    """A run left the range its model holds in (an overlap beyond the Hertz law's range)."""


class CacheWarning(UserWarning):
    """A cache of compiled code on disk was damaged (a file cut short or garbled): it was
    removed and its code compiled again."""


class Interrupted(KeyboardInterrupt):
    """A run was stopped by SIGINT (Ctrl-C) or SIGTERM; it stopped at the next sample and kept
    every sample saved so far in ``solution`` (``retcode == "Interrupted"``, ``t_reached``).
    ``writing`` is true when the signal came after the integration had ended, while the
    outputs were written (which then all finished). A ``KeyboardInterrupt`` (not an
    ``Exception``), so that a script looping over runs stops as it would anyway.
    ``signal`` is the signal's number; a command-line tool exits with 128 + ``signal``."""

    def __init__(self, signum: int, *, solution=None, writing: bool = False):
        import signal as _signal

        self.signal = signum
        self.solution = solution
        self.writing = writing
        self.signal_name = _signal.Signals(signum).name
        t = f" at t = {solution.t_reached:.6g} s" if solution is not None else ""
        super().__init__(f"interrupted by {self.signal_name}{t}")
