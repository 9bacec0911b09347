"""The algorithms :func:`~granplug.ode.solve` knows by name (``solve(prob, "cvode-adams")``).

The ODE layer registers none of them and imports no one who does. Used alone, it keeps a table
of its own, filled with :func:`register_algorithm`. An application that keeps its solvers
elsewhere hands the layer a function returning that table (:func:`use_algorithms`): granplug's
plugin manager gives its ``solver`` registry, filled by the ``register_solvers`` hook, and so
loads the plugins on the first lookup by name.
"""

from __future__ import annotations

from collections.abc import Callable

from ..registry import Registry
from .algorithm import Algorithm

_OWN: Registry[type[Algorithm]] = Registry("solver", Algorithm)
_table: Callable[[], Registry[type[Algorithm]]] = lambda: _OWN  # noqa: E731


def use_algorithms(
    table: Callable[[], Registry[type[Algorithm]]] | None,
) -> Callable[[], Registry[type[Algorithm]]]:
    """Look names up in ``table()`` from now on (called at every lookup, so it may load what
    it holds on first use); None goes back to the layer's own table. Returns the function in
    use before, to put it back."""
    global _table
    before = _table
    _table = table if table is not None else (lambda: _OWN)
    return before


def algorithms() -> Registry[type[Algorithm]]:
    """The table of algorithm classes by name that ``solve`` uses now."""
    return _table()


def register_algorithm(cls: type[Algorithm], *, plugin: str = "(local)") -> None:
    """Add the :class:`Algorithm` subclass ``cls`` under its ``name`` to the table in use; a
    name already taken is a :class:`~granplug.errors.PluginError`."""
    algorithms().add(cls, plugin=plugin, distribution="(local)")


def get_algorithm(name: str) -> type[Algorithm]:
    """The algorithm class registered as ``name``; an unknown name is an
    :class:`~granplug.errors.UnknownNameError` listing the known ones."""
    return algorithms().get(name)
