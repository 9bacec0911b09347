"""A user's parameters of any numba type in CVODE's user data, so that a numba-compiled
``f(t, u, du, p)`` (and ``jvp``, and numba-compiled event conditions) run as compiled CVODE
callbacks with no Python in between, as granplug's own kernels do.

The compiled callbacks of :mod:`granplug.ode.native` read their parameters from a numba
StructRef whose address is CVODE's user data. A problem whose ``p`` is not a StructRef (a
number, None, an array, a tuple of arrays and numbers) has it *boxed* here: :func:`box` puts
``p`` into a :class:`Box`, a StructRef with a field ``p`` of ``p``'s numba type (arrays are
shared, not copied, so an event's ``integrator.p[k] = ...`` is seen by the next call) and a
field ``failure``, where a callback that raised writes what it was called with. The callbacks
(:func:`callbacks`) unbox ``p`` at each call and hand it to the user's functions; they are
compiled in memory, once per process per functions and numba type of ``p`` (the functions
are the user's, which no disk cache can key on); the box's constructor is cached on disk.

A compiled callback cannot carry a Python exception back through CVODE: one that raises
returns -1 (CVODE stops with a failure) after writing in ``failure`` which function raised,
at what ``t`` and state. :func:`replay` calls that function again from Python with the same
arguments, which raises the exception itself for the caller, as the Python callbacks do.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
from numba import types
from numba.core.extending import overload
from numba.experimental import structref

from . import native
from .native import JTIMES_SIG, RHS_SIG, ROOT_SIG, nvector_array, params_at

# failure[0]: which function raised (0: none yet)
RHS, JVP, ROOTS = 1.0, 2.0, 3.0


@structref.register
class BoxType(types.StructRef):
    """The numba type of a :class:`Box`: fields ``p`` (the parameters' own type) and
    ``failure`` (a float64 array)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(ty)) for name, ty in fields)


class Box(structref.StructRefProxy):
    """A problem's parameters ``p`` for compiled callbacks (made by :func:`box`)."""

    @property
    def p(self):
        return _get_p(self)


structref.define_boxing(BoxType, Box)


@nb.njit(cache=True)
def _get_p(b):
    return b.p


def _new_box(p, failure):
    raise NotImplementedError  # compiled only (the overload below)


@overload(_new_box)
def _new_box_impl(p, failure):
    ty = BoxType([("p", p), ("failure", failure)])

    def impl(p, failure):
        b = structref.new(ty)
        b.p = p
        b.failure = failure
        return b

    return impl


@nb.njit(cache=True)
def _make_box(p, failure):
    return _new_box(p, failure)


def numba_type(p: Any):
    """The numba type of ``p`` if compiled callbacks can take it boxed: a number or a bool,
    None, an array of numbers or bools (any shape and layout), or a tuple of those (nested
    tuples too); else None (the problem then runs through Python callbacks)."""
    try:
        ty = nb.typeof(p)
    except (ValueError, TypeError):
        return None
    return ty if _allowed(ty) else None


def _allowed(ty) -> bool:
    if isinstance(ty, types.Number | types.Boolean | types.NoneType):
        return True
    if isinstance(ty, types.Array):
        return isinstance(ty.dtype, types.Number | types.Boolean)
    if isinstance(ty, types.BaseTuple):
        return all(_allowed(t) for t in ty.types)
    return False


def box(p: Any, failure: np.ndarray) -> Box:
    """``p`` boxed for compiled callbacks (``p`` must have a :func:`numba_type`; arrays in
    it are shared with the box, not copied), with ``failure`` (2 + 2n float64 zeros for a
    state of n values) where a callback that raises writes what it was called with."""
    return _make_box(p, failure)


_MADE: dict[tuple, native.Callbacks] = {}


