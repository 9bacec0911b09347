"""A serial ``N_Vector`` that fuses CVODE's element-wise vector operations: the "fused" vector.

On a large state CVODE's step is memory-bound: at order 4 its prediction alone
(``cvPredict``) makes ten in-place linear sums over the Nordsieck array, each streaming three
state-sized vectors through memory, and the serial vector runs every operation as one pass of
its own. This vector is SUNDIALS' serial vector with another operations table, compiled here
(numba ``@cfunc`` functions, disk-cached; nothing of SUNDIALS is changed and no C is
compiled):

- the element-wise operations with no result (``N_VLinearSum``, ``N_VConst``, ``N_VScale``,
  ``N_VProd``, ``N_VDiv``, ``N_VAbs``, ``N_VInv``, ``N_VAddConst``, ``N_VCompare``) are not run
  when called but *queued*: their coefficients and the data pointers of their vectors;
- every other operation first *flushes* the queue, then calls the serial vector's own
  function. The flush runs the queued operations one block of :data:`BLOCK` elements at a
  time (every queued operation on that block, in order, then the next block), so each vector
  crosses the memory bus once per flush instead of once per operation. The reductions CVODE
  calls at each step (``N_VWrmsNorm``, ``N_VMin``, ``N_VMaxNorm``, ``N_VDotProd``) are
  computed block by block inside the flush, on data still in cache, and such a flush is
  partial: it runs only the queued operations the reduction depends on (and those that must
  precede them), leaving the rest queued to join the next flush (:func:`_run`).

The numbers are those of the serial vector, bit for bit: each element of each operation is
computed by the same floating-point expression as the serial function would use for the same
arguments (its special cases included: ``c·(x + y)`` when both coefficients are equal, and
so on), operations on different elements are independent, and each reduction accumulates in
the serial function's order (element 0 first, one accumulator). ``tests/test_nvector.py``
checks whole trajectories against the serial vector with ``assert_array_equal``.

Everything outside the operations that reads a vector's data must flush first:
:func:`granplug.ode.native.nvector_array` (the compiled RHS, J·v and root callbacks) and
:func:`granplug.ode.native.sync` (the compiled sample loops) get the data pointer through
the vector's ``nvgetarraypointer`` operation, which flushes; the stepper calls
``N_VGetArrayPointer`` on its state vector after every CVODE call that may leave operations
queued.

Where the queue is: every vector made from a template (CVODE clones its work vectors from
the state vector given to ``CVodeInit``; the serial clone copies the operations table) gets
an extended content, the serial content followed by the address of the stepper's queue
(:data:`QUEUE_OFFSET`): the clone operation reallocates the serial content to add it. One
queue per stepper, so steppers on different threads never share one. The operations table's
slots are found by matching the serial vector's own table against the serial functions'
addresses (not by position), and a table holding any function not known here is refused
(:class:`sundials.SundialsError`): an operation not forwarded could read data with
operations still queued.

An operation finds the queue through the vector SUNDIALS dispatches it on (the output of an
element-wise operation, the first vector of most reductions, the second of a dot product):
that vector is always one of these. With SUNDIALS' fallbacks for vector-array operations
(fused operations are off, as on the serial vector) the operation of the array's first
vector is applied to each of its vectors: every vector of such an array must be one of these
too, as it is in CVODE (its arrays are its own clones: the Nordsieck array, SPGMR's basis).
A vector of another kind may be read or written by an operation dispatched on one of these
(``CVodeSVtolerances`` reads the tolerances' serial vector); one of these may be read by an
operation dispatched on another kind only with nothing queued, which is why the stepper
flushes after every CVODE call (``CVodeGetDky`` into a serial vector is such a read).
"""

from __future__ import annotations

import ctypes
import math
from ctypes import POINTER, c_double, c_void_p

import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from . import sundials

BLOCK = 64  # elements per block of a flush: 512 bytes of each vector, all in L1 (measured)
CAPACITY = 64  # operations queued before a flush is forced

