"""Observers: plugins that watch a run while it goes (energy, fronts, pictures, recordings).

The runner calls, in order: ``on_start(system, problem)`` once, ``on_sample(t, state)`` at every
saved time while the integrator runs, ``on_event(event)`` when a callback fires, and
``on_finish(solution)`` once. An observer keeps only what it needs: a :class:`State` is a view
valid during the call.

An observer may also define ``on_samples(ts, us)``: it then gets every sample through it
instead of ``on_sample``, several at a time (``ts`` (k,) in s, ``us`` (k, n) states, a view
valid during the call) when the solver saves samples in compiled batches (the native CVODE).
The built-in energy, front and rerun observers do, so that their per-sample work runs over
whole batches in compiled or vectorised code; a simple observer needs only ``on_sample``.
Every observer of a run gets the same ``us`` array of a batch: :func:`batch_total_energy`
computes the total energy of a batch once and gives it to each observer that asks.
"""

from __future__ import annotations

import os
import weakref
from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from ..errors import ScenarioError
from ..options import Option, resolve_options
from .output_folder import output_name_problem
from .painter import Painter, resolve_function

if TYPE_CHECKING:
    from ..ode import Event, ODEProblem, Solution
    from ..physics.system import System


PICTURE_FORMATS = ("png", "pdf", "svg")
"""The formats a picture is written in, named by its file's suffix."""


def _suffix(path: str | os.PathLike) -> str:
    return Path(path).suffix.lower().lstrip(".")


def is_picture(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a picture file: its suffix is one of :data:`PICTURE_FORMATS`."""
    return _suffix(path) in PICTURE_FORMATS


def picture_format(path: str | os.PathLike) -> str:
    """The format of the picture file ``path`` from its suffix, lower case: ``"png"``,
    ``"pdf"`` or ``"svg"``; any other suffix (or none) is a ValueError naming the three."""
    suffix = _suffix(path)
    if not is_picture(path):
        got = f"suffix {Path(path).suffix!r}" if suffix else "no suffix"
        raise ValueError(
            f"{os.fspath(path)!r} has {got}: a picture is written as .png, .pdf or .svg, "
            "chosen by its file name"
        )
    return suffix


def _picture_name_ok(value: str, optional: bool) -> bool:
    if optional and value == "":
        return True
    return is_picture(value)


def picture_option(default: str, doc: str, *, optional: bool = True) -> Option:
    """An observer's option naming a picture file: a ``file`` option whose suffix (``.png``,
    ``.pdf`` or ``.svg``) chooses the format; any other suffix is refused when the scenario
    is read, before anything runs. ``optional``: ``""`` is allowed too (no picture)."""
    return Option(
        str,
        default,
        doc,
        check=lambda value: _picture_name_ok(value, optional),
        expect="a file name ending in .png, .pdf or .svg" + (" ('' for none)" if optional else ""),
        file=True,
    )


def dpi_option(doc: str = "resolution of the pictures, dots per inch (PNG pixels)") -> Option:
    """An observer's ``dpi`` option: 150 by default, 30 to 1200."""
    return Option(
        int, 150, doc, check=lambda n: 30 <= n <= 1200, expect="an integer from 30 to 1200"
    )


_last_energy: tuple = (lambda: None, lambda: None, None)  # weak refs to system, us; energies


def batch_total_energy(system: System, us: np.ndarray) -> np.ndarray:
    """``system.total_energy(us)`` of a batch ``us`` (k, n), computed once per batch: the
    observers of a run receive the same array object, so the second one to ask for the same
    batch gets the first one's (read-only) result. Keyed by the identity of ``system`` and
    ``us`` through weak references, so nothing of a finished run is kept alive and an array
    that died cannot be mistaken for a new one with the same id."""
    global _last_energy
    system_, us_, energies = _last_energy
    if system_() is system and us_() is us:
        return energies
    energies = np.atleast_1d(system.total_energy(us))
    energies.flags.writeable = False
    # one assignment: runs in threads may replace each other's entry, never mix them
    _last_energy = (weakref.ref(system), weakref.ref(us), energies)
    return energies


class State:
    """The crystal at one saved time ``t`` (s), read from the state vector ``u``."""

    def __init__(self, system: System, t: float, u: np.ndarray):
        self.system = system
        self.t = t
        self.u = u

    @cached_property
    def displacement(self) -> np.ndarray:
        """(N, 2) bead displacements, m."""
        return self.system.displacement(self.u)

    @cached_property
    def velocity(self) -> np.ndarray:
        """(N, 2) bead velocities, m/s."""
        return self.system.velocity(self.u)

    @cached_property
    def speed(self) -> np.ndarray:
        """(N,) |v| per bead, m/s."""
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])

    @cached_property
    def position(self) -> np.ndarray:
        """(N, 2) current bead centres, m."""
        return self.system.geometry.sites + self.displacement

    @cached_property
    def kinetic_energy(self) -> float:
        """Kinetic energy of the basin's beads, J."""
        return float(self.system.kinetic_energy(self.u))

    @cached_property
    def total_energy(self) -> float:
        """Kinetic energy of every body plus elastic energy of every contact, J."""
        return float(self.system.total_energy(self.u))


