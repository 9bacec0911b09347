"""Compiled CVODE callbacks: numba ``@cfunc`` functions with CVODE's C signatures that call a
problem's numba-compiled ``f``, ``jvp`` and event conditions with no Python in between.

A callback gets the problem's parameters through CVODE's ``user_data``: the address of a numba
StructRef (granplug's ``KernelData``, or any StructRef), turned back into the typed object by
:func:`params_at`. The parameters are therefore read at every call, not frozen into the
compiled code, and one compiled callback serves every problem whose parameters have the same
numba type. State vectors are read in place (:func:`nvector_array`): a serial ``N_Vector``'s
data pointer and length, at the offsets :mod:`granplug.ode.sundials` checks at load.

Callbacks with a fixed target can be written at module level (and so cached on disk by numba,
as granplug's kernel module does with :func:`rhs_callback` and friends); :func:`make_callbacks`
builds them in memory for any numba ``f`` and ``jvp``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numba as nb
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from . import sundials

# CVODE's callback signatures (cvode.h, cvode_ls.h); N_Vector and user data as void*
RHS_SIG = types.int32(types.float64, types.voidptr, types.voidptr, types.voidptr)
ROOT_SIG = types.int32(types.float64, types.voidptr, types.CPointer(types.float64), types.voidptr)
JTIMES_SIG = types.int32(
    types.voidptr,
    types.voidptr,
    types.float64,
    types.voidptr,
    types.voidptr,
    types.voidptr,
    types.voidptr,
)

_CONTENT, _LENGTH, _DATA = sundials.CONTENT_OFFSET, sundials.LENGTH_OFFSET, sundials.DATA_OFFSET


def _load(builder, ptr, offset: int, ty):
    """Load a value of LLVM type ``ty`` at byte ``offset`` from the i8* ``ptr``."""
    at = builder.gep(ptr, [ir.Constant(ir.IntType(64), offset)])
    return builder.load(builder.bitcast(at, ty.as_pointer()))


@intrinsic
def _nvector_parts(typingctx, nv):
    """``(data pointer, length)`` of a serial N_Vector."""
    sig = types.Tuple((types.CPointer(types.float64), types.int32))(types.voidptr)

    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        content = _load(builder, args[0], _CONTENT, i8p)
        length = _load(builder, content, _LENGTH, ir.IntType(32))
        data = _load(builder, content, _DATA, ir.DoubleType().as_pointer())
        return context.make_tuple(builder, signature.return_type, (data, length))

    return sig, codegen


@nb.njit(inline="always")
def nvector_array(nv):
    """The serial N_Vector ``nv`` as a 1-D float64 array viewing its data (no copy)."""
    data, n = _nvector_parts(nv)
    return nb.carray(data, n)


@intrinsic
def params_at(typingctx, address, typeref):
    """The StructRef of numba type ``typeref`` whose meminfo is at ``address`` (a void*),
    borrowed: its reference count is raised for the compiled code's own release at the end."""
    if not isinstance(typeref, types.TypeRef) or not isinstance(
        typeref.instance_type, types.StructRef
    ):
        return None
    ty = typeref.instance_type

    def codegen(context, builder, signature, args):
        st = cgutils.create_struct_proxy(ty)(context, builder)
        st.meminfo = builder.bitcast(args[0], st.meminfo.type)
        value = st._getvalue()
        context.nrt.incref(builder, ty, value)
        return value

    return ty(address, typeref), codegen


@intrinsic
def _meminfo_address(typingctx, s):
    if not isinstance(s, types.StructRef):
        return None

    def codegen(context, builder, signature, args):
        st = cgutils.create_struct_proxy(s)(context, builder, value=args[0])
        return builder.ptrtoint(st.meminfo, ir.IntType(64))

    return types.int64(s), codegen


@nb.njit(cache=True)
def structref_address(s):
    """The address CVODE passes back as user data for the StructRef ``s`` (its meminfo). The
    caller keeps ``s`` alive for as long as CVODE may call back."""
    return _meminfo_address(s)