# --- the queue: one int64 buffer ----------------------------------------------------------
# header words
COUNT, CAP, LENGTH, BLOCKW, N_FLUSH, N_QUEUED, N_FUSED_RED, N_KEPT = range(8)
FN = 8  # serial functions' addresses from here, indexed by the F_* ids below
(
    F_CLONE,
    F_CLONEEMPTY,
    F_DESTROY,
    F_GETARRAY,
    F_SETARRAY,
    F_LINEARSUM,
    F_CONST,
    F_PROD,
    F_DIV,
    F_SCALE,
    F_ABS,
    F_INV,
    F_ADDCONST,
    F_DOTPROD,
    F_MAXNORM,
    F_WRMSNORM,
    F_WRMSNORMMASK,
    F_MIN,
    F_WL2NORM,
    F_L1NORM,
    F_COMPARE,
    F_INVTEST,
    F_CONSTRMASK,
    F_MINQUOTIENT,
    F_WSQRSUMLOCAL,
    F_WSQRSUMMASKLOCAL,
    F_DOTPRODMULTI,
    F_BUFSIZE,
    F_BUFPACK,
    F_BUFUNPACK,
    F_PRINT,
    F_PRINTFILE,
    F_REALLOC,
    F_RUN,
) = range(34)
N_FN = 34
ENTRIES = FN + N_FN + 6  # 48: entries from here, ENTRY words each
ENTRY = 4  # code, x, y, z (data addresses); two coefficients each in the float64 part


def _buffer_words(capacity: int) -> int:
    # header, entries, coefficients (2 per entry, float64), then the scratch of a partial
    # flush: a flag per entry, the vectors read (at most 2 per entry + 2) and written
    return ENTRIES + ENTRY * capacity + 2 * capacity + 4 * capacity + 2


# operation codes of queued entries
OP_LIN, OP_SSUM, OP_SDIFF, OP_CONST, OP_PROD, OP_DIV, OP_SCALE = 1, 2, 3, 4, 5, 6, 7
OP_ABS, OP_INV, OP_ADDC, OP_CMP = 8, 9, 10, 11
# reductions computed in a flush
RED_NONE, RED_WRMS, RED_MIN, RED_MAXNORM, RED_DOT = 0, 1, 2, 3, 4

_DATA = sundials.DATA_OFFSET
QUEUE_OFFSET = sundials.DATA_OFFSET + 8  # the queue's address, after the serial content
CONTENT_SIZE = QUEUE_OFFSET + 8


# --- low-level helpers (intrinsics) -------------------------------------------------------
@intrinsic
def _addr(typingctx, p):
    """A pointer as an int64."""
    if not isinstance(p, (types.RawPointer, types.CPointer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.ptrtoint(args[0], ir.IntType(64))

    return types.int64(p), codegen


@intrinsic
def _voidptr(typingctx, a):
    if not isinstance(a, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], ir.IntType(8).as_pointer())

    return types.voidptr(a), codegen


@intrinsic
def _f64ptr(typingctx, a):
    if not isinstance(a, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], ir.DoubleType().as_pointer())

    return types.CPointer(types.float64)(a), codegen


@intrinsic
def _i64ptr(typingctx, a):
    if not isinstance(a, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], ir.IntType(64).as_pointer())

    return types.CPointer(types.int64)(a), codegen


@intrinsic
def _load_i64(typingctx, a):
    """The int64 at address ``a``."""
    if not isinstance(a, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(64).as_pointer()))

    return types.int64(a), codegen


