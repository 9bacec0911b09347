"""SUNDIALS CVODE driven natively (the default algorithm): ``cvode-adams`` and ``cvode-bdf``.

A thin registration over :class:`granplug.ode.cvode.CVodeStepper`, which calls the SUNDIALS
libraries of scikit-sundae's wheel through ctypes with compiled RHS, J·v and event callbacks
(no Python per evaluation on granplug's systems).

- ``cvode-adams``: Adams–Moulton with CVODE's fixed-point (functional) iteration, the
  method Adams formulas are meant to be used with on a non-stiff problem, and a convergence
  coefficient of 1 (``nonlinear_conv_coef``; CVODE's own is 0.1): it keeps its convergence
  rate estimate from step to step and usually stops after one RHS call per step. Together
  with the default rtol 1e-7 (``run.rtol``, ``System.ode_problem``) it keeps every paper
  scenario within 1e-2 of a tight run at its snapshots up to 3 ms, faster than the former
  default (Newton with J·v = 0 at rtol 1e-6, which missed that by up to 6x):
  benchmarks/defaults.py, docs/performance.md. ``nonlinear_solver = "newton"`` (with
  ``jacobian = "none"``: J·v = 0, the functional iteration with the convergence rate
  re-estimated at every step; ``nonlinear_conv_coef = 0.1``) is the former default's
  numerics, the same as the ``sksundae-adams`` path's.
- ``cvode-bdf``: BDF with Newton's method and matrix-free SPGMR multiplying by the system's
  analytic Jacobian–vector product (``jacobian = "auto"``).

Sparse direct solvers and preconditioners are scikit-sundae's (``sksundae-adams``,
``sksundae-bdf``).
"""

from __future__ import annotations

from granplug import Algorithm, Option, hookimpl
from granplug.ode.cvode import (
    FUSED_MIN_LENGTH,
    JACOBIANS,
    NONLINEAR_SOLVERS,
    VECTORS,
    CVodeStepper,
)

from ._steps import first_step_option, max_num_steps_option, max_step_option


def _positive_int(doc: str, default: int, low: int = 1) -> Option:
    return Option(int, default, doc, check=lambda n: n >= low, expect=f"an integer ≥ {low}")


class NativeCVODEAdams(Algorithm):
    """CVODE's variable-order Adams–Moulton method (orders 1–12), for non-stiff problems."""

    name = "cvode-adams"
    method = "adams"
    options = {
        "nonlinear_solver": Option(
            str,
            "fixedpoint",
            "fixedpoint (CVODE's functional iteration) or newton (Newton + matrix-free SPGMR)",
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
            1.0,
            "safety factor of the nonlinear iteration's convergence test (CVODE's own is 0.1)",
            check=lambda x: x > 0,
            expect="a number > 0",
        ),
        "max_order": _positive_int("maximum method order (0: the method's own maximum)", 0, 0),
        "max_step": max_step_option(),
        "first_step": first_step_option("CVODE's own estimate"),
        "max_num_steps": max_num_steps_option(),
        "vector": Option(
            str,
            "auto",
            "CVODE's state vectors: fused (its element-wise operations queued and run "
            "together, block by block, so that each vector crosses memory once per flush "
            "instead of once per operation: the same numbers, bit for bit; about half the "
            "CPU time of a million-bead solve), serial (SUNDIALS' serial vector), or auto "
            f"(fused from {FUSED_MIN_LENGTH:,} unknowns on, about 5,000 beads: "
            "docs/performance.md, 'The million-bead run')",
            check=lambda s: s in VECTORS,
            expect=" | ".join(VECTORS),
        ),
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
        "nonlinear_solver": Option(
            str,
            "newton",
            "newton (Newton + matrix-free SPGMR) or fixedpoint (CVODE's functional iteration)",
            check=lambda s: s in NONLINEAR_SOLVERS,
            expect=" | ".join(NONLINEAR_SOLVERS),
        ),
        "nonlinear_conv_coef": Option(
            float,
            0.1,
            "safety factor of the nonlinear iteration's convergence test (CVODE's own 0.1)",
            check=lambda x: x > 0,
            expect="a number > 0",
        ),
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
