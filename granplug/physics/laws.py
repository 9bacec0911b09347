"""Contact laws: what a law plugin states, its elastic part and (optionally) its dissipative part.

A law acts on a contact's overlap δ > 0 (m) and, if it is dissipative, on the overlap's rate
δ̇ (m/s, > 0 while the contact closes), through per-contact coefficients: ``k`` for the elastic
part (the paper's A_ij or B_il) and ``c`` for the dissipative part. Every function is a
numba-compiled (``@numba.njit``) function; the core calls them only for δ > 0, inside its
compiled right-hand side.

The elastic part, functions of ``(delta, k)``:

- ``force(delta, k)``: magnitude of the repulsive elastic force, N;
- ``potential(delta, k)``: elastic energy stored in the contact, J (with force = dU/dδ);
- ``stiffness(delta, k)``: dF/dδ, N/m (for the Jacobian–vector products).

The dissipative part, functions of ``(delta, rate, k, c)``, both None for a conservative law:

- ``damping(delta, rate, k, c)``: the dissipative normal force, N (repulsive while the contact
  closes, attractive while it opens: it must do negative work, damping · rate ≥ 0);
- ``damping_gradient(delta, rate, k, c)``: its derivatives ``(∂/∂δ, ∂/∂δ̇)`` in N/m and N·s/m
  (for the Jacobian–vector products).

The core adds the two parts and clips the sum at zero, so a contact never pulls (LAMMPS's
``limit_damping``); what the dissipative part takes out of the motion is the run's dissipated
energy (``System.dissipated_energy``), integrated with the motion.

Law-wide parameters (an exponent, a damping constant) are options of the law. A law whose
functions depend on them builds its functions in ``__init__`` (closures over the option
values); a damping constant is better folded into the coefficient ``c``
(:meth:`PairLaw.damping_coefficient`), so that the functions stay module-level and their
kernels are cached on disk.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..options import Option, resolve_options
from .materials import Material

ELASTIC = ("force", "potential", "stiffness")
DISSIPATIVE = ("damping", "damping_gradient")
_FUNCTIONS = ELASTIC + DISSIPATIVE


def check_functions(law) -> None:
    """Raise ValueError unless the law's functions are numba-compiled: the three elastic ones
    always, the two dissipative ones when either is given (checked on the class when it sets
    them, else on the instance at build time)."""
    from numba.core.dispatcher import Dispatcher

    given = [a for a in DISSIPATIVE if getattr(law, a, None) is not None]
    if given and len(given) != len(DISSIPATIVE):
        missing = next(a for a in DISSIPATIVE if a not in given)
        raise ValueError(f"has a {given[0]} function but no {missing}: give both or neither")
    for attr in ELASTIC + tuple(given):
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
    damping: Any = None
    damping_gradient: Any = None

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

    @property
    def dissipative(self) -> bool:
        """Whether the law has a dissipative part (a force of the overlap rate)."""
        return self.damping is not None

    def functions(self) -> tuple[Any, Any, Any]:
        """The compiled elastic ``(force, potential, stiffness)`` the kernels specialise on."""
        check_functions(self)
        return (self.force, self.potential, self.stiffness)

    def damping_functions(self) -> tuple[Any, Any] | None:
        """The compiled ``(damping, damping_gradient)``, or None for a conservative law."""
        check_functions(self)
        return (self.damping, self.damping_gradient) if self.dissipative else None


class PairLaw(ContactLaw):
    """A bead–bead law."""

    def coefficient(self, mat_i: Material, r_i: float, mat_j: Material, r_j: float) -> float:
        """The contact's elastic coefficient k from both beads' materials and radii (m)."""
        raise NotImplementedError

    def damping_coefficient(
        self, mat_i: Material, r_i: float, mat_j: Material, r_j: float
    ) -> float:
        """The contact's dissipative coefficient c (a dissipative law's own unit). The masses
        are the spheres' (``mat.sphere_mass(r)``). A conservative law's is 0; a dissipative law
        whose coefficients are all 0 is run as its elastic part alone (the same numbers as
        that conservative law, bit for bit)."""
        return 0.0


class WallLaw(ContactLaw):
    """A bead–wall law."""

    def coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material) -> float:
        """The contact's elastic coefficient k from the bead's material and radius and the
        wall's material."""
        raise NotImplementedError

    def damping_coefficient(self, mat_bead: Material, r_bead: float, mat_wall: Material) -> float:
        """The contact's dissipative coefficient c; a wall is immovable, so the mass is the
        bead's own (``mat_bead.sphere_mass(r_bead)``), for fixed and moving walls alike."""
        return 0.0


