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

import threading
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from . import sundials

if nb.config.DISABLE_JIT:  # the callbacks below are compiled as the module is imported
    raise ImportError(
        "granplug cannot run with NUMBA_DISABLE_JIT set: CVODE's callbacks, the force kernels "
        "and the contact laws are numba-compiled code, none of which runs uncompiled; unset "
        "NUMBA_DISABLE_JIT"
    )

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
    """``(data pointer, length)`` of a serial N_Vector, the data pointer from the vector's
    own ``nvgetarraypointer`` operation (a fused vector, :mod:`granplug.ode.nvector`, runs
    its queued operations there first)."""
    sig = types.Tuple((types.CPointer(types.float64), types.int32))(types.voidptr)

    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        content = _load(builder, args[0], _CONTENT, i8p)
        length = _load(builder, content, _LENGTH, ir.IntType(32))
        data = builder.bitcast(_get_array(builder, args[0]), ir.DoubleType().as_pointer())
        return context.make_tuple(builder, signature.return_type, (data, length))

    return sig, codegen


def _get_array(builder, nv):
    """``nv->ops->nvgetarraypointer(nv)`` (an i8*)."""
    i8p = ir.IntType(8).as_pointer()
    ops = _load(builder, nv, sundials.OPS_OFFSET, i8p)
    fnty = ir.FunctionType(i8p, [i8p])
    fn = _load(builder, ops, 8 * sundials.GETARRAY_SLOT, fnty.as_pointer())
    return builder.call(fn, [nv])


@intrinsic
def _sync_vector(typingctx, nv):
    if not isinstance(nv, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        _get_array(builder, builder.inttoptr(args[0], ir.IntType(8).as_pointer()))
        return context.get_dummy_value()

    return types.none(nv), codegen


@nb.njit(inline="always")
def sync(nv):
    """Let the N_Vector at address ``nv`` (an integer) run any operations it has queued
    (:mod:`granplug.ode.nvector`; nothing for a serial vector): call it before reading its
    data, or the data of any vector of the same CVODE, outside CVODE."""
    _sync_vector(nv)


@nb.njit(inline="always")
def nvector_array(nv):
    """The serial N_Vector ``nv`` as a 1-D float64 array viewing its data (no copy)."""
    data, n = _nvector_parts(nv)
    return nb.carray(data, n)


@intrinsic
def params_at(typingctx, address, typeref):
    """The StructRef of numba type ``typeref`` whose meminfo is at ``address`` (a void*, or
    the same address as an integer: :func:`structref_address`), borrowed: its reference count
    is raised for the compiled code's own release at the end."""
    if not isinstance(typeref, types.TypeRef) or not isinstance(
        typeref.instance_type, types.StructRef
    ):
        return None
    ty = typeref.instance_type
    as_integer = isinstance(address, types.Integer)

    def codegen(context, builder, signature, args):
        st = cgutils.create_struct_proxy(ty)(context, builder)
        cast = builder.inttoptr if as_integer else builder.bitcast
        st.meminfo = cast(args[0], st.meminfo.type)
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
        sync(yv)
        if last < 0 or last == 2:
            return k, last
        out_t[k] = tret[0]
        out_u[k, :] = y
        k += 1
    return k, last


@intrinsic
def _call_dky(typingctx, fn, mem, t, k, dky):
    """``CVodeGetDky(mem, t, k, dky)`` through the function pointer ``fn`` (addresses as
    integers, as :func:`_call_cvode`)."""
    if not all(isinstance(a, types.Integer) for a in (fn, mem, k, dky)):
        return None
    sig = types.int32(fn, mem, t, k, dky)

    def codegen(context, builder, signature, args):
        i8p, f64, i32 = ir.IntType(8).as_pointer(), ir.DoubleType(), ir.IntType(32)
        fnty = ir.FunctionType(i32, [i8p, f64, i32, i8p])
        call = builder.inttoptr(args[0], fnty.as_pointer())
        t = context.cast(builder, args[2], signature.args[2], types.float64)
        return builder.call(
            call,
            [
                builder.inttoptr(args[1], i8p),
                t,
                builder.trunc(args[3], i32),
                builder.inttoptr(args[4], i8p),
            ],
        )

    return sig, codegen


@intrinsic
def _call_get(typingctx, fn, mem, out):
    """``fn(mem, out)`` for CVODE's getters of one number (``CVodeGetLastStep``,
    ``CVodeGetLastOrder``, ``CVodeGetCurrentTime``), ``out`` the address written."""
    if not all(isinstance(a, types.Integer) for a in (fn, mem, out)):
        return None
    sig = types.int32(fn, mem, out)

    def codegen(context, builder, signature, args):
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [i8p, i8p])
        call = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(call, [builder.inttoptr(args[1], i8p), builder.inttoptr(args[2], i8p)])

    return sig, codegen


