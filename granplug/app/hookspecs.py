"""The hooks a granplug plugin implements.

Every hook is a *registration* hook: it receives a ``register`` callable and calls it once per
thing it adds, e.g. ``register(Hexagon)``. The core keeps the registries; the built-in plugins in
``granplug_plugins`` use exactly these hooks. See ``docs/plugins.md``.
"""

from __future__ import annotations

from collections.abc import Callable

import pluggy

hookspec = pluggy.HookspecMarker("granplug")
hookimpl = pluggy.HookimplMarker("granplug")


@hookspec
def register_basins(register: Callable) -> None:
    """Register basin geometries: ``register(BasinSubclass)``, each with a unique ``name``."""


@hookspec
def register_materials(register: Callable) -> None:
    """Register bead and wall materials: ``register(Material(...))``."""


@hookspec
def register_regions(register: Callable) -> None:
    """Register shapes of material regions: ``register(RegionSubclass)``."""


@hookspec
def register_contact_laws(register: Callable) -> None:
    """Register bead–bead and bead–wall laws: ``register(PairLawSubclass | WallLawSubclass)``."""


@hookspec
def register_tangential_laws(register: Callable) -> None:
    """Register friction laws: ``register(PairTangentialLaw or WallTangentialLaw subclass)``."""


@hookspec
def register_strikers(register: Callable) -> None:
    """Register striker kinds: ``register(StrikerSubclass)``."""


@hookspec
def register_observers(register: Callable) -> None:
    """Register observers that watch a run as it goes: ``register(ObserverSubclass)``."""


@hookspec
def register_solvers(register: Callable) -> None:
    """Register integration algorithms: ``register(AlgorithmSubclass)``."""
