"""granplug's native explicit Runge–Kutta and symplectic integrators: the problem's numba RHS,
the steps, the samples, the dense output and the events' root finding compiled into one loop
(:mod:`granplug.ode.rk`), as the native CVODE's sample loop is. CVODE (``cvode-adams``) stays
the default.

- ``tsit5``: Tsitouras 5(4), 7 stages (6 RHS calls per step, FSAL), its free 4th-order
  interpolant.
- ``bs3``: Bogacki–Shampine 3(2), 4 stages (3 per step, FSAL), cubic Hermite interpolant; for
  loose tolerances.
- ``vern6``: Verner's "efficient" 6(5), 9 stages (8 per step, FSAL), its 5th-order
  interpolant (one more RHS call in a step that is interpolated); for tight tolerances.
- ``verlet``: velocity Verlet (2nd order, symplectic), fixed step ``dt``, one RHS call per step.
- ``symplectic4``: Forest–Ruth / Yoshida's 4th-order composition of three Verlet steps, fixed
  step ``dt``, three RHS calls per step.

The symplectic methods take a second-order problem ``u = [q, dq/dt]`` whose accelerations
depend on the positions only (a crystal of conservative laws); one with velocity-dependent
forces (viscoelastic damping, friction) is refused. Every method interpolates samples inside
its steps (cubic Hermite for the symplectic ones) and locates events on its interpolant.
"""

from __future__ import annotations

from dataclasses import replace

from granplug import Algorithm, Option, hookimpl
from granplug.ode.rk import RKStepper, SymplecticStepper
from granplug.options import REQUIRED

from ._steps import first_step_option, max_num_steps_option, max_step_option


def _positive(doc: str, default: float) -> Option:
    return Option(float, default, doc, check=lambda x: x > 0, expect="a number > 0")


class NativeTsit5(Algorithm):
    """Tsitouras 5(4) with its 4th-order interpolant, adaptive steps (PI control)."""

    name = "tsit5"
    method = "tsit5"
    options = {
        "max_step": max_step_option(),
        "first_step": first_step_option("Hairer's estimate", dt=False),
        "max_num_steps": max_num_steps_option(),
        "safety": _positive("safety factor of the step-size controller", 0.9),
        "beta": Option(
            float,
            0.04,
            "the PI controller's β (0: the plain I controller)",
            check=lambda x: 0 <= x < 0.2,
            expect="0 ≤ β < 0.2",
        ),
    }

    def stepper(self, prob, *, rtol, atol, events):
        return RKStepper(prob, rtol=rtol, atol=atol, events=events, method=self.method, **self.opts)


class NativeBS3(NativeTsit5):
    """Bogacki–Shampine 3(2) with the cubic Hermite interpolant, adaptive steps."""

    name = "bs3"
    method = "bs3"
    options = {**NativeTsit5.options, "beta": replace(NativeTsit5.options["beta"], default=0.0)}


class NativeVern6(NativeTsit5):
    """Verner's efficient 6(5) pair with its 5th-order interpolant, for tight tolerances."""

    name = "vern6"
    method = "vern6"


class NativeVerlet(Algorithm):
    """Velocity Verlet (kick–drift–kick), symplectic, 2nd order, at a fixed step ``dt``."""

    name = "verlet"
    method = "verlet"
    options = {
        "dt": Option(float, REQUIRED, "the fixed step, s", check=lambda x: x > 0, expect="> 0 (s)"),
        "nq": Option(
            int,
            0,
            "coordinates in u = [q, dq/dt] (0: from the problem, e.g. a crystal's)",
            check=lambda n: n >= 0,
            expect="an integer ≥ 0",
        ),
    }

    def stepper(self, prob, *, rtol, atol, events):
        return SymplecticStepper(prob, events=events, method=self.method, **self.opts)


class NativeSymplectic4(NativeVerlet):
    """Forest–Ruth / Yoshida 4th-order symplectic composition of velocity Verlet, fixed ``dt``."""

    name = "symplectic4"
    method = "symplectic4"


@hookimpl
def register_solvers(register):
    register(NativeTsit5)
    register(NativeBS3)
    register(NativeVern6)
    register(NativeVerlet)
    register(NativeSymplectic4)
