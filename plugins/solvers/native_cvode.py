"""SUNDIALS CVODE driven natively (the default algorithm): ``cvode-adams`` and ``cvode-bdf``.

A thin registration over :class:`granplug.ode.cvode.CVodeStepper`, which calls the SUNDIALS
libraries of scikit-sundae's wheel through ctypes with compiled RHS, J·v and event callbacks
(no Python per evaluation on granplug's systems).

- ``cvode-adams``: Adams–Moulton. By default Newton's method with matrix-free SPGMR
  multiplying by J·v = 0 (``jacobian = "none"``), which is the functional iteration with
  CVODE re-estimating its convergence rate at every step: the same numerics as the former
  scikit-sundae default (same energy drift to three digits), without its Python callbacks.
  ``nonlinear_solver = "fixedpoint"`` is CVODE's own fixed-point iteration: fewer RHS calls
  per step (it keeps its convergence-rate estimate and often stops after one iteration) and
  faster at a given tolerance, but less accurate at it (on the paper's hexagon the energy
  drift at rtol 1e-6 rises from 3e-5 to 1.2e-4); it should become the default together with
  a default tolerance chosen for it (issue 13, item 4).
- ``cvode-bdf``: BDF with Newton's method and matrix-free SPGMR multiplying by the system's
  analytic Jacobian–vector product (``jacobian = "auto"``).

Sparse direct solvers and preconditioners are scikit-sundae's (``sksundae-adams``,
``sksundae-bdf``).
"""

from __future__ import annotations

from granplug import Algorithm, Option, hookimpl
from granplug.ode.cvode import JACOBIANS, NONLINEAR_SOLVERS, CVodeStepper


def _positive_int(doc: str, default: int, low: int = 1) -> Option:
    return Option(int, default, doc, check=lambda n: n >= low, expect=f"an integer ≥ {low}")


class NativeCVODEAdams(Algorithm):
    """CVODE's variable-order Adams–Moulton method (orders 1–12), for non-stiff problems."""

    name = "cvode-adams"
    method = "adams"
    options = {
        "nonlinear_solver": Option(
            str,
            "newton",
            "newton (Newton + matrix-free SPGMR) or fixedpoint (CVODE's functional iteration)",
            check=lambda s: s in NONLINEAR_SOLVERS,
            expect=" | ".join(NONLINEAR_SOLVERS),
        ),
        "jacobian": Option(
            str,
            "none",
            "what Newton's SPGMR multiplies by: none (J·v = 0, the functional iteration), "
            "analytic (the problem's jvp), difference (CVODE's difference quotient), auto "
            "(analytic if the problem has a jvp, else difference)",
            check=lambda s: s in JACOBIANS,
            expect=" | ".join(JACOBIANS),
        ),
        "krylov_dim": _positive_int("Krylov basis size of SPGMR (Newton only)", 5),
        "anderson": _positive_int(
            "Anderson acceleration vectors of the fixed-point iteration (0: none)", 0, 0
        ),
        "max_nonlinear_iters": _positive_int("nonlinear iterations allowed per step", 3),
        "nonlinear_conv_coef": Option(
            float,
            0.1,
            "safety factor of the nonlinear iteration's convergence test (CVODE's default 0.1)",
            check=lambda x: x > 0,
            expect="a number > 0",
        ),
        "max_order": _positive_int("maximum method order (0: the method's own maximum)", 0, 0),
        "max_step": Option(
            float, 0.0, "largest step, s (0: unbounded)", check=lambda x: x >= 0, expect="≥ 0 (s)"
        ),
        "max_num_steps": _positive_int("steps allowed between two saved samples", 1_000_000),
    }

    def stepper(self, prob, *, rtol, atol, events):
        return CVodeStepper(
            prob, rtol=rtol, atol=atol, events=events, method=self.method, **self.opts
        )


class NativeCVODEBDF(NativeCVODEAdams):
    """CVODE's BDF method (orders 1–5), for stiff problems: Newton's method with matrix-free
    SPGMR on the analytic Jacobian–vector product."""

    name = "cvode-bdf"
    method = "bdf"
    options = {
        **NativeCVODEAdams.options,
        "jacobian": Option(
            str,
            "auto",
            NativeCVODEAdams.options["jacobian"].doc,
            check=lambda s: s in JACOBIANS,
            expect=" | ".join(JACOBIANS),
        ),
    }


@hookimpl
def register_solvers(register):
    register(NativeCVODEAdams)
    register(NativeCVODEBDF)
