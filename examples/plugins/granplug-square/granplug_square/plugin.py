"""The entry-point module: granplug imports it and calls its registration hooks.

Each hook receives a ``register`` callable and calls it once per class it adds; granplug records
the plugin ("square") and distribution ("granplug-square") of every name registered here.
"""

from __future__ import annotations

from granplug import hookimpl

from .basin import Square
from .laws import Power, WallPower
from .observer import Arrival


@hookimpl
def register_basins(register):
    register(Square)


@hookimpl
def register_contact_laws(register):
    register(Power)
    register(WallPower)


@hookimpl
def register_observers(register):
    register(Arrival)
