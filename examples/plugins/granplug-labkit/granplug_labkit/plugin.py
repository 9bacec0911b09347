"""The entry-point module: granplug imports it and calls its registration hooks."""

from __future__ import annotations

from granplug import hookimpl

from .basin import Striped


@hookimpl
def register_basins(register):
    register(Striped)
