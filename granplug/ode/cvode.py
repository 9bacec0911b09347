"""A :class:`~granplug.ode.Stepper` driving SUNDIALS CVODE directly through
:mod:`granplug.ode.sundials`, with compiled callbacks from :mod:`granplug.ode.native`.

When the problem's ``f`` (and ``jvp``) are numba functions and its packed parameters are a
numba StructRef, or a number, None, an array or a tuple of those (boxed in a StructRef by
:mod:`granplug.ode.boxed`), CVODE calls compiled code for every RHS, J·v and event evaluation:
no Python per call. Otherwise (plain Python functions, other parameter objects, event
conditions without a compiled form) the callbacks are ctypes functions calling Python, counted
in ``stats()["python_callbacks"]``.

Memory: CVODE's memory block, its solvers, vectors and SUNDIALS context are freed by
:meth:`CVodeStepper.close`, by leaving a ``with`` block, or when the stepper is garbage
collected (``weakref.finalize``), whichever comes first.
"""

from __future__ import annotations

import weakref
from ctypes import POINTER, byref, c_double, c_int, c_void_p
from typing import Any

import numba as nb
import numpy as np

from . import boxed, native, sundials
from .algorithm import EventFunction, StepResult

METHODS = {"adams": sundials.CV_ADAMS, "bdf": sundials.CV_BDF}
NONLINEAR_SOLVERS = ("fixedpoint", "newton")
JACOBIANS = ("analytic", "difference", "auto", "none")
VECTORS = ("auto", "fused", "serial")
# "auto" takes the fused vector (granplug.ode.nvector) from this many unknowns on: below it
# the state stays in cache and the queue saves nothing (benchmarks/fused_vector.py sizes)
FUSED_MIN_LENGTH = 20_000


def _as_array(lib, nv, n: int) -> np.ndarray:
    return np.ctypeslib.as_array(lib.N_VGetArrayPointer(nv), (n,))


def _free(lib, mem, nls, ls, vectors, ctx, queue) -> None:
    # CVODE first (it holds the solvers and clones of the vectors), the context last; the
    # fused vectors' queue (``queue``, held here) outlives them all
    if mem.value:
        lib.CVodeFree(byref(mem))
    if nls.value:
        lib.SUNNonlinSolFree(nls)
        nls.value = None
    if ls.value:
        lib.SUNLinSolFree(ls)
        ls.value = None
    for v in vectors:
        if v.value:
            lib.N_VDestroy(v)
            v.value = None
    if ctx.value:
        lib.SUNContext_Free(byref(ctx))