@intrinsic
def _call_cvode(typingctx, fn, mem, tout, yout, tret, itask):
    """``CVode(mem, tout, yout, tret, itask)`` through the function pointer ``fn``, every
    pointer passed as an integer address: nothing is frozen into the compiled code, so a
    function calling this can be cached on disk."""
    if not all(isinstance(a, types.Integer) for a in (fn, mem, yout, tret, itask)):
        return None
    sig = types.int32(fn, mem, tout, yout, tret, itask)

    def codegen(context, builder, signature, args):
        i8p, f64 = ir.IntType(8).as_pointer(), ir.DoubleType()
        fnty = ir.FunctionType(ir.IntType(32), [i8p, f64, i8p, f64.as_pointer(), ir.IntType(32)])
        call = builder.inttoptr(args[0], fnty.as_pointer())
        t = context.cast(builder, args[2], signature.args[2], types.float64)
        return builder.call(
            call,
            [
                builder.inttoptr(args[1], i8p),
                t,
                builder.inttoptr(args[3], i8p),
                builder.inttoptr(args[4], f64.as_pointer()),
                builder.trunc(args[5], ir.IntType(32)),
            ],
        )

    return sig, codegen


@nb.njit(cache=True, nogil=True)
def sample_batch(cvode, mem, yv, y, times, start, stop, tret, out_t, out_u):
    """Call CVode (at address ``cvode``, on CVODE memory ``mem`` whose output vector ``yv``
    views ``y``) for each output time ``times[start:stop]`` (s), writing each sample's time
    into ``out_t`` and state into the rows of ``out_u`` from row 0. Returns ``(k, flag)``:
    the samples written and CVODE's last return flag (1 if the last sample was at the stop
    time); the batch ends early at an event (CV_ROOT_RETURN, 2) or a failure (< 0),
    ``tret[0]`` then holding the time reached."""
    k = 0
    last = 0
    addr = tret.ctypes.data
    for i in range(start, stop):
        last = _call_cvode(cvode, mem, times[i], yv, addr, 1)  # CV_NORMAL
        if last < 0 or last == 2:
            return k, last
        out_t[k] = tret[0]
        out_u[k, :] = y
        k += 1
    return k, last


class Callbacks(NamedTuple):
    """Compiled CVODE callbacks of one kind of problem: ``rhs`` (CVRhsFn), ``jtimes``
    (CVLsJacTimesVecFn) or None, ``roots`` (CVRootFn) or None; each a numba cfunc (its C
    address is ``.address``). ``params_type`` is the numba type of the parameters they read
    from user data."""

    rhs: Any
    jtimes: Any = None
    roots: Any = None
    params_type: Any = None

    def __reduce__(self):
        # compiled callbacks do not travel to another process (a Dask worker): they unpickle
        # as None, and the stepper there compiles its own from the problem's numba functions
        return _nothing, ()


@nb.cfunc(JTIMES_SIG, nopython=True, cache=True)
def zero_jtimes(v, jv, t, y, fy, ud, tmp):
    """J·v = 0: Newton's method with this product is the functional iteration, but CVODE then
    re-estimates the convergence rate at every step (no linear-solver setup), iterating about
    twice per step where the fixed-point solver often stops after one."""
    out = nvector_array(jv)
    for a in range(out.shape[0]):
        out[a] = 0.0
    return 0


class Condition(NamedTuple):
    """The compiled form of an event condition: ``cfunc`` with CVODE's root signature
    (CVRootFn) filling the same values as the callback's Python ``condition``, from
    parameters of numba type ``params_type`` in user data."""

    cfunc: Any
    params_type: Any

    def __reduce__(self):
        return _nothing, ()  # as Callbacks: the Python condition serves after unpickling


def _nothing() -> None:
    return None


_MADE: dict[tuple, Callbacks] = {}


def make_callbacks(f, jvp, params_type) -> Callbacks:
    """CVODE callbacks calling numba functions ``f(t, y, dy, p)`` and (if given)
    ``jvp(t, y, fy, v, jv, p)`` with ``p`` of numba type ``params_type`` (a StructRef),
    compiled in memory once per process per (f, jvp, type)."""
    key = (f, jvp, params_type)
    if key in _MADE:
        return _MADE[key]
    ptype = params_type  # a numba type as a global: typed TypeRef(ptype) in the cfunc

    @nb.cfunc(RHS_SIG, nopython=True)
    def rhs(t, y, ydot, ud):
        f(t, nvector_array(y), nvector_array(ydot), params_at(ud, ptype))
        return 0

    jtimes = None
    if jvp is not None:

        @nb.cfunc(JTIMES_SIG, nopython=True)
        def jtimes(v, jv, t, y, fy, ud, tmp):
            jvp(
                t,
                nvector_array(y),
                nvector_array(fy),
                nvector_array(v),
                nvector_array(jv),
                params_at(ud, ptype),
            )
            return 0

    _MADE[key] = Callbacks(rhs, jtimes, None, params_type)
    return _MADE[key]
