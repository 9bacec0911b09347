"""Contact laws: what a law plugin states (its force, potential and stiffness) and its coefficient.

A law acts on the overlap δ > 0 (m) of a contact through one coefficient ``k`` per contact (the
paper's A_ij or B_il). The three functions are numba-compiled (``@numba.njit``) functions of
``(delta, k)``; the core calls them only for δ > 0, inside its compiled right-hand side:

- ``force(delta, k)``: magnitude of the repulsive force, N;
- ``potential(delta, k)``: elastic energy stored in the contact, J (with force = dU/dδ);
- ``stiffness(delta, k)``: dF/dδ, N/m (for the Jacobian–vector products).

Law-wide parameters (an exponent, say) are options of the law; a law whose functions depend on
them builds its functions in ``__init__`` (closures over the option values).
"""

from __future__ import annotations

from typing import Any, ClassVar

from ..options import Option, resolve_options
from .materials import Material

_FUNCTIONS = ("force", "potential", "stiffness")


def check_functions(law) -> None:
    """Raise ValueError unless the law's force, potential and stiffness are numba-compiled
    functions (checked on the class when it sets them, else on the instance at build time)."""
    from numba.core.dispatcher import Dispatcher

    for attr in _FUNCTIONS:
        fn = getattr(law, attr, None)
        if fn is None:
            if isinstance(law, type):
                continue  # built per instance, in __init__
            raise ValueError(f"has no {attr} function")
        if not isinstance(fn, Dispatcher):
            raise ValueError(
                f"its {attr} is {fn!r}, not a numba-compiled function: decorate it with @numba.njit"
            )


class ContactLaw:
    """Base class of contact laws. Subclass :class:`PairLaw` or :class:`WallLaw`."""

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    force: Any = None
    potential: Any = None
    stiffness: Any = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # numba dispatchers bind like methods when read through an instance: store them as
        # static functions so ``law.force(delta, k)`` works wherever it is called from.
        for attr in _FUNCTIONS:
            value = cls.__dict__.get(attr)
            if value is not None and not isinstance(value, staticmethod):
                setattr(cls, attr, staticmethod(value))

    def __init__(self, **options: Any):
        self.opts = resolve_options(self.options, options, prefix=self.name)

    def functions(self) -> tuple[Any, Any, Any]:
        """The compiled ``(force, potential, stiffness)`` triple the kernel specialises on."""
        check_functions(self)
        return (self.force, self.potential, self.stiffness)


class PairLaw(ContactLaw):
    """A bead–bead law."""

    def coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float) -> float:
        """The contact's coefficient k from both beads' materials and radii (m)."""
        raise NotImplementedError


class WallLaw(ContactLaw):
    """A bead–wall law."""

    def coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material) -> float:
        """The contact's coefficient k from the bead's material and radius and the wall's
        material."""
        raise NotImplementedError
