"""Strikers: what starts the waves. A striker plugin adds bodies to the system being built."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from ..options import Option, non_negative, positive, resolve_options

if TYPE_CHECKING:
    from .system import SystemBuilder


class Striker:
    """Base class of striker kinds.

    A subclass sets ``name`` and ``options`` and implements :meth:`apply`, which calls the
    builder's ``add_striker`` (a free sphere hitting a bead). ``v0`` (m/s) and ``at`` (s) are
    common to every kind.
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    common_options: ClassVar[dict[str, Option]] = {
        "v0": Option(float, 0.4, "striker speed, m/s", check=positive, expect="a speed > 0 (m/s)"),
        "at": Option(
            float, 0.0, "when the strike starts, s", check=non_negative, expect="a time ≥ 0 (s)"
        ),
    }

    def __init__(self, v0: float = 0.4, at: float = 0.0, **options: Any):
        # the same checks and defaults as a scenario table, for strikers made in Python
        common = resolve_options(self.common_options, {"v0": v0, "at": at}, prefix=self.name)
        self.v0, self.at = common["v0"], common["at"]
        self.opts = resolve_options(self.options, options, prefix=self.name)

    def apply(self, builder: SystemBuilder) -> None:
        """Add this striker's bodies and contacts to ``builder`` (the basin is
        ``builder.geometry``)."""
        raise NotImplementedError