@intrinsic
def _load_i32(typingctx, a):
    if not isinstance(a, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        return builder.load(builder.inttoptr(args[0], ir.IntType(32).as_pointer()))

    return types.int32(a), codegen


@intrinsic
def _store_i64(typingctx, a, value):
    if not isinstance(a, types.Integer) or not isinstance(value, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        v = context.cast(builder, args[1], sig.args[1], types.int64)
        builder.store(v, builder.inttoptr(args[0], ir.IntType(64).as_pointer()))
        return context.get_dummy_value()

    return types.none(a, value), codegen


def _make_caller(restype):
    """An intrinsic ``call(fn, args)`` calling the C function at address ``fn`` with the
    values of the tuple ``args`` (their numba types give the C types) and returning
    ``restype`` (None: void)."""

    @intrinsic
    def call(typingctx, fn, args):
        if not isinstance(fn, types.Integer) or not isinstance(args, types.BaseTuple):
            return None
        ret = types.none if restype is None else restype
        sig = ret(fn, args)

        def codegen(context, builder, signature, cargs):
            argtys = list(signature.args[1])
            llargs = [context.get_value_type(t) for t in argtys]
            llret = ir.VoidType() if restype is None else context.get_value_type(restype)
            fnty = ir.FunctionType(llret, llargs)
            fptr = builder.inttoptr(cargs[0], fnty.as_pointer())
            values = [builder.extract_value(cargs[1], k) for k in range(len(argtys))]
            out = builder.call(fptr, values)
            return context.get_dummy_value() if restype is None else out

        return sig, codegen

    return call


_call_v = _make_caller(None)
_call_d = _make_caller(types.float64)
_call_i = _make_caller(types.int32)
_call_p = _make_caller(types.voidptr)


@nb.njit(inline="always")
def _content(v):
    return _load_i64(_addr(v))  # N_Vector -> content (offset 0)


@nb.njit(inline="always")
def _data(v):
    return _load_i64(_content(v) + _DATA)


@nb.njit(inline="always")
def _len(v):
    return _load_i32(_content(v))  # serial content: sunindextype length first


# --- the flush ----------------------------------------------------------------------------
@nb.njit(inline="always")
def _view(address, lo, m):
    return nb.carray(_f64ptr(address + 8 * lo), m)


@nb.njit(inline="always")
def _apply(code, a, b, px, py, pz, lo, m):
    """One queued operation on elements lo .. lo + m - 1. In-place forms (z the same vector
    as x or y) have loops of their own: with the output also an input the compiler cannot
    vectorise a loop over three pointers, over two it can."""
    z = _view(pz, lo, m)
    if code == OP_CONST:
        for i in range(m):
            z[i] = a
        return
    if code == OP_LIN:
        if px == pz and py != pz:
            y = _view(py, lo, m)
            for i in range(m):
                z[i] = (a * z[i]) + (b * y[i])
        elif py == pz and px != pz:
            x = _view(px, lo, m)
            for i in range(m):
                z[i] = (a * x[i]) + (b * z[i])
        else:
            x, y = _view(px, lo, m), _view(py, lo, m)
            for i in range(m):
                z[i] = (a * x[i]) + (b * y[i])
        return
    if code == OP_SCALE:
        if px == pz:
            for i in range(m):
                z[i] = a * z[i]
        else:
            x = _view(px, lo, m)
            for i in range(m):
                z[i] = a * x[i]
        return
    x = _view(px, lo, m)
    if code == OP_SSUM:
        y = _view(py, lo, m)
        for i in range(m):
            z[i] = a * (x[i] + y[i])
    elif code == OP_SDIFF:
        y = _view(py, lo, m)
        for i in range(m):
            z[i] = a * (x[i] - y[i])
    elif code == OP_PROD:
        y = _view(py, lo, m)
        for i in range(m):
            z[i] = x[i] * y[i]
    elif code == OP_DIV:
        y = _view(py, lo, m)
        for i in range(m):
            z[i] = x[i] / y[i]
    elif code == OP_ABS:
        for i in range(m):
            z[i] = abs(x[i])
    elif code == OP_INV:
        for i in range(m):
            z[i] = 1.0 / x[i]
    elif code == OP_ADDC:
        for i in range(m):
            z[i] = x[i] + a
    elif code == OP_CMP:
        for i in range(m):
            z[i] = 1.0 if abs(x[i]) >= a else 0.0


@nb.njit(inline="always")
def _member(values, count, v):
    for i in range(count):
        if values[i] == v:
            return True
    return False


@nb.njit(cache=True, nogil=True)
def _run(qaddr, red, ra, rb):
    """Run the queued operations of the queue at ``qaddr`` block by block; with a reduction
    ``red`` (RED_*) of the vectors' data at addresses ``ra``, ``rb`` computed on each block
    after its operations, and returned (else 0.0).

    Without a reduction every queued operation runs and the queue is emptied. With one, only
    the operations the reduction must see run (partial flush): those writing what it reads,
    and, going back from the last, every earlier operation in conflict with one that runs
    (writing what it reads or writes, or reading what it writes). The others stay queued in
    their order, to run with what comes next: none of them conflicts with a later one that
    ran, so every operation sees the values it would have seen in the original order."""
    head = nb.carray(_i64ptr(qaddr), ENTRIES)
    count, cap, n, block = head[COUNT], head[CAP], head[LENGTH], head[BLOCKW]
    ent = nb.carray(_i64ptr(qaddr + 8 * ENTRIES), ENTRY * cap)
    coef = nb.carray(_f64ptr(qaddr + 8 * (ENTRIES + ENTRY * cap)), 2 * cap)
    scratch = nb.carray(_i64ptr(qaddr + 8 * (ENTRIES + ENTRY * cap + 2 * cap)), 4 * cap + 2)
    flags = scratch[:cap]
    reads = scratch[cap : 3 * cap + 2]
    writes = scratch[3 * cap + 2 :]
    if red == RED_NONE:
        for e in range(count):
            flags[e] = 1
    else:
        nr, nw = 1, 0
        reads[0] = ra
        if rb != 0:
            reads[1] = rb
            nr = 2
        for e in range(count - 1, -1, -1):
            k = ENTRY * e
            px, py, pz = ent[k + 1], ent[k + 2], ent[k + 3]
            need = (
                _member(reads, nr, pz)
                or _member(writes, nw, pz)
                or (px != 0 and _member(writes, nw, px))
                or (py != 0 and _member(writes, nw, py))
            )
            flags[e] = 1 if need else 0
            if need:
                if px != 0:
                    reads[nr] = px
                    nr += 1
                if py != 0:
                    reads[nr] = py
                    nr += 1
                writes[nw] = pz
                nw += 1
    acc = 0.0
    if red == RED_MIN:
        acc = nb.carray(_f64ptr(ra), n)[0]
    for lo in range(0, n, block):
        hi = min(lo + block, n)
        m = hi - lo
        for e in range(count):
            if flags[e] == 0:
                continue
            k = ENTRY * e
            _apply(ent[k], coef[2 * e], coef[2 * e + 1], ent[k + 1], ent[k + 2], ent[k + 3], lo, m)
        if red == RED_WRMS:
            xa, wa = _view(ra, lo, m), _view(rb, lo, m)
            for i in range(m):
                p = xa[i] * wa[i]
                acc += p * p
        elif red == RED_DOT:
            xa, wa = _view(ra, lo, m), _view(rb, lo, m)
            for i in range(m):
                acc += xa[i] * wa[i]
        elif red == RED_MIN:
            xa = _view(ra, lo, m)
            for i in range(1 if lo == 0 else 0, m):
                if xa[i] < acc:
                    acc = xa[i]
        elif red == RED_MAXNORM:
            xa = _view(ra, lo, m)
            for i in range(m):
                if abs(xa[i]) > acc:
                    acc = abs(xa[i])
    kept = 0
    for e in range(count):
        if flags[e] == 0:
            if kept != e:
                for w in range(ENTRY):
                    ent[ENTRY * kept + w] = ent[ENTRY * e + w]
                coef[2 * kept] = coef[2 * e]
                coef[2 * kept + 1] = coef[2 * e + 1]
            kept += 1
    head[COUNT] = kept
    head[N_KEPT] += kept
    head[N_FLUSH] += 1
    if red == RED_WRMS:
        acc = math.sqrt(acc / n)
    return acc


vp, f64, i32, i64 = types.voidptr, types.float64, types.int32, types.int64


@nb.cfunc(f64(i64, i64, i64, i64), cache=True)
def run_queue(qaddr, red, ra, rb):
    """:func:`_run` as a C function: the operations reach it through its address in the
    queue (slot F_RUN), so that it is compiled once, not inlined into each of them by LLVM
    (which took 30 s to compile the table, against 10 s)."""
    return _run(qaddr, red, ra, rb)


@nb.njit(inline="always")
def _run_queue(qaddr, red, ra, rb):
    """:func:`_run` through the queue's F_RUN slot (:func:`run_queue`'s address)."""
    return _call_d(_fn(qaddr, F_RUN), (np.int64(qaddr), np.int64(red), np.int64(ra), np.int64(rb)))


@nb.njit(inline="always")
def _flush(qaddr):
    if _load_i64(qaddr + 8 * COUNT) > 0:
        _run_queue(qaddr, RED_NONE, 0, 0)


@nb.njit(inline="always")
def _qaddr(v):
    return _load_i64(_content(v) + QUEUE_OFFSET)


@nb.njit(inline="always")
def _fn(qaddr, k):
    return _load_i64(qaddr + 8 * (FN + k))


@nb.njit(inline="always")
def _push(qaddr, code, a, b, x, y, z):
    """Queue an operation (data addresses x, y, z); flush first if the queue is full."""
    head = nb.carray(_i64ptr(qaddr), ENTRIES)
    if head[COUNT] >= head[CAP]:
        _run_queue(qaddr, RED_NONE, 0, 0)
    cap = head[CAP]
    e = head[COUNT]
    ent = nb.carray(_i64ptr(qaddr + 8 * ENTRIES), ENTRY * cap)
    coef = nb.carray(_f64ptr(qaddr + 8 * (ENTRIES + ENTRY * cap)), 2 * cap)
    ent[ENTRY * e] = code
    ent[ENTRY * e + 1] = x
    ent[ENTRY * e + 2] = y
    ent[ENTRY * e + 3] = z
    coef[2 * e] = a
    coef[2 * e + 1] = b
    head[COUNT] = e + 1
    head[N_QUEUED] += 1


@nb.njit(inline="always")
def _same_length(qaddr, v):
    return _len(v) == _load_i64(qaddr + 8 * LENGTH)


# --- the operations table -----------------------------------------------------------------


@nb.cfunc(types.void(f64, vp, f64, vp, vp), cache=True)
def op_linearsum(a, x, b, y, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, y) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_LINEARSUM), (a, x, b, y, z))
        return
    # the serial function's cases, by the expression each computes: a or b = ±1 give
    # a·x + b·y exactly (1·x = x, x + (−y) = x − y); equal or opposite coefficients
    # are c·(x + y) and c·(x − y)
    code = OP_LIN
    if not (a == 1.0 or b == 1.0 or a == -1.0 or b == -1.0):
        if a == b:
            code = OP_SSUM
        elif a == -b:
            code = OP_SDIFF
    _push(q, code, a, b, _data(x), _data(y), _data(z))


