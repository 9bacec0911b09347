"""The plugin manager: built-ins and installed packages, loaded through one path.

Built-in modules (:data:`DEFAULT_PLUGINS`) and every entry point in the ``granplug`` group are
registered with the same pluggy manager; each registration hook is then called once per plugin
with a ``register`` callable that records who registered what. ``GRANPLUG_TRACE_PLUGINS=1``
prints every hook call and what it registered.
"""

from __future__ import annotations

import importlib
import logging
import os
from dataclasses import dataclass
from importlib import metadata
from typing import Any

import pluggy

from .._version import __version__
from ..errors import PluginError
from ..ode.algorithm import Algorithm
from ..ode.registry import use_algorithms
from ..physics.geometry import Basin
from ..physics.laws import (
    ContactLaw,
    TangentialLaw,
    check_functions,
    check_tangential_functions,
)
from ..physics.materials import Material
from ..physics.regions import Region
from ..physics.strikers import Striker
from ..registry import Registry
from . import hookspecs
from .observers import Observer

DEFAULT_PLUGINS = (
    "granplug_plugins.basins.hexagon",
    "granplug_plugins.basins.triangle",
    "granplug_plugins.basins.circle",
    "granplug_plugins.materials",
    "granplug_plugins.regions.half_plane",
    "granplug_plugins.regions.band",
    "granplug_plugins.regions.disc",
    "granplug_plugins.regions.annulus",
    "granplug_plugins.regions.polygon",
    "granplug_plugins.laws.hertz",
    "granplug_plugins.laws.wall_hertz",
    "granplug_plugins.laws.hertz_viscoelastic",
    "granplug_plugins.laws.wall_hertz_viscoelastic",
    "granplug_plugins.laws.hertz_restitution",
    "granplug_plugins.laws.wall_hertz_restitution",
    "granplug_plugins.laws.coulomb",
    "granplug_plugins.laws.wall_coulomb",
    "granplug_plugins.strikers.single",
    "granplug_plugins.strikers.angled",
    "granplug_plugins.strikers.corner",
    "granplug_plugins.strikers.array",
    "granplug_plugins.strikers.interior",
    "granplug_plugins.solvers.native_cvode",
    "granplug_plugins.solvers.cvode",
    "granplug_plugins.solvers.scipy_ivp",
    "granplug_plugins.solvers.native_rk",
    "granplug_plugins.observers.energy",
    "granplug_plugins.observers.front",
    "granplug_plugins.observers.snapshots",
    "granplug_plugins.observers.rerun",
    "granplug_plugins.observers.store",
    "granplug_plugins.observers.probes",
)

# hook name -> (registry kind, base class); materials are registered as instances, the rest
# as classes
KINDS = {
    "register_basins": ("basin", Basin),
    "register_materials": ("material", Material),
    "register_regions": ("region", Region),
    "register_contact_laws": ("contact law", ContactLaw),
    "register_tangential_laws": ("tangential law", TangentialLaw),
    "register_strikers": ("striker", Striker),
    "register_observers": ("observer", Observer),
    "register_solvers": ("solver", Algorithm),
}
INSTANCE_KINDS = {"material"}


log = logging.getLogger(__name__)
"""The hook calls and registrations, at DEBUG; ``GRANPLUG_TRACE_PLUGINS`` shows them on stderr."""