class CVodeStepper:
    """CVODE on ``prob`` from :meth:`reset` on.

    ``method`` "adams" or "bdf"; ``nonlinear_solver`` "fixedpoint" (functional iteration, with
    ``anderson`` Anderson-acceleration vectors) or "newton" (with matrix-free SPGMR of Krylov
    dimension ``krylov_dim`` multiplying by the problem's ``jvp`` when ``jacobian`` is
    "analytic", CVODE's difference quotient when "difference"; "auto" picks analytic when the
    problem has a jvp; "none": J·v = 0). ``max_order`` 0 keeps the method's own maximum;
    ``max_step`` 0 is unbounded (s); ``first_step`` the first step tried (s; 0: CVODE's own
    estimate); ``nonlinear_conv_coef`` is CVODE's safety factor on the
    nonlinear iteration's convergence test (its default 0.1). ``vector``: "fused"
    (:mod:`granplug.ode.nvector`: CVODE's element-wise vector operations queued and run
    together, block by block; the same numbers), "serial" (SUNDIALS' serial vector), "auto"
    (fused from :data:`FUSED_MIN_LENGTH` unknowns on).
    """

    steps_with_dense = False  # step() (one step at a time) does not keep the dense output

    def __init__(
        self,
        prob: Any,
        *,
        rtol: float,
        atol: float | np.ndarray,
        events: EventFunction | None,
        method: str = "adams",
        nonlinear_solver: str = "fixedpoint",
        jacobian: str = "auto",
        krylov_dim: int = 5,
        anderson: int = 0,
        max_order: int = 0,
        max_step: float = 0.0,
        first_step: float = 0.0,
        max_num_steps: int = 1_000_000,
        max_nonlinear_iters: int = 3,
        nonlinear_conv_coef: float = 0.1,
        vector: str = "auto",
    ):
        if method not in METHODS:
            raise ValueError(f"method must be one of {sorted(METHODS)}, got {method!r}")
        if nonlinear_solver not in NONLINEAR_SOLVERS:
            raise ValueError(f"nonlinear_solver must be one of {NONLINEAR_SOLVERS}")
        if jacobian not in JACOBIANS:
            raise ValueError(f"jacobian must be one of {JACOBIANS}")
        if vector not in VECTORS:
            raise ValueError(f"vector must be one of {VECTORS}, got {vector!r}")
        lib = self.lib = sundials.load()
        n = prob.u0.size
        if vector == "auto":
            vector = "fused" if n >= FUSED_MIN_LENGTH else "serial"
        self.vector = vector
        self._queue = None
        if vector == "fused":
            from .nvector import Queue

            self._queue = Queue(lib, n)
        self.n = n
        self.y = np.array(prob.u0, dtype=float)  # CVODE's state vector views this
        self._error: list[BaseException] = []  # an exception raised in a Python callback
        self._python_calls = np.zeros(1, dtype=np.int64)
        self._totals = dict.fromkeys(_COUNTERS, 0)
        self._restarts = -1
        self._tstop: float | None = None
        self._initialised = False
        self._tret = np.zeros(1)  # where the compiled sample loop's CVode calls put t
        self._cvode_address = lib.address("CVode")

        # handles, freed by _free (also from the finalizer: no reference to self there)
        self._ctx, self._mem = c_void_p(), c_void_p()
        self._nls, self._ls = c_void_p(), c_void_p()
        self._yv, self._atolv = c_void_p(), c_void_p()
        self._zv = c_void_p()  # scratch for the dense output's coefficients
        self.history = None  # a NordsieckHistory once keep_dense() is called
        self._finalizer = weakref.finalize(
            self,
            _free,
            lib,
            self._mem,
            self._nls,
            self._ls,
            (self._yv, self._atolv, self._zv),
            self._ctx,
            self._queue,
        )
        lib.check(lib.SUNContext_Create(0, byref(self._ctx)), "SUNContext_Create")
        self._errors = sundials.capture_errors(lib, self._ctx)  # into the failure's message
        if self._queue is not None:
            self._yv.value = self._queue.make(self.y, self._ctx)
        else:
            self._yv.value = lib.N_VMake_Serial(n, self._ptr(self.y), self._ctx)
        self._mem.value = lib.CVodeCreate(METHODS[method], self._ctx)
        if not self._yv.value or not self._mem.value:
            raise sundials.SundialsError("SUNDIALS could not allocate CVODE's memory")

        self._setup_callbacks(prob, events, jacobian, nonlinear_solver)
        self._settings = dict(
            rtol=float(rtol),
            atol=atol,
            nonlinear_solver=nonlinear_solver,
            krylov_dim=int(krylov_dim),
            anderson=int(anderson),
            max_order=int(max_order),
            max_step=float(max_step),
            first_step=float(first_step),
            max_num_steps=int(max_num_steps),
            max_nonlinear_iters=int(max_nonlinear_iters),
            nonlinear_conv_coef=float(nonlinear_conv_coef),
        )

    def _sync(self) -> None:
        """Run the operations a fused vector may still have queued (after CVODE calls)."""
        if self._queue is not None:
            self.lib.N_VGetArrayPointer(self._yv)

    def vector_stats(self) -> dict:
        """The fused vector's counters (:meth:`granplug.ode.nvector.Queue.stats`), or {}."""
        return self._queue.stats() if self._queue is not None else {}

    @staticmethod
    def _ptr(a: np.ndarray):
        return a.ctypes.data_as(POINTER(c_double))

    # --- callbacks -----------------------------------------------------------------------
    def _setup_callbacks(self, prob, events, jacobian, nonlinear_solver) -> None:
        lib, n = self.lib, self.n
        f, jvp = prob.f.f, prob.f.jvp
        packed = prob.f.packed(prob.p)
        ptype = nb.typeof(packed) if _is_structref(packed) else None
        compiled = ptype is not None and _is_dispatcher(f)
        # parameters of another numba type (a number, None, arrays, tuples of them) go into
        # CVODE's user data boxed in a StructRef (granplug.ode.boxed)
        self._box = self._failure = None
        if not compiled and _is_dispatcher(f) and boxed.numba_type(packed) is not None:
            self._failure = np.zeros(2 + 2 * n)
            self._box = boxed.box(packed, self._failure)
            ptype = nb.typeof(self._box)
            compiled = True
        if jacobian == "auto":
            jacobian = "analytic" if jvp is not None else "difference"
        if jacobian == "analytic" and jvp is None and nonlinear_solver == "newton":
            raise ValueError("jacobian = 'analytic' needs a problem with a jvp")
        self.jacobian = jacobian if nonlinear_solver == "newton" else None
        self._keep: list[Any] = [packed, self._box]  # what CVODE's callbacks read: kept
        self.compiled_rhs = compiled
        errors, count = self._error, self._python_calls
        self._replay = None

        if compiled:
            given = getattr(prob.f, "native", None)
            use_jvp = jvp if (jvp is not None and _is_dispatcher(jvp)) else None
            if self._box is not None:
                # the conditions see the problem's own p: compiled with f's only if the same
                conditions = None
                if events is not None and prob.f.pack is None:
                    conditions = _compiled_conditions(events, ptype)
                cbs = boxed.callbacks(f, use_jvp, conditions, ptype)
                g = events.g if events is not None else None
                m = events.n if events is not None else 0
                self._replay = (self._failure, packed, f, use_jvp, g, m)
                holder = self._box
            elif given is not None and given.params_type == ptype:
                cbs, holder = given, packed
            else:
                cbs, holder = native.make_callbacks(f, use_jvp, ptype), packed
            self.user_data = c_void_p(int(native.structref_address(holder)))
            self._rhs = sundials.RHS_FN(cbs.rhs.address)
            # taken (a kernel set's is compiled then) only for Newton's analytic J·v
            self._jtimes = (
                sundials.JTIMES_FN(cbs.jtimes.address)
                if cbs.jtimes is not None and self.jacobian == "analytic"
                else None
            )
        else:
            self.user_data = c_void_p()

            def rhs(t, y, ydot, ud):
                count[0] += 1
                try:
                    f(t, _as_array(lib, y, n), _as_array(lib, ydot, n), packed)
                except BaseException as exc:  # noqa: BLE001 - re-raised after CVode returns
                    errors.append(exc)
                    return -1
                return 0

            def jtimes(v, jv, t, y, fy, ud, tmp):
                count[0] += 1
                try:
                    jvp(
                        t,
                        _as_array(lib, y, n),
                        _as_array(lib, fy, n),
                        _as_array(lib, v, n),
                        _as_array(lib, jv, n),
                        packed,
                    )
                except BaseException as exc:  # noqa: BLE001
                    errors.append(exc)
                    return -1
                return 0

            self._rhs = sundials.RHS_FN(rhs)
            self._jtimes = sundials.JTIMES_FN(jtimes) if jvp is not None else None
        if self.jacobian == "analytic" and self._jtimes is None:
            raise ValueError("jacobian = 'analytic' needs a compiled jvp for compiled RHS")
        if self.jacobian == "none":
            self._jtimes = sundials.JTIMES_FN(native.zero_jtimes.address)

        self.events = events
        self._roots = None
        self.compiled_roots = False
        if events is not None:
            cond = events.native
            if compiled and cond is not None and cond.params_type == ptype:
                self._roots = sundials.ROOT_FN(cond.cfunc.address)
                self.compiled_roots = True
            elif self._box is not None and cbs.roots is not None:  # the conditions compiled
                self._roots = sundials.ROOT_FN(cbs.roots.address)
                self.compiled_roots = True
            else:
                g, p_user, m = events.g, prob.p, events.n

                def roots(t, y, gout, ud):
                    count[0] += 1
                    try:
                        g(t, _as_array(lib, y, n), np.ctypeslib.as_array(gout, (m,)), p_user)
                    except BaseException as exc:  # noqa: BLE001
                        errors.append(exc)
                        return -1
                    return 0

                self._roots = sundials.ROOT_FN(roots)
            self._rootdir = np.ascontiguousarray(events.directions, dtype=np.intc)
            self._rootinfo = np.zeros(events.n, dtype=np.intc)

    # --- CVODE's set-up, at the first reset ----------------------------------------------
    def _initialise(self, t: float) -> None:
        lib, mem, s = self.lib, self._mem, self._settings
        lib.check(lib.CVodeInit(mem, self._rhs, t, self._yv), "CVodeInit")
        atol = s["atol"]
        if np.ndim(atol) == 0:
            lib.check(lib.CVodeSStolerances(mem, s["rtol"], float(atol)), "CVodeSStolerances")
        else:
            self._atol = np.ascontiguousarray(atol, dtype=float)
            if self._atol.shape != (self.n,):
                raise ValueError(f"atol must be a scalar or have {self.n} values")
            self._atolv.value = lib.N_VMake_Serial(self.n, self._ptr(self._atol), self._ctx)
            lib.check(lib.CVodeSVtolerances(mem, s["rtol"], self._atolv), "CVodeSVtolerances")
        lib.check(lib.CVodeSetUserData(mem, self.user_data), "CVodeSetUserData")
        if s["nonlinear_solver"] == "fixedpoint":
            self._nls.value = lib.SUNNonlinSol_FixedPoint(self._yv, s["anderson"], self._ctx)
        else:
            self._nls.value = lib.SUNNonlinSol_Newton(self._yv, self._ctx)
            self._ls.value = lib.SUNLinSol_SPGMR(
                self._yv, sundials.SUN_PREC_NONE, s["krylov_dim"], self._ctx
            )
            lib.check(lib.CVodeSetLinearSolver(mem, self._ls, None), "CVodeSetLinearSolver")
            if self.jacobian in ("analytic", "none"):
                lib.check(lib.CVodeSetJacTimes(mem, None, self._jtimes), "CVodeSetJacTimes")
        if not self._nls.value:
            raise sundials.SundialsError("SUNDIALS could not make the nonlinear solver")
        lib.check(lib.CVodeSetNonlinearSolver(mem, self._nls), "CVodeSetNonlinearSolver")
        lib.check(lib.CVodeSetMaxNumSteps(mem, s["max_num_steps"]), "CVodeSetMaxNumSteps")
        lib.check(lib.CVodeSetMaxNonlinIters(mem, s["max_nonlinear_iters"]), "MaxNonlinIters")
        lib.check(lib.CVodeSetNonlinConvCoef(mem, s["nonlinear_conv_coef"]), "NonlinConvCoef")
        if s["max_step"] > 0:
            lib.check(lib.CVodeSetMaxStep(mem, s["max_step"]), "CVodeSetMaxStep")
        if s["first_step"] > 0:
            lib.check(lib.CVodeSetInitStep(mem, s["first_step"]), "CVodeSetInitStep")
        if s["max_order"] > 0:
            lib.check(lib.CVodeSetMaxOrd(mem, s["max_order"]), "CVodeSetMaxOrd")
        if self._roots is not None:
            lib.check(lib.CVodeRootInit(mem, self.events.n, self._roots), "CVodeRootInit")
            lib.check(
                lib.CVodeSetRootDirection(mem, self._rootdir.ctypes.data_as(POINTER(c_int))),
                "CVodeSetRootDirection",
            )
            # a frozen wall's condition is a constant: not a reason to warn at each restart
            lib.check(lib.CVodeSetNoInactiveRootWarn(mem), "CVodeSetNoInactiveRootWarn")
        self._initialised = True
        self._sync()

    # --- the Stepper protocol ------------------------------------------------------------
    def reset(self, t: float, u: np.ndarray) -> None:
        """(Re)start at ``(t, u)`` (s, state): CVodeInit the first time, else CVodeReInit
        (whose counters restart from zero: they are banked first)."""
        self.y[:] = u
        self._restarts += 1
        if not self._initialised:
            self._initialise(float(t))
        else:
            self._bank()
            self.lib.check(self.lib.CVodeReInit(self._mem, float(t), self._yv), "CVodeReInit")
            self._sync()
        self._tstop = None
        self.t = float(t)
        if self.history is not None:
            self.history.new_segment(t)
            self._dense_state[:] = (t, 0.0, t)

    # --- dense output --------------------------------------------------------------------
    def keep_dense(self) -> None:
        """Keep every step's interpolating polynomial from the next :meth:`reset` on (see
        :class:`granplug.ode.dense.NordsieckHistory`): CVODE then steps one step at a time in
        a compiled loop that copies each step's q + 1 coefficients; samples are the same."""
        from .dense import NordsieckHistory

        lib = self.lib
        self.history = NordsieckHistory(self.n)
        self._z = np.zeros(self.n)
        self._zv.value = lib.N_VMake_Serial(self.n, self._ptr(self._z), self._ctx)
        self._dense_state = np.zeros(3)
        self._dense_fns = np.array(
            [
                lib.address(name)
                for name in (
                    "CVode",
                    "CVodeGetDky",
                    "CVodeGetLastStep",
                    "CVodeGetLastOrder",
                    "CVodeGetCurrentTime",
                )
            ],
            dtype=np.int64,
        )

    def dense_output(self):
        """The :class:`~granplug.ode.dense.NordsieckHistory` kept (None without
        :meth:`keep_dense`), trimmed to what it holds."""
        if self.history is not None:
            self.history.trim()
        return self.history

    def _dense_batch(self, times, start, stop, out_t, out_u) -> tuple[int, int]:
        done = 0
        while True:
            k, flag = native.dense_batch(
                self._dense_fns,
                self._mem.value,
                self._yv.value,
                self.y,
                self._zv.value,
                self._z,
                times,
                start + done,
                stop,
                self._tret,
                out_t[done:],
                out_u[done:],
                self._dense_state,
                self.history.arrays(),
            )
            done += k
            if flag != native.GROW:
                return done, flag
            self.history.grow()

    def advance(self, tout: float, tstop: float) -> StepResult:
        """CVode in normal mode towards ``tout`` (s) with stop time ``tstop`` (s)."""
        lib = self.lib
        if tstop != self._tstop:
            lib.check(lib.CVodeSetStopTime(self._mem, float(tstop)), "CVodeSetStopTime")
            self._tstop = tstop
        if self.history is not None:
            self._tret[0] = self.t
            times = np.array([float(tout)])
            _, flag = self._dense_batch(times, 0, 1, np.empty(1), np.empty((1, self.n)))
            tret = c_double(self._tret[0])
        else:
            tret = c_double(self.t)
            flag = lib.CVode(self._mem, float(tout), self._yv, byref(tret), sundials.CV_NORMAL)
            self._sync()
        if self._error:
            raise self._error.pop()
        if flag < 0 and self._replay is not None:
            boxed.replay(*self._replay)
        t = float(tret.value)
        self.t = t
        if flag == sundials.CV_TSTOP_RETURN:
            self._tstop = None  # CVODE forgets a stop time once reached
        return self._result(t, flag)

    def step(self, tstop: float) -> StepResult:
        """One internal CVODE step (CV_ONE_STEP) without passing ``tstop`` (s): "ok" at the
        step's end (or exactly at ``tstop``), or "root" / "fail" as :meth:`advance`. For
        :func:`granplug.ode.init` and step-wise saving; not with dense output kept."""
        if self.history is not None:
            raise ValueError("cvode steps one at a time only without dense output")
        lib = self.lib
        if tstop != self._tstop:
            lib.check(lib.CVodeSetStopTime(self._mem, float(tstop)), "CVodeSetStopTime")
            self._tstop = tstop
        tret = c_double(self.t)
        flag = lib.CVode(self._mem, float(tstop), self._yv, byref(tret), sundials.CV_ONE_STEP)
        self._sync()
        if self._error:
            raise self._error.pop()
        t = float(tret.value)
        self.t = t
        if flag == sundials.CV_TSTOP_RETURN:
            self._tstop = None
        return self._result(t, flag)

    def interpolate(self, t: float) -> np.ndarray:
        """The state at ``t`` (s) within the last step taken, from CVODE's polynomial."""
        return self.dky(t)

    @property
    def batches(self) -> bool:
        """Whether :meth:`advance_batch` runs with no Python at all (compiled callbacks)."""
        return self.compiled_rhs and (self._roots is None or self.compiled_roots)

    def advance_batch(
        self, times: np.ndarray, start: int, stop: int, tstop: float, out_t, out_u
    ) -> tuple[int, StepResult]:
        """Samples at ``times[start:stop]`` (s, none past ``tstop``) into ``out_t`` and the
        rows of ``out_u``, in one compiled loop over CVode (:func:`native.sample_batch`): no
        Python per sample. Returns the number of samples written and where the batch ended:
        "ok" at the last sample, or "root" / "fail" as :meth:`advance`."""
        if tstop != self._tstop:
            self.lib.check(self.lib.CVodeSetStopTime(self._mem, float(tstop)), "CVodeSetStopTime")
            self._tstop = tstop
        self._tret[0] = self.t
        if self.history is not None:
            k, flag = self._dense_batch(times, start, stop, out_t, out_u)
        else:
            k, flag = native.sample_batch(
                self._cvode_address,
                self._mem.value,
                self._yv.value,
                self.y,
                times,
                start,
                stop,
                self._tret,
                out_t,
                out_u,
            )
        if self._error:
            raise self._error.pop()
        if flag < 0 and self._replay is not None:
            boxed.replay(*self._replay)
        t = float(self._tret[0])
        self.t = t
        if flag == sundials.CV_TSTOP_RETURN:
            self._tstop = None
        return k, self._result(t, flag)

    def _result(self, t: float, flag: int) -> StepResult:
        lib = self.lib
        if flag < 0:
            name = lib.CVodeGetReturnFlagName(flag)
            detail = self._errors.detail()
            return StepResult(t, self.y, "fail", message=f"CVODE: {name.decode()} ({flag}){detail}")
        if flag == sundials.CV_ROOT_RETURN:
            lib.check(
                lib.CVodeGetRootInfo(self._mem, self._rootinfo.ctypes.data_as(POINTER(c_int))),
                "CVodeGetRootInfo",
            )
            roots = tuple(int(k) for k in np.flatnonzero(self._rootinfo))
            return StepResult(t, self.y, "root", roots)
        return StepResult(t, self.y, "ok")

    def dky(self, t: float, k: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """The k-th derivative of CVODE's interpolating polynomial at ``t`` (s), within the
        last step taken (CVodeGetDky)."""
        out = np.empty(self.n) if out is None else out
        self._sync()
        v = self.lib.N_VMake_Serial(self.n, self._ptr(out), self._ctx)
        try:
            self.lib.check(self.lib.CVodeGetDky(self._mem, float(t), int(k), v), "CVodeGetDky")
            self._sync()
        finally:
            self.lib.N_VDestroy(v)
        return out

    def _counts(self) -> dict:
        lib, mem = self.lib, self._mem
        out = {key: sundials.counter(lib, name, mem) for key, name in _COUNTERS.items()}
        if self._ls.value:  # linear-solver counters exist only with a linear solver
            out["njev"] = sundials.counter(lib, "CVodeGetNumJtimesEvals", mem)
            out["nliters"] = sundials.counter(lib, "CVodeGetNumLinIters", mem)
            out["nfev_ls"] = sundials.counter(lib, "CVodeGetNumLinRhsEvals", mem)
        if self._roots is None:
            out["ngev"] = 0
        return out

    def _bank(self) -> None:
        if self._initialised and self._mem.value:
            for key, value in self._counts().items():
                self._totals[key] = self._totals.get(key, 0) + value

    def stats(self) -> dict:
        """CVODE's counters summed over restarts: ``nfev`` RHS evaluations (those of the
        difference-quotient J·v included), ``njev`` J·v products, ``steps``, ``ngev`` event
        function evaluations, ``nniters`` nonlinear iterations, ``netf`` error-test
        failures, ``restarts``, ``python_callbacks`` (calls of Python code made by CVODE)."""
        out = dict(self._totals)
        if self._initialised and self._mem.value:
            for key, value in self._counts().items():
                out[key] = out.get(key, 0) + value
        out.setdefault("njev", 0)
        out["nfev"] = out.get("nfev", 0) + out.pop("nfev_ls", 0)
        out["restarts"] = max(self._restarts, 0)
        out["python_callbacks"] = int(self._python_calls[0])
        return out

    def close(self) -> None:
        """Free CVODE's memory now (also done when the stepper is collected)."""
        self._finalizer()

    @property
    def closed(self) -> bool:
        return not self._finalizer.alive

    def __enter__(self) -> CVodeStepper:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_COUNTERS = {
    "nfev": "CVodeGetNumRhsEvals",
    "steps": "CVodeGetNumSteps",
    "ngev": "CVodeGetNumGEvals",
    "nniters": "CVodeGetNumNonlinSolvIters",
    "nncfails": "CVodeGetNumNonlinSolvConvFails",
    "netf": "CVodeGetNumErrTestFails",
}


def _compiled_conditions(events: EventFunction, ptype) -> tuple | None:
    """``events``' conditions for :func:`granplug.ode.boxed.callbacks` if they can run
    compiled (each a numba function, and no compiled form of the same conditions given for
    parameters of type ``ptype``), else None."""
    if events.native is not None and events.native.params_type == ptype:
        return None
    conditions = events.conditions
    if not conditions or sum(w for _, w, _ in conditions) != events.n:
        return None
    if not all(_is_dispatcher(c) for c, _, _ in conditions):
        return None
    return tuple(conditions)


def _is_structref(x: Any) -> bool:
    from numba.experimental.structref import StructRefProxy

    return isinstance(x, StructRefProxy)


def _is_dispatcher(f: Any) -> bool:
    from numba.core.registry import CPUDispatcher

    return isinstance(f, CPUDispatcher)