@nb.cfunc(types.void(f64, vp), cache=True)
def op_const(c, z):
    q = _qaddr(z)
    if not _same_length(q, z):
        _flush(q)
        _call_v(_fn(q, F_CONST), (c, z))
        return
    _push(q, OP_CONST, c, 0.0, 0, 0, _data(z))


@nb.cfunc(types.void(vp, vp, vp), cache=True)
def op_prod(x, y, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, y) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_PROD), (x, y, z))
        return
    _push(q, OP_PROD, 0.0, 0.0, _data(x), _data(y), _data(z))


@nb.cfunc(types.void(vp, vp, vp), cache=True)
def op_div(x, y, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, y) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_DIV), (x, y, z))
        return
    _push(q, OP_DIV, 0.0, 0.0, _data(x), _data(y), _data(z))


@nb.cfunc(types.void(f64, vp, vp), cache=True)
def op_scale(c, x, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_SCALE), (c, x, z))
        return
    _push(q, OP_SCALE, c, 0.0, _data(x), 0, _data(z))


@nb.cfunc(types.void(f64, vp, vp), cache=True)
def op_compare(c, x, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_COMPARE), (c, x, z))
        return
    _push(q, OP_CMP, c, 0.0, _data(x), 0, _data(z))


@nb.cfunc(types.void(vp, vp), cache=True)
def op_abs(x, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_ABS), (x, z))
        return
    _push(q, OP_ABS, 0.0, 0.0, _data(x), 0, _data(z))


