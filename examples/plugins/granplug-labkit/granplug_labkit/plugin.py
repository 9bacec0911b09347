"""The entry-point module: granplug imports it and calls its registration hooks."""

from __future__ import annotations

from granplug import hookimpl

from .basin import Striped
from .friction import TanhFriction, WallTanhFriction
from .law import HertzDashpot, WallHertzDashpot
from .region import Ellipse


@hookimpl
def register_contact_laws(register):
    register(HertzDashpot)
    register(WallHertzDashpot)


@hookimpl
def register_regions(register):
    register(Ellipse)


@hookimpl
def register_tangential_laws(register):
    register(TanhFriction)
    register(WallTanhFriction)


@hookimpl
def register_basins(register):
    register(Striped)
