"""Name -> plugin object tables, one per kind, that refuse duplicates and explain unknown names."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from .errors import PluginError, UnknownNameError

T = TypeVar("T")


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One registered thing: its name, the object, and the plugin and distribution it came from."""

    name: str
    obj: T
    plugin: str
    distribution: str
    version: str


class Registry(Generic[T]):
    """A table of one kind of plugin object (``kind`` is e.g. ``"basin"``), keyed by name."""

    def __init__(self, kind: str, base: type | None = None, *, instances: bool = False, check=None):
        self.kind = kind
        self.base = base
        self.instances = instances  # materials are instances; everything else is a class
        self.check = check  # kind-specific check of the object; raises ValueError
        self._entries: dict[str, Entry[T]] = {}

    def add(self, obj: Any, *, plugin: str, distribution: str, version: str = "") -> None:
        """Add ``obj`` under its ``name``; a second object of the same name is an error."""
        name = getattr(obj, "name", None)
        if not isinstance(name, str) or not name:
            raise PluginError(
                f"plugin {plugin!r} (distribution {distribution!r}) registered a {self.kind} "
                f"without a string `name`: {obj!r}"
            )
        who = f"plugin {plugin!r} (distribution {distribution!r})"
        if self.base is not None:
            if self.instances:
                ok, want = isinstance(obj, self.base), f"a {self.base.__name__} instance"
            else:
                ok = isinstance(obj, type) and issubclass(obj, self.base)
                want = f"a subclass of {self.base.__name__} (the class, not an instance)"
            if not ok:
                raise PluginError(
                    f"{who} registered {self.kind} {name!r} as {obj!r}; expected {want}"
                )
        if self.check is not None:
            try:
                self.check(obj)
            except (ValueError, TypeError) as exc:
                raise PluginError(f"{who}: {self.kind} {name!r}: {exc}") from None
        if name in self._entries:
            old = self._entries[name]
            raise PluginError(
                f"{self.kind} {name!r} is registered twice: by plugin {old.plugin!r} "
                f"(distribution {old.distribution!r}) and by plugin {plugin!r} "
                f"(distribution {distribution!r})"
            )
        self._entries[name] = Entry(name, obj, plugin, distribution, version)

    def remove(self, name: str) -> None:
        """Forget ``name`` (used to undo a plugin whose registration failed half-way)."""
        self._entries.pop(name, None)

    def get(self, name: str) -> T:
        """The object registered as ``name``; an unknown name lists the known ones."""
        try:
            return self._entries[name].obj
        except KeyError:
            raise UnknownNameError(self.kind, name, list(self._entries)) from None

    def entry(self, name: str) -> Entry[T]:
        self.get(name)
        return self._entries[name]

    def names(self) -> list[str]:
        return sorted(self._entries)

    def entries(self) -> list[Entry[T]]:
        return [self._entries[n] for n in self.names()]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self._entries)