def _trace_to_stderr() -> None:
    """Show this module's DEBUG records on stderr as ``granplug trace: ...`` (once)."""
    if any(getattr(h, "granplug_trace", False) for h in log.handlers):
        return
    handler = logging.StreamHandler()
    handler.granplug_trace = True
    handler.setFormatter(logging.Formatter("granplug trace: %(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.DEBUG)


@dataclass(frozen=True)
class PluginInfo:
    """A loaded plugin: its name in the manager, the distribution and version it came from."""

    name: str
    distribution: str
    version: str


class Plugins:
    """A pluggy manager plus one :class:`Registry` per kind, filled by the registration hooks."""

    def __init__(self, *, entry_points: bool = True, builtins: bool = True):
        self.pm = pluggy.PluginManager("granplug")
        self.pm.add_hookspecs(hookspecs)
        self.info: dict[str, PluginInfo] = {}
        self.registries: dict[str, Registry] = {
            kind: Registry(
                kind,
                base,
                instances=kind in INSTANCE_KINDS,
                check=_CHECKS.get(kind),
            )
            for kind, base in KINDS.values()
        }
        self.trace = os.environ.get("GRANPLUG_TRACE_PLUGINS", "").lower() not in (
            "",
            "0",
            "false",
            "no",
            "off",
        )
        if self.trace:
            _trace_to_stderr()
        if builtins:
            for modname in DEFAULT_PLUGINS:
                self.add(
                    importlib.import_module(modname),
                    name=modname,
                    distribution="granplug",
                    version=__version__,
                )
        if entry_points:
            for ep in metadata.entry_points(group="granplug"):
                dist = ep.dist.name if ep.dist else "?"
                try:
                    module = ep.load()
                except Exception as exc:
                    raise PluginError(
                        f"plugin {ep.name!r} (distribution {dist!r}) failed to import "
                        f"{ep.value!r}: {type(exc).__name__}: {exc}"
                    ) from exc
                self.add(
                    module,
                    name=ep.name,
                    distribution=dist,
                    version=ep.dist.version if ep.dist else "",
                )

    def add(
        self,
        plugin: Any,
        *,
        name: str | None = None,
        distribution: str = "(local)",
        version: str = "",
    ) -> None:
        """Register ``plugin`` (a module or object with hook implementations) and run its
        registration hooks now. A hook with a wrong name or signature, a registration that
        raises, or a duplicate name is a :class:`PluginError` naming the plugin and its
        distribution, and leaves nothing of the plugin registered."""
        name = name or getattr(plugin, "__name__", None) or repr(plugin)
        who = f"plugin {name!r} (distribution {distribution!r})"
        if self.pm.has_plugin(name):
            old = self.info.get(name)
            raise PluginError(
                f"{who}: a plugin of that name is already loaded"
                + (f" from distribution {old.distribution!r}" if old else "")
            )
        try:
            self.pm.register(plugin, name=name)
            self.pm.check_pending()  # hook implementations whose name is no granplug hook
        except (pluggy.PluginValidationError, ValueError) as exc:
            if self.pm.has_plugin(name):
                self.pm.unregister(name=name)
            raise PluginError(f"{who} is invalid: {exc}") from None
        added: list[tuple[Registry, str]] = []
        try:
            for hook_name, (kind, _) in KINDS.items():
                registry = self.registries[kind]
                for impl in getattr(self.pm.hook, hook_name).get_hookimpls():
                    if impl.plugin_name != name:
                        continue

                    def register(obj: Any, _r=registry) -> None:
                        _r.add(obj, plugin=name, distribution=distribution, version=version)
                        added.append((_r, obj.name))
                        log.debug("  registered %s %r: %r", _r.kind, obj.name, obj)

                    log.debug("%s() of plugin %r (%s %s)", hook_name, name, distribution, version)
                    try:
                        impl.function(register=register)
                    except PluginError:
                        raise
                    except Exception as exc:
                        raise PluginError(
                            f"{who}: {hook_name}() failed: {type(exc).__name__}: {exc}"
                        ) from exc
        except PluginError:
            for registry, obj_name in added:
                registry.remove(obj_name)
            self.pm.unregister(name=name)
            raise
        self.info[name] = PluginInfo(name, distribution, version)

    def get(self, kind: str, name: str) -> Any:
        """The object of ``kind`` (basin, material, region, contact law, striker, observer,
        solver) registered as ``name``; an unknown name lists the known ones."""
        return self.registries[kind].get(name)

    def describe(self) -> list[dict]:
        """One row per registered thing: kind, name, plugin, distribution, version."""
        rows = []
        for kind, registry in self.registries.items():
            for e in registry.entries():
                rows.append(
                    {
                        "kind": kind,
                        "name": e.name,
                        "plugin": e.plugin,
                        "distribution": e.distribution,
                        "version": e.version,
                    }
                )
        return rows


def _check_law(law: type) -> None:
    check_functions(law)


_CHECKS = {"contact law": _check_law, "tangential law": check_tangential_functions}


_PLUGINS: Plugins | None = None


def get_plugins() -> Plugins:
    """The process-wide plugin manager, loaded on first use."""
    global _PLUGINS
    if _PLUGINS is None:
        _PLUGINS = Plugins()
    return _PLUGINS


def reset_plugins(plugins: Plugins | None = None) -> None:
    """Replace the process-wide manager (tests use this to add plugins in isolation)."""
    global _PLUGINS
    _PLUGINS = plugins


def get_solver(name: str) -> type[Algorithm]:
    """The solver class registered as ``name`` with the process-wide manager."""
    return get_plugins().get("solver", name)


def _solvers() -> Registry:
    return get_plugins().registries["solver"]


# granplug.solve(prob, "name") looks names up in the process-wide manager's solvers, loading
# the plugins on the first lookup: the ODE layer is handed the table, it never imports this.
use_algorithms(_solvers)