@nb.cfunc(types.void(vp, vp), cache=True)
def op_inv(x, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_INV), (x, z))
        return
    _push(q, OP_INV, 0.0, 0.0, _data(x), 0, _data(z))


@nb.cfunc(types.void(vp, f64, vp), cache=True)
def op_addconst(x, b, z):
    q = _qaddr(z)
    if not (_same_length(q, x) and _same_length(q, z)):
        _flush(q)
        _call_v(_fn(q, F_ADDCONST), (x, b, z))
        return
    _push(q, OP_ADDC, b, 0.0, _data(x), 0, _data(z))


# reductions computed inside the flush when operations are queued (else the serial function)
@nb.cfunc(f64(vp, vp), cache=True)
def op_wrmsnorm(x, w):
    q = _qaddr(x)
    if _load_i64(q + 8 * COUNT) > 0 and _same_length(q, x) and _same_length(q, w):
        _store_i64(q + 8 * N_FUSED_RED, _load_i64(q + 8 * N_FUSED_RED) + 1)
        return _run_queue(q, RED_WRMS, _data(x), _data(w))
    _flush(q)
    return _call_d(_fn(q, F_WRMSNORM), (x, w))


@nb.cfunc(f64(vp, vp), cache=True)
def op_dotprod(x, y):
    q = _qaddr(y)  # N_VDotProd dispatches on y
    if _load_i64(q + 8 * COUNT) > 0 and _same_length(q, x) and _same_length(q, y):
        _store_i64(q + 8 * N_FUSED_RED, _load_i64(q + 8 * N_FUSED_RED) + 1)
        return _run_queue(q, RED_DOT, _data(x), _data(y))
    _flush(q)
    return _call_d(_fn(q, F_DOTPROD), (x, y))


@nb.cfunc(f64(vp), cache=True)
def op_min(x):
    q = _qaddr(x)
    if _load_i64(q + 8 * COUNT) > 0 and _same_length(q, x):
        _store_i64(q + 8 * N_FUSED_RED, _load_i64(q + 8 * N_FUSED_RED) + 1)
        return _run_queue(q, RED_MIN, _data(x), 0)
    _flush(q)
    return _call_d(_fn(q, F_MIN), (x,))


