"""Declared options of plugins and scenario tables: type, default, check, one line of doc.

A plugin class lists its options in ``options = {name: Option(...)}``; the scenario reader uses
them to reject unknown keys, wrong types and impossible values with the key path in the message,
and ``docs/`` lists them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .errors import ScenarioError

_REQUIRED = object()

_TYPE_NAMES = {
    int: "an integer",
    float: "a number",
    str: "a string",
    bool: "true or false",
    list: "a list",
    dict: "a table",
}


@dataclass(frozen=True)
class Option:
    """One option: ``kind`` its Python type (int, float, str, bool, list), ``default`` its value
    when absent (``REQUIRED`` for none), ``check`` a predicate on the value, ``expect`` how the
    error message describes a valid value, ``doc`` one sentence with units. ``file``: the value
    names a file the plugin writes, inside the output folder (an observer's options whose name
    ends in ``path`` are file options too)."""

    kind: type | tuple[type, ...]
    default: Any = _REQUIRED
    doc: str = ""
    check: Callable[[Any], bool] | None = None
    expect: str = ""
    file: bool = False

    @property
    def required(self) -> bool:
        return self.default is _REQUIRED

    def coerce(self, value: Any, key: str, path: str | None = None) -> Any:
        """``value`` converted to this option's type, or a ScenarioError naming ``key``.
        None is accepted for an option whose default is None (it means "not given")."""
        if value is None and self.default is None:
            return None
        kinds = self.kind if isinstance(self.kind, tuple) else (self.kind,)
        ok = False
        for kind in kinds:
            if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
                value, ok = float(value), True
                break
            if kind is int and isinstance(value, int) and not isinstance(value, bool):
                ok = True
                break
            if kind not in (float, int) and isinstance(value, kind):
                ok = True
                break
        if not ok:
            want = " or ".join(_TYPE_NAMES.get(k, k.__name__) for k in kinds)
            raise ScenarioError(
                f"expected {want}, got {type(value).__name__} {value!r}", key=key, path=path
            )
        if self.check is not None and not self.check(value):
            raise ScenarioError(
                f"{value!r} is not allowed: expected {self.expect or 'a valid value'}",
                key=key,
                path=path,
            )
        return value


REQUIRED = _REQUIRED


def positive(x: float) -> bool:
    return x > 0


def non_negative(x: float) -> bool:
    return x >= 0


def is_point(p: list) -> bool:
    """A point [x, y] of two numbers."""
    return len(p) == 2 and all(isinstance(x, int | float) for x in p)


def resolve_options(
    declared: dict[str, Option],
    given: dict[str, Any],
    *,
    prefix: str,
    path: str | None = None,
    ignore: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Check ``given`` against ``declared``: unknown keys, missing required keys, types, values.

    Returns every declared option with defaults filled in. Keys in ``ignore`` are skipped (the
    caller handles them). ``prefix`` is the table's key path, for messages.
    """
    out: dict[str, Any] = {}
    for key in given:
        if key in ignore:
            continue
        if key not in declared:
            known = ", ".join(sorted(set(declared) | set(ignore)))
            raise ScenarioError(
                f"unknown key {key!r}; known keys here: {known}",
                key=f"{prefix}.{key}" if prefix else key,
                path=path,
            )
    for key, opt in declared.items():
        full = f"{prefix}.{key}" if prefix else key
        if key in given:
            out[key] = opt.coerce(given[key], full, path)
        elif opt.required:
            raise ScenarioError("this key is required", key=full, path=path)
        else:
            out[key] = opt.default
    return out