GROW = 100  # dense_batch's flag: the history is full, grow it and call again
_MAX_ROWS = 13  # a step's polynomial has at most 13 coefficients (Adams order 12)


@nb.njit(cache=True, nogil=True)
def dense_batch(fns, mem, yv, y, zv, z, times, start, stop, tret, out_t, out_u, state, hist):
    """As :func:`sample_batch`, but CVODE takes one step at a time (CV_ONE_STEP) and each
    step's interpolating polynomial is kept: after a step to ``tn`` of size ``h`` and order
    ``q``, its coefficients ``c_j = h^j / j! · y^(j)(tn)`` (j = 0..q, from CVodeGetDky at
    ``tn``; ``zv`` is an N_Vector viewing the scratch ``z``) go into the history. A sample
    at a time the last step covers is CVODE's interpolant there, as CV_NORMAL gives it, so
    the steps and samples are those of :func:`sample_batch`.

    ``fns`` holds the addresses of CVode, CVodeGetDky, CVodeGetLastStep, CVodeGetLastOrder
    and CVodeGetCurrentTime. ``state`` is [the time up to which the last step may be
    interpolated, whether there is one, the last step's tn]. ``hist`` is (t_end, h, q,
    offset, coefficients, counts): counts = [steps kept, coefficient rows used]. Returns
    ``(k, flag)`` as :func:`sample_batch`, flag :data:`GROW` when the history has no room for
    another step (nothing is lost: grow it and call again)."""
    cvode, dky, get_h, get_q, get_t = fns[0], fns[1], fns[2], fns[3], fns[4]
    h_end, h_h, h_q, h_off, h_z, counts = hist
    scratch = np.zeros(2)
    order = np.zeros(1, dtype=np.int32)
    k = 0
    i = start
    tstop_hit = False
    addr = tret.ctypes.data
    while i < stop:
        if state[1] > 0 and times[i] <= state[0]:
            flag = _call_dky(dky, mem, times[i], 0, yv)
            sync(yv)
            if flag < 0:
                return k, flag
            out_t[k] = times[i]
            out_u[k, :] = y
            tret[0] = times[i]
            k += 1
            i += 1
            continue
        if counts[0] >= h_end.shape[0] or counts[1] + _MAX_ROWS > h_z.shape[0]:
            return k, GROW
        flag = _call_cvode(cvode, mem, times[i], yv, addr, 2)  # CV_ONE_STEP
        sync(yv)
        if flag < 0:
            return k, flag
        _call_get(get_t, mem, scratch.ctypes.data)
        tn = scratch[0]
        if state[1] == 0 or tn > state[2]:  # a new step (not the rest of one after a root)
            _call_get(get_h, mem, scratch.ctypes.data + 8)
            _call_get(get_q, mem, order.ctypes.data)
            h, q = scratch[1], order[0]
            s, r = counts[0], counts[1]
            h_end[s], h_h[s], h_q[s], h_off[s] = tn, h, q, r
            scale = 1.0
            for j in range(q + 1):
                if j > 0:
                    scale *= h / j
                err = _call_dky(dky, mem, tn, j, zv)
                if err < 0:
                    return k, err
                for a in range(z.shape[0]):
                    h_z[r + j, a] = scale * z[a]
            counts[0] = s + 1
            counts[1] = r + q + 1
            state[2] = tn
        state[0] = tret[0]  # the step's end, or the root or stop time CVODE returned at
        state[1] = 1.0
        if flag == 1:  # CV_TSTOP_RETURN
            tstop_hit = True
        elif flag == 2:  # CV_ROOT_RETURN: y holds the state at the root
            return k, flag
    return k, 1 if tstop_hit else 0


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


class LazyCfunc:
    """A numba cfunc of signature ``sig`` over the module-level function ``fn``, compiled (or
    loaded from numba's disk cache, with ``cache``) when first used: its ``address`` or any
    other attribute of numba's cfunc. A kernel set's J·v callback is one: only CVODE's Newton
    iteration with the analytic product calls it, and compiling it with the set cost every
    new set of laws about 2 s for nothing under the default Adams method."""

    def __init__(self, sig: Any, fn: Any, cache: bool = False):
        self.sig, self.fn, self.cache = sig, fn, cache
        self._compiled = None
        self._lock = threading.Lock()

    @property
    def compiled(self):
        """The numba cfunc itself (compiled on the first call)."""
        with self._lock:
            if self._compiled is None:
                self._compiled = nb.cfunc(self.sig, cache=self.cache)(self.fn)
        return self._compiled

    @property
    def address(self) -> int:
        return self.compiled.address

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self.compiled, name)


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
    parameters of numba type ``params_type`` in user data; ``g``, optionally, the same
    conditions as a numba function ``g(t, u, out, p)`` for the integrators that locate events
    on their own interpolant (:mod:`granplug.ode.rk`)."""

    cfunc: Any
    params_type: Any
    g: Any = None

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