@nb.cfunc(f64(vp), cache=True)
def op_maxnorm(x):
    q = _qaddr(x)
    if _load_i64(q + 8 * COUNT) > 0 and _same_length(q, x):
        _store_i64(q + 8 * N_FUSED_RED, _load_i64(q + 8 * N_FUSED_RED) + 1)
        return _run_queue(q, RED_MAXNORM, _data(x), 0)
    _flush(q)
    return _call_d(_fn(q, F_MAXNORM), (x,))


# the rest: flush, then the serial function (queue found through the vector dispatched on)
@nb.cfunc(f64(vp, vp, vp), cache=True)
def op_wrmsnormmask(x, w, m):
    q = _qaddr(x)
    _flush(q)
    return _call_d(_fn(q, F_WRMSNORMMASK), (x, w, m))


@nb.cfunc(f64(vp, vp), cache=True)
def op_wl2norm(x, w):
    q = _qaddr(x)
    _flush(q)
    return _call_d(_fn(q, F_WL2NORM), (x, w))


@nb.cfunc(f64(vp), cache=True)
def op_l1norm(x):
    q = _qaddr(x)
    _flush(q)
    return _call_d(_fn(q, F_L1NORM), (x,))


@nb.cfunc(i32(vp, vp), cache=True)
def op_invtest(x, z):
    q = _qaddr(z)
    _flush(q)
    return _call_i(_fn(q, F_INVTEST), (x, z))


@nb.cfunc(i32(vp, vp, vp), cache=True)
def op_constrmask(c, x, m):
    q = _qaddr(x)
    _flush(q)
    return _call_i(_fn(q, F_CONSTRMASK), (c, x, m))


@nb.cfunc(f64(vp, vp), cache=True)
def op_minquotient(num, denom):
    q = _qaddr(num)
    _flush(q)
    return _call_d(_fn(q, F_MINQUOTIENT), (num, denom))


@nb.cfunc(f64(vp, vp), cache=True)
def op_wsqrsumlocal(x, w):
    q = _qaddr(x)
    _flush(q)
    return _call_d(_fn(q, F_WSQRSUMLOCAL), (x, w))


@nb.cfunc(f64(vp, vp, vp), cache=True)
def op_wsqrsummasklocal(x, w, m):
    q = _qaddr(x)
    _flush(q)
    return _call_d(_fn(q, F_WSQRSUMMASKLOCAL), (x, w, m))


@nb.cfunc(i32(i32, vp, vp, vp), cache=True)
def op_dotprodmulti(nvec, x, ys, out):
    q = _qaddr(x)
    _flush(q)
    return _call_i(_fn(q, F_DOTPRODMULTI), (nvec, x, ys, out))


@nb.cfunc(i32(vp, vp), cache=True)
def op_bufsize(x, size):
    q = _qaddr(x)
    _flush(q)
    return _call_i(_fn(q, F_BUFSIZE), (x, size))


@nb.cfunc(i32(vp, vp), cache=True)
def op_bufpack(x, buf):
    q = _qaddr(x)
    _flush(q)
    return _call_i(_fn(q, F_BUFPACK), (x, buf))


@nb.cfunc(i32(vp, vp), cache=True)
def op_bufunpack(x, buf):
    q = _qaddr(x)
    _flush(q)
    return _call_i(_fn(q, F_BUFUNPACK), (x, buf))


@nb.cfunc(types.void(vp), cache=True)
def op_print(x):
    q = _qaddr(x)
    _flush(q)
    _call_v(_fn(q, F_PRINT), (x,))


@nb.cfunc(types.void(vp, vp), cache=True)
def op_printfile(x, f):
    q = _qaddr(x)
    _flush(q)
    _call_v(_fn(q, F_PRINTFILE), (x, f))


@nb.cfunc(types.voidptr(vp), cache=True)
def op_getarraypointer(v):
    q = _qaddr(v)
    _flush(q)
    return _call_p(_fn(q, F_GETARRAY), (v,))


@nb.cfunc(types.void(vp, vp), cache=True)
def op_setarraypointer(data, v):
    q = _qaddr(v)
    _flush(q)
    _call_v(_fn(q, F_SETARRAY), (data, v))


@nb.cfunc(types.void(vp), cache=True)
def op_destroy(v):
    q = _qaddr(v)
    _flush(q)  # nothing queued may write into a freed vector
    _call_v(_fn(q, F_DESTROY), (v,))


