"""A scalar root finder for granplug's few one-dimensional equations (the contact scale of
:meth:`granplug.physics.system.System.scales`, the balancing wall overlap, the restitution
laws' damping, the scipy steppers' events), in plain Python: building a crystal does not
import scipy (``scipy.optimize`` alone costs about half a second of every ``granplug run``;
docs/performance.md, "Time to result").

:func:`brentq` is Brent's method (R. P. Brent, *Algorithms for Minimization without
Derivatives*, 1973, ch. 4) in the form of scipy's ``brentq``: inverse quadratic interpolation
or the secant through the last two points where it steps inside the bracket and shrinks it
fast enough, else bisection. It takes the same steps as scipy's, so it returns the same root to
the last bit (tests/test_roots.py compares the two).
"""

from __future__ import annotations

import math
from collections.abc import Callable

_EPS = 2.220446049250313e-16  # the spacing of doubles at 1


def brentq(
    f: Callable[[float], float],
    a: float,
    b: float,
    *,
    xtol: float = 2e-12,
    rtol: float = 4 * _EPS,
    maxiter: int = 100,
) -> float:
    """A root of ``f`` in [a, b], where f(a) and f(b) have opposite signs, to within
    ``xtol + rtol·|x|``. Raises ValueError for a bracket without a sign change, a tolerance out
    of range, or no convergence within ``maxiter`` steps."""
    if not xtol > 0:
        raise ValueError(f"xtol must be > 0, got {xtol!r}")
    if not rtol >= 4 * _EPS:
        raise ValueError(f"rtol must be at least {4 * _EPS!r}, got {rtol!r}")
    x_prev, x_cur = float(a), float(b)
    f_prev, f_cur = float(f(x_prev)), float(f(x_cur))
    if f_prev == 0.0:
        return x_prev
    if f_cur == 0.0:
        return x_cur
    if math.copysign(1.0, f_prev) == math.copysign(1.0, f_cur):
        raise ValueError(f"f({a!r}) and f({b!r}) must have opposite signs")
    x_far = f_far = 0.0  # the bracket's other end, where f has the other sign
    step_prev = step = 0.0  # the step before last, and the last
    for _ in range(maxiter):
        if (
            f_prev != 0.0
            and f_cur != 0.0
            and (math.copysign(1.0, f_prev) != math.copysign(1.0, f_cur))
        ):
            x_far, f_far = x_prev, f_prev
            step_prev = step = x_cur - x_prev
        if abs(f_far) < abs(f_cur):  # x_cur is always the better end
            x_prev, x_cur, x_far = x_cur, x_far, x_cur
            f_prev, f_cur, f_far = f_cur, f_far, f_cur
        tol = (xtol + rtol * abs(x_cur)) / 2
        half = (x_far - x_cur) / 2
        if f_cur == 0.0 or abs(half) < tol:
            return x_cur
        if abs(step_prev) > tol and abs(f_cur) < abs(f_prev):
            if x_prev == x_far:  # secant
                trial = -f_cur * (x_cur - x_prev) / (f_cur - f_prev)
            else:  # inverse quadratic interpolation
                d_prev = (f_prev - f_cur) / (x_prev - x_cur)
                d_far = (f_far - f_cur) / (x_far - x_cur)
                trial = (
                    -f_cur * (f_far * d_far - f_prev * d_prev) / (d_far * d_prev * (f_far - f_prev))
                )
            if 2 * abs(trial) < min(abs(step_prev), 3 * abs(half) - tol):
                step_prev, step = step, trial
            else:
                step_prev = step = half
        else:
            step_prev = step = half
        x_prev, f_prev = x_cur, f_cur
        x_cur += step if abs(step) > tol else (tol if half > 0 else -tol)
        f_cur = float(f(x_cur))
    raise ValueError(f"no root to within the tolerance after {maxiter} steps")