class Observer:
    """Base class of observer plugins.

    A subclass sets ``name`` and ``options`` and overrides any of the four ``on_*`` methods.
    ``self.opts`` holds the validated options of its ``[[observers]]`` table and ``self.out``
    the run's output folder (file options are relative to it). ``self.scenario`` is the
    resolved scenario of the run (``Scenario.data``: every key, defaults filled in) when the
    observer comes from :meth:`granplug.app.scenario.Scenario.observers`, else ``None``.
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    scenario: dict | None = None
    painter: Painter | None = None  # set by the runner of a run with a painter process

    def __init__(self, out: str | Path = ".", **options: Any):
        self.out = Path(out)
        self.opts = resolve_options(self.options, options, prefix=self.name)
        self.check_file_names(self.opts)

    @classmethod
    def file_options(cls) -> dict[str, Option]:
        """The options naming files this observer writes: every ``str`` option marked
        ``file=True`` or named ``...path``."""
        return {
            key: option
            for key, option in cls.options.items()
            if (option.file or key.endswith("path")) and option.kind is str
        }

    @classmethod
    def check_file_names(cls, opts: dict) -> None:
        """Raise a :class:`~granplug.errors.ScenarioError` (``key`` the option's name) for a
        file option of ``opts`` that does not name a file inside the output folder: an
        absolute path, ``..``, the folder itself, or an empty name where the option does not
        take ``""`` for "none" (as an optional picture does). Called when a scenario is read,
        so that nothing runs with a file that would land outside its folder."""
        for key, option in cls.file_options().items():
            value = opts.get(key)
            if not isinstance(value, str):
                continue
            if value == "" and option.check is not None and option.check(""):
                continue  # "" means no such file
            problem = output_name_problem(value)
            if problem is not None:
                raise ScenarioError(f"{value!r}: {problem}", key=key)

    def path(self, key: str) -> Path:
        """The file named by option ``key``, inside the output folder."""
        return self.out / self.opts[key]

    def outputs(self) -> dict[str, Path]:
        """The files this observer will write, by option name: those of
        :meth:`file_options`, unless empty. The runner refuses two outputs on one path, and a
        path leading outside the output folder, before the run starts; override to leave out
        what a setting does not write."""
        return {key: self.path(key) for key in self.file_options() if self.opts.get(key)}

    def validate(self, system: System) -> None:
        """Raise a :class:`~granplug.errors.ScenarioError` (with ``key`` the option's name)
        for options that do not fit ``system``. Called after the system is built and before
        anything is written or integrated. The base class checks that every file of
        :meth:`outputs` lies in the output folder or in a folder that exists and can be written."""
        for key, path in self.outputs().items():
            parent = path.parent
            if parent != self.out and not parent.is_dir():
                raise ScenarioError(
                    f"{self.opts[key]!r}: the folder {parent} does not exist", key=key
                )
            if parent.is_dir() and not os.access(parent, os.W_OK | os.X_OK):
                raise ScenarioError(
                    f"{self.opts[key]!r}: the folder {parent} cannot be written", key=key
                )

    def wanted_times(self, t_end: float) -> list[float]:
        """Times (s) this observer needs samples at, added to the run's saved times."""
        return []

    def on_start(self, system: System, problem: ODEProblem) -> None:
        """Called once before the first sample."""

    def on_sample(self, t: float, state: State) -> None:
        """Called at every saved time, during the integration."""

    def on_event(self, event: Event) -> None:
        """Called when a callback fires (a wall freezing, a delayed strike starting)."""

    def on_finish(self, solution: Solution) -> None:
        """Called once after the last sample, also after a solver failure."""

    def result(self) -> dict:
        """Numbers this observer measured, merged into ``metrics.json`` (default: none)."""
        return {}

    def draw(self, picture: Callable[..., Any] | str, *args: Any, **kwargs: Any) -> None:
        """Draw a picture: call ``picture(*args, **kwargs)``, a function that writes its file
        (such as :func:`granplug.app.pictures.energy_plot` given a path), now; or, in a run
        with a painter process (:mod:`granplug.app.painter`, as ``granplug run`` has), hand
        it to that process and return at once, the run waiting for it after the last
        observer's ``on_finish``. ``picture`` may be named as ``"module:function"`` (e.g.
        ``"granplug.app.pictures:energy_plot"``), so that a run with a painter never imports
        matplotlib itself. Either way a picture that raises is this observer's
        :class:`~granplug.errors.ObserverError`. For the painter, ``picture`` must be a
        module-level function and its arguments picklable (plain data: arrays, numbers,
        strings, paths; anything else is drawn in the run's process)."""
        if self.painter is None:
            resolve_function(picture)(*args, **kwargs)
        else:
            self.painter.submit(self.name, picture, args, kwargs)