@nb.njit(inline="always")
def _extend(v, q):
    """Give the new serial vector ``v`` the extended content holding queue ``q``; False if
    the reallocation failed (``v`` then destroyed)."""
    content = _content(v)
    new = _addr(_call_p(_fn(q, F_REALLOC), (_voidptr(content), np.uint64(CONTENT_SIZE))))
    if new == 0:
        _call_v(_fn(q, F_DESTROY), (v,))
        return False
    _store_i64(_addr(v), new)
    _store_i64(new + QUEUE_OFFSET, q)
    return True


@nb.cfunc(types.voidptr(vp), cache=True)
def op_clone(w):
    q = _qaddr(w)
    v = _call_p(_fn(q, F_CLONE), (w,))
    if _addr(v) == 0 or not _extend(v, q):
        return _voidptr(0)
    return v


@nb.cfunc(types.voidptr(vp), cache=True)
def op_cloneempty(w):
    q = _qaddr(w)
    v = _call_p(_fn(q, F_CLONEEMPTY), (w,))
    if _addr(v) == 0 or not _extend(v, q):
        return _voidptr(0)
    return v


# serial function name -> (F_* id, our forwarder), and the serial functions left in place
# (they read no data)
FORWARDED = {
    "N_VClone_Serial": (F_CLONE, op_clone),
    "N_VCloneEmpty_Serial": (F_CLONEEMPTY, op_cloneempty),
    "N_VDestroy_Serial": (F_DESTROY, op_destroy),
    "N_VGetArrayPointer_Serial": (F_GETARRAY, op_getarraypointer),
    "N_VSetArrayPointer_Serial": (F_SETARRAY, op_setarraypointer),
    "N_VLinearSum_Serial": (F_LINEARSUM, op_linearsum),
    "N_VConst_Serial": (F_CONST, op_const),
    "N_VProd_Serial": (F_PROD, op_prod),
    "N_VDiv_Serial": (F_DIV, op_div),
    "N_VScale_Serial": (F_SCALE, op_scale),
    "N_VAbs_Serial": (F_ABS, op_abs),
    "N_VInv_Serial": (F_INV, op_inv),
    "N_VAddConst_Serial": (F_ADDCONST, op_addconst),
    "N_VDotProd_Serial": (F_DOTPROD, op_dotprod),
    "N_VMaxNorm_Serial": (F_MAXNORM, op_maxnorm),
    "N_VWrmsNorm_Serial": (F_WRMSNORM, op_wrmsnorm),
    "N_VWrmsNormMask_Serial": (F_WRMSNORMMASK, op_wrmsnormmask),
    "N_VMin_Serial": (F_MIN, op_min),
    "N_VWL2Norm_Serial": (F_WL2NORM, op_wl2norm),
    "N_VL1Norm_Serial": (F_L1NORM, op_l1norm),
    "N_VCompare_Serial": (F_COMPARE, op_compare),
    "N_VInvTest_Serial": (F_INVTEST, op_invtest),
    "N_VConstrMask_Serial": (F_CONSTRMASK, op_constrmask),
    "N_VMinQuotient_Serial": (F_MINQUOTIENT, op_minquotient),
    "N_VWSqrSumLocal_Serial": (F_WSQRSUMLOCAL, op_wsqrsumlocal),
    "N_VWSqrSumMaskLocal_Serial": (F_WSQRSUMMASKLOCAL, op_wsqrsummasklocal),
    "N_VDotProdMulti_Serial": (F_DOTPRODMULTI, op_dotprodmulti),
    "N_VBufSize_Serial": (F_BUFSIZE, op_bufsize),
    "N_VBufPack_Serial": (F_BUFPACK, op_bufpack),
    "N_VBufUnpack_Serial": (F_BUFUNPACK, op_bufunpack),
    "N_VPrint_Serial": (F_PRINT, op_print),
    "N_VPrintFile_Serial": (F_PRINTFILE, op_printfile),
}
KEPT = ("N_VGetVectorID_Serial", "N_VSpace_Serial", "N_VGetLength_Serial")
LAST_SLOT = "N_VPrintFile_Serial"  # sundials_nvector.h: the table's last field
_MAX_SLOTS = 96


class Table:
    """The serial vector's operations table as found in the loaded library: ``slots`` maps
    each slot index to the serial function there (by name), ``size`` is the number of slots,
    ``serial`` the serial functions' addresses by F_* id."""

    def __init__(self, slots: dict[int, str], size: int, serial: np.ndarray):
        self.slots, self.size, self.serial = slots, size, serial


