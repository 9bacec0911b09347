"""granplug-square: an example third-party granplug plugin package.

It adds, through granplug's public API only:

- the ``square`` basin (:class:`~granplug_square.basin.Square`): square packings of
  ``size`` × ``size`` beads between four walls;
- the ``power`` and ``wall-power`` contact laws (:mod:`granplug_square.laws`): F = k δ^α, a
  Hertz-like law whose exponent α is a scenario option (α = 1.5 is Hertz);
- the ``arrival`` observer (:class:`~granplug_square.observer.Arrival`): the time at which the
  wave reaches every bead, written to ``arrival.csv``.

granplug finds it through the ``granplug`` entry point ``square = "granplug_square.plugin"``.
"""

from .basin import Square
from .laws import Power, WallPower, power_functions
from .observer import Arrival

__version__ = "0.1.0"

__all__ = ["Arrival", "Power", "Square", "WallPower", "power_functions"]