TANGENTIAL = ("force", "force_gradient")


class TangentialLaw:
    """Base class of tangential (friction) laws. Subclass :class:`PairTangentialLaw` or
    :class:`WallTangentialLaw`.

    A tangential law acts on a touching contact through its slip velocity ``slip`` (m/s: the
    velocity of the first body's surface relative to the second's at the contact, along the
    contact's tangent, spins included) and the contact's normal force ``normal`` (N, ≥ 0), with
    two coefficients per contact ``a``, ``b`` (:meth:`coefficients`). Its functions are
    numba-compiled (``@numba.njit``):

    - ``force(slip, normal, a, b)``: the friction force, N, with the sign of the slip (the
      first body is pushed by −force along the tangent, the second by +force): it must oppose
      the slip, force · slip ≥ 0;
    - ``force_gradient(slip, normal, a, b)``: its derivatives ``(∂/∂slip, ∂/∂normal)`` in
      N·s/m and 1 (for the Jacobian–vector products).

    A law with no history: the force depends on the present slip and load only. Using one
    gives every bead and exterior striker an angle and an angular velocity (moment of inertia
    2/5 m R², a solid sphere's); a law whose coefficients are all zero adds nothing (the
    frictionless model, bit for bit).
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, Option]] = {}
    force: Any = None
    force_gradient: Any = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for attr in TANGENTIAL:  # static, as ContactLaw's functions
            value = cls.__dict__.get(attr)
            if value is not None and not isinstance(value, staticmethod):
                setattr(cls, attr, staticmethod(value))

    def __init__(self, **options: Any):
        self.opts = resolve_options(self.options, options, prefix=self.name)

    def functions(self) -> tuple[Any, Any]:
        """The compiled ``(force, force_gradient)`` the kernels specialise on."""
        check_tangential_functions(self)
        return (self.force, self.force_gradient)

    def frictionless(self, coefficients: np.ndarray) -> bool:
        """Whether contacts with these coefficients ((C, 2), one row per contact) feel no
        tangential force at all, so that the crystal is built without friction and without
        turning. The base class: when every coefficient is 0; a law whose force vanishes with
        one coefficient (Coulomb's with μ) says so here."""
        return not np.any(coefficients)


class PairTangentialLaw(TangentialLaw):
    """A bead–bead tangential law."""

    def coefficients(
        self, mat_i: Material, r_i: float, mat_j: Material, r_j: float
    ) -> tuple[float, float]:
        """The contact's two coefficients ``(a, b)`` from both beads' materials and radii."""
        raise NotImplementedError


class WallTangentialLaw(TangentialLaw):
    """A bead–wall tangential law (for fixed and moving walls; a wall does not turn)."""

    def coefficients(
        self, mat_bead: Material, r_bead: float, mat_wall: Material
    ) -> tuple[float, float]:
        """The contact's two coefficients ``(a, b)`` from the bead's material and radius and
        the wall's material."""
        raise NotImplementedError


def check_tangential_functions(law) -> None:
    """Raise ValueError unless the law's force and force_gradient are numba-compiled."""
    from numba.core.dispatcher import Dispatcher

    for attr in TANGENTIAL:
        fn = getattr(law, attr, None)
        if fn is None:
            if isinstance(law, type):
                continue
            raise ValueError(f"has no {attr} function")
        if not isinstance(fn, Dispatcher):
            raise ValueError(
                f"its {attr} is {fn!r}, not a numba-compiled function: decorate it with @numba.njit"
            )
