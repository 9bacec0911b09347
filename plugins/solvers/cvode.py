"""SUNDIALS CVODE through scikit-sundae's Python interface: ``sksundae-adams`` and
``sksundae-bdf``, kept for cross-checks and for what only scikit-sundae offers (sparse direct
and other linear solvers, the identity preconditioner). The default ``cvode-adams`` and
``cvode-bdf`` drive the same SUNDIALS libraries natively
(``granplug_plugins.solvers.native_cvode``); scikit-sundae calls Python at every RHS, J·v and
event evaluation.

scikit-sundae always solves CVODE's implicit stage with Newton's method and a linear solver,
and its default is a dense, finite-difference Jacobian: O(n²) memory and n RHS calls per
Jacobian, ruinous here. The linear solver is therefore matrix-free GMRES, and the option
``jacobian`` says what GMRES multiplies by:

- ``"none"`` (default): J·v = 0. GMRES then returns the residual in one iteration and Newton's
  method becomes the functional (fixed-point) iteration that Adams methods use on non-stiff
  problems; each iteration costs one RHS call and O(n) vector work.
- ``"analytic"``: the system's compiled Jacobian–vector product (about one RHS evaluation).
- ``"difference"``: CVODE's difference quotient (one extra RHS call per product).
- ``"auto"``: analytic when the problem has a jvp, else difference (the BDF default).

Other settings, each an entry of benchmarks/work_precision.py (docs/performance.md has the
table that chose the defaults):

- ``preconditioner = "identity"``: with no linear-solver setup at all (matrix-free GMRES, no
  preconditioner) CVODE forgets its estimate of the Newton convergence rate at every step and
  needs about two iterations per step; an identity preconditioner with a setup routine makes
  it keep the estimate, and one iteration usually suffices. That saves a third of the RHS
  calls, but every iteration then makes two more Python callbacks (the preconditioner solves)
  through scikit-sundae, which costs about as much as it saves.
- ``linear_solver = "sparse"``: SuperLU_MT on the sparse analytic Jacobian
  (:mod:`granplug.physics.jacobian`; the problem must carry it, see
  :func:`granplug.physics.jacobian.with_sparse_jacobian`). Newton's method proper; SuperLU_MT's
  factorisations and solves dominate the time.
- ``max_order``, ``max_nonlinear_iters``, ``krylov_dim``, ``max_step``, ``max_num_steps``.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from granplug import Algorithm, Option, hookimpl
from granplug.ode import StepResult

from ._steps import max_num_steps_option

if TYPE_CHECKING:  # scikit-sundae (and the scipy it imports) load when a solver here is made
    from sksundae.cvode import CVODEPrecond

_ITERATIVE = ("gmres", "bicgstab", "tfqmr")
_LINSOLVERS = (*_ITERATIVE, "sparse", "dense")
_JACOBIANS = ("none", "analytic", "difference", "auto")
_PRECONDITIONERS = ("none", "identity")


def _zero_jv(t, y, fy, v, jv, p):
    # plain Python: ndarray.fill costs about half of a numba call's argument unboxing
    jv.fill(0.0)


@nb.njit(cache=True)
def _identity_psolve(t, y, fy, r, z, gamma, delta, lr, p):
    z[:] = r


def _psetup(t, y, fy, jok, jcur, gamma, p):
    jcur[0] = True  # nothing to set up; reported as fresh so that CVODE trusts it


def _identity_precond(direct: bool) -> CVODEPrecond:
    from sksundae.cvode import CVODEPrecond

    if direct:
        return CVODEPrecond(_psetup, _identity_psolve)

    def setup(t, y, fy, jok, jcur, gamma):
        jcur[0] = True

    def solve(t, y, fy, r, z, gamma, delta, lr):
        z[:] = r

    return CVODEPrecond(setup, solve)


class CVODEAdams(Algorithm):
    """CVODE's variable-order Adams–Moulton method (orders 1–12), for non-stiff problems,
    through scikit-sundae (Newton's method with a linear solver, always)."""

    name = "sksundae-adams"
    method = "Adams"
    options = {
        "linear_solver": Option(
            str,
            "gmres",
            "linear solver of the Newton iteration",
            check=lambda s: s in _LINSOLVERS,
            expect=" | ".join(_LINSOLVERS),
        ),
        "preconditioner": Option(
            str,
            "none",
            "none, or identity: a preconditioner that does nothing but gives CVODE a "
            "linear-solver setup, after which it keeps its Newton convergence-rate estimate "
            "from step to step (about one RHS call per step instead of two with J·v = 0)",
            check=lambda s: s in _PRECONDITIONERS,
            expect=" | ".join(_PRECONDITIONERS),
        ),
        "max_nonlinear_iters": Option(
            int,
            3,
            "Newton iterations allowed per step",
            check=lambda n: n >= 1,
            expect="an integer ≥ 1",
        ),
        "sparse_threads": Option(
            int,
            1,
            "threads of the sparse direct solver (SuperLU_MT)",
            check=lambda n: n >= 1,
            expect="an integer ≥ 1",
        ),
        "krylov_dim": Option(
            int,
            5,
            "Krylov basis size of an iterative linear solver",
            check=lambda n: n >= 1,
            expect="an integer ≥ 1",
        ),
        "jacobian": Option(
            str,
            "none",
            "what the Newton iteration's GMRES multiplies by: "
            "none (functional iteration), analytic (the problem's jvp), "
            "difference (CVODE's difference quotient), or auto (analytic if "
            "the problem has a jvp, else difference)",
            check=lambda s: s in _JACOBIANS,
            expect=" | ".join(_JACOBIANS),
        ),
        "max_order": Option(
            int,
            0,
            "maximum method order (0: the method's own maximum)",
            check=lambda n: n >= 0,
            expect="an integer ≥ 0",
        ),
        "max_step": Option(
            float,
            0.0,
            "largest step, s (0: unbounded)",
            check=lambda x: x >= 0,
            expect="a step ≥ 0 (s)",
        ),
        "max_num_steps": max_num_steps_option(),
    }

    def stepper(self, prob, *, rtol, atol, events):
        return _Stepper(self, prob, rtol, atol, events)


class CVODEBDF(CVODEAdams):
    """CVODE's BDF method (orders 1–5), for stiff problems: Newton's method needs the true
    Jacobian there, so ``jacobian`` defaults to ``"auto"`` (analytic where the problem has a
    Jacobian–vector product)."""

    name = "sksundae-bdf"
    method = "BDF"
    options = {
        **CVODEAdams.options,
        "jacobian": Option(
            str,
            "auto",
            CVODEAdams.options["jacobian"].doc,
            check=lambda s: s in _JACOBIANS,
            expect=" | ".join(_JACOBIANS),
        ),
    }


class _Stepper:
    def __init__(self, alg: CVODEAdams, prob, rtol, atol, events):
        from sksundae.cvode import CVODE, CVODEJacTimes

        o = alg.opts
        f, jvp, p = prob.f.f, prob.f.jvp, prob.f.packed(prob.p)
        kw = dict(
            method=alg.method,
            rtol=rtol,
            atol=atol,
            linsolver=o["linear_solver"],
            max_num_steps=o["max_num_steps"],
            max_step=o["max_step"],
            max_nonlin_iters=o["max_nonlinear_iters"],
        )
        # Packed parameters (granplug's KernelData) or a non-empty tuple go to CVODE as
        # userdata, and the compiled functions are called with no Python frame in between.
        # scikit-sundae tests userdata's truth value, so None or an array is closed over.
        direct = prob.f.pack is not None or (isinstance(p, tuple) and len(p) > 0)
        if direct:
            kw["userdata"] = p
            rhs = f
        else:

            def rhs(t, y, yp):
                f(t, y, yp, p)

        if o["max_order"]:
            kw["max_order"] = o["max_order"]
        if o["linear_solver"] == "sparse":
            jac, pattern = getattr(prob.f, "jac", None), getattr(prob.f, "jac_prototype", None)
            if jac is None or pattern is None:
                raise ValueError(
                    "linear_solver = 'sparse' needs a problem with a sparse Jacobian "
                    "(ODEFunction jac and jac_prototype; "
                    "granplug.physics.jacobian.with_sparse_jacobian)"
                )
            kw.update(sparsity=pattern, nthreads=o["sparse_threads"])
            kw["jacfn"] = jac if direct else (lambda t, y, yp, jj: jac(t, y, yp, jj, p))
        if o["linear_solver"] in _ITERATIVE:
            kw["krylov_dim"] = o["krylov_dim"]
            jacobian = o["jacobian"]
            if jacobian == "auto":
                jacobian = "analytic" if jvp is not None else "difference"
            if jacobian == "none":
                jvp = _zero_jv
            elif jacobian == "analytic" and jvp is None:
                raise ValueError("jacobian = 'analytic' needs a problem with a jvp")
            if jacobian != "difference":
                jv = jvp if direct else (lambda t, y, yp, v, out: jvp(t, y, yp, v, out, p))
                kw["jactimes"] = CVODEJacTimes(None, jv)
            if o["preconditioner"] == "identity":
                kw["precond"] = _identity_precond(direct)
        if events is not None:
            g = events.g
            p_user = prob.p  # conditions see the problem's own parameters
            if direct:

                def eventsfn(t, y, out, userdata):
                    g(t, y, out, p_user)
            else:

                def eventsfn(t, y, out):
                    g(t, y, out, p_user)

            eventsfn.terminal = [True] * events.n
            eventsfn.direction = list(events.directions)
            kw.update(eventsfn=eventsfn, num_events=events.n)
        with warnings.catch_warnings():
            # scikit-sundae warns that our jacfn replaces its difference-quotient one
            warnings.filterwarnings("ignore", "Custom sparse Jacobian", UserWarning)
            self.solver = CVODE(rhs, **kw)
        self._counts = {"nfev": 0, "njev": 0, "restarts": -1}
        self._last = None

    def reset(self, t, u):
        self._bank()
        self._counts["restarts"] += 1
        self._last = self.solver.init_step(t, np.ascontiguousarray(u, dtype=float))

    def advance(self, tout, tstop):
        res = self.solver.step(tout, tstop=tstop)
        self._last = res
        return self._result(res)

    def step(self, tstop):
        """One internal CVODE step (scikit-sundae's "onestep") without passing ``tstop``."""
        res = self.solver.step(tstop, method="onestep", tstop=tstop)
        self._last = res
        return self._result(res)

    def _result(self, res):
        """scikit-sundae's result as a StepResult: a failure, a root (CV_ROOT_RETURN) or ok."""
        if res.status < 0:
            return StepResult(float(res.t), res.y, "fail", message=f"CVODE: {res.message}")
        if res.status == 2:  # CV_ROOT_RETURN
            roots = tuple(int(k) for k in np.nonzero(res.i_events[-1])[0])
            return StepResult(float(res.t), res.y, "root", roots)
        return StepResult(float(res.t), res.y, "ok")

    def _bank(self):
        # CVodeReInit zeroes CVODE's counters: add them up across restarts.
        if self._last is not None:
            self._counts["nfev"] += int(self._last.nfev)
            self._counts["njev"] += int(self._last.njev)
            self._last = None

    def stats(self):
        self._bank()
        return {**self._counts, "restarts": max(self._counts["restarts"], 0)}


@hookimpl
def register_solvers(register):
    register(CVODEAdams)
    register(CVODEBDF)