_TABLE: Table | None = None


def table(lib: sundials.Library, ops_address: int) -> Table:
    """Identify the slots of a serial vector's operations table at ``ops_address``."""
    global _TABLE
    if _TABLE is not None:
        return _TABLE
    handle = ctypes.CDLL(str(sundials._find(lib.folder, "sundials_nvecserial")))
    names = {}
    for name in (*FORWARDED, *KEPT):
        f = getattr(handle, name, None)
        if f is None:
            raise sundials.SundialsError(f"{name} is missing from the serial N_Vector library")
        names[ctypes.cast(f, c_void_p).value] = name
    slots_view = ctypes.cast(ops_address, POINTER(c_void_p))
    slots: dict[int, str] = {}
    size = 0
    for k in range(_MAX_SLOTS):
        a = slots_view[k]
        if a:
            if a not in names:
                raise sundials.SundialsError(
                    f"slot {k} of the serial N_Vector's operations holds a function this "
                    "fused vector does not know: use vector = 'serial'"
                )
            slots[k] = names[a]
        if slots.get(k) == LAST_SLOT:
            size = k + 1
            break
    else:
        raise sundials.SundialsError("the serial N_Vector's operations table was not recognised")
    if slots.get(sundials.GETARRAY_SLOT) != "N_VGetArrayPointer_Serial":
        raise sundials.SundialsError("nvgetarraypointer is not where the headers put it")
    serial = np.zeros(N_FN, dtype=np.int64)
    for name, (k, _) in FORWARDED.items():
        serial[k] = ctypes.cast(getattr(handle, name), c_void_p).value
    serial[F_REALLOC] = ctypes.cast(ctypes.CDLL(None).realloc, c_void_p).value
    serial[F_RUN] = run_queue.address  # this process's: the cached operations hold no address
    _TABLE = Table(slots, size, serial)
    return _TABLE


_realloc = ctypes.CDLL(None).realloc
_realloc.restype, _realloc.argtypes = c_void_p, [c_void_p, ctypes.c_size_t]


class Queue:
    """The queue of one stepper's fused vectors (a numpy buffer: keep this object alive until
    every vector made from it is destroyed)."""

    def __init__(
        self, lib: sundials.Library, n: int, block: int | None = None, capacity: int = CAPACITY
    ):
        block = BLOCK if block is None else block
        self.lib = lib
        self.buf = np.zeros(_buffer_words(capacity), dtype=np.int64)
        self.buf[CAP], self.buf[LENGTH], self.buf[BLOCKW] = capacity, n, max(1, int(block))
        self.address = self.buf.ctypes.data
        self._table: Table | None = None

    def make(self, data: np.ndarray, ctx) -> int:
        """A fused N_Vector viewing ``data`` (float64, contiguous, kept alive by the caller):
        N_VMake_Serial, with this queue's operations table and extended content."""
        lib, n = self.lib, int(self.buf[LENGTH])
        v = lib.N_VMake_Serial(n, data.ctypes.data_as(POINTER(c_double)), ctx)
        if not v:
            raise sundials.SundialsError("N_VMake_Serial failed")
        vs = ctypes.cast(v, POINTER(c_void_p))
        ops = vs[sundials.OPS_OFFSET // 8]
        if self._table is None:
            self._table = table(lib, ops)
            self.buf[FN : FN + N_FN] = self._table.serial
        t = self._table
        slots = ctypes.cast(ops, POINTER(c_void_p))
        for k, name in t.slots.items():
            if name in FORWARDED:
                slots[k] = FORWARDED[name][1].address
        content = _realloc(vs[0], CONTENT_SIZE)
        if not content:
            lib.N_VDestroy(v)
            raise MemoryError("could not extend an N_Vector's content")
        vs[0] = content
        ctypes.cast(content + QUEUE_OFFSET, POINTER(ctypes.c_int64))[0] = self.address
        return v

    def flush(self) -> None:
        if self.buf[COUNT] > 0:
            _run(self.address, RED_NONE, 0, 0)

    @property
    def pending(self) -> int:
        return int(self.buf[COUNT])

    def stats(self) -> dict:
        """``flushes``, ``queued`` operations, ``fused_reductions`` so far, and ``kept``:
        the operations left queued by partial flushes, summed over them."""
        b = self.buf
        return {
            "flushes": int(b[N_FLUSH]),
            "queued": int(b[N_QUEUED]),
            "fused_reductions": int(b[N_FUSED_RED]),
            "kept": int(b[N_KEPT]),
        }