def callbacks(f, jvp, conditions, box_type) -> native.Callbacks:
    """CVODE callbacks calling the numba functions ``f(t, y, dy, p)``, ``jvp(t, y, fy, v,
    jv, p)`` (if given) and the event ``conditions`` (if given: ``((condition, width,
    vector), ...)``, each ``condition(t, u, p) -> value`` filling one component, or, if
    ``vector``, ``condition(out, t, u, p)`` filling ``width``), with ``p`` unboxed from a
    :class:`Box` of numba type ``box_type`` in user data. Compiled in memory once per
    process per functions and type (about 0.1-0.3 s each)."""
    key = (f, jvp, conditions, box_type)
    if key in _MADE:
        return _MADE[key]
    bt = box_type  # a numba type as a global: typed TypeRef(bt) in the cfuncs

    # A failure is written after the try block, not in its handler: the same code, but
    # numba compiles it in about half the time.
    @nb.cfunc(RHS_SIG, nopython=True)
    def rhs(t, y, ydot, ud):
        b = params_at(ud, bt)
        u = nvector_array(y)
        ok = True
        try:
            f(t, u, nvector_array(ydot), b.p)
        except Exception:  # noqa: BLE001 - replayed from Python after CVode returns
            ok = False
        if ok:
            return 0
        out = b.failure
        out[0], out[1] = RHS, t
        for a in range(u.shape[0]):
            out[2 + a] = u[a]
        return -1

    jtimes = None
    if jvp is not None:

        @nb.cfunc(JTIMES_SIG, nopython=True)
        def jtimes(v, jv, t, y, fy, ud, tmp):
            b = params_at(ud, bt)
            u, w = nvector_array(y), nvector_array(v)
            ok = True
            try:
                jvp(t, u, nvector_array(fy), w, nvector_array(jv), b.p)
            except Exception:  # noqa: BLE001
                ok = False
            if ok:
                return 0
            out = b.failure
            out[0], out[1] = JVP, t
            n = u.shape[0]
            for a in range(n):
                out[2 + a] = u[a]
                out[2 + n + a] = w[a]
            return -1

    roots = _roots(conditions, bt) if conditions else None
    _MADE[key] = native.Callbacks(rhs, jtimes, roots, box_type)
    return _MADE[key]


def _roots(conditions, bt):
    """A CVODE root function filling each condition's components in turn. Its body has one
    line per condition (a condition is a numba function, called by name), so it is written
    out as source and compiled."""
    names: dict[str, Any] = {
        "nb": nb,
        "params_at": params_at,
        "nvector_array": nvector_array,
        "ROOTS": ROOTS,
        "bt": bt,
    }
    lines, start = [], 0
    for k, (cond, width, vector) in enumerate(conditions):
        names[f"c{k}"] = cond
        if vector:
            lines.append(f"        c{k}(g[{start}:{start + width}], t, u, b.p)")
        else:
            lines.append(f"        g[{start}] = c{k}(t, u, b.p)")
        start += width
    source = "\n".join(
        [
            "def roots(t, y, gout, ud):",
            "    b = params_at(ud, bt)",
            "    u = nvector_array(y)",
            f"    g = nb.carray(gout, {start})",
            "    ok = True",
            "    try:",
            *lines,
            "    except Exception:",
            "        ok = False",
            "    if ok:",
            "        return 0",
            "    out = b.failure",
            "    out[0], out[1] = ROOTS, t",
            "    for a in range(u.shape[0]):",
            "        out[2 + a] = u[a]",
            "    return -1",
        ]
    )
    exec(compile(source, "<granplug.ode.boxed roots>", "exec"), names)  # noqa: S102
    return nb.cfunc(ROOT_SIG, nopython=True)(names["roots"])


def replay(failure: np.ndarray, p: Any, f, jvp, g, m: int) -> None:
    """If a compiled callback raised (``failure`` is its box's), call the function that
    raised again from Python with what it was given (``f``, ``jvp`` or the event function
    ``g(t, u, out, p)`` of ``m`` components, ``p`` the Python parameters), which raises its
    exception here; a RuntimeError if it does not raise again. Nothing if none raised."""
    which = failure[0]
    if which == 0:
        return
    failure[0] = 0.0
    n = (failure.shape[0] - 2) // 2
    t, y, v = float(failure[1]), failure[2 : 2 + n].copy(), failure[2 + n :].copy()
    name = {RHS: "f", JVP: "jvp", ROOTS: "event condition"}[which]
    if which == RHS:
        f(t, y, np.zeros(n), p)
    elif which == JVP:
        fy = np.zeros(n)
        f(t, y, fy, p)
        jvp(t, y, fy, v, np.zeros(n), p)
    else:
        g(t, y, np.zeros(m), p)
    raise RuntimeError(
        f"the compiled {name} raised an exception at t = {t!r}, which calling it again from "
        "Python with the same arguments did not"
    )
