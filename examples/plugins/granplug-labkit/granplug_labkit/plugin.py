"""The entry-point module: granplug imports it and calls its registration hooks."""

from __future__ import annotations

from granplug import hookimpl

from .region import Ellipse


@hookimpl
def register_regions(register):
    register(Ellipse)
