"""granplug's Brent root finder against scipy's ``brentq``: the same root to the last bit,
over functions that take each of its branches (bisection, secant, inverse quadratic steps)."""

from __future__ import annotations

import math

import pytest
from scipy.optimize import brentq as scipy_brentq

from granplug.physics.roots import brentq

CASES = [
    ("cubic", lambda x: x**3 - 2 * x - 5, 2.0, 3.0, {}),
    ("cosine", lambda x: math.cos(x) - x, 0.0, 1.0, {}),
    ("steep exponential", lambda x: math.exp(40 * x) - 1e10, 0.0, 1.0, {}),
    ("flat near its root", lambda x: (x - 0.3) ** 3, 0.0, 1.0, {}),
    ("a step", lambda x: -1.0 if x < 0.123456789 else 1.0, 0.0, 1.0, {}),
    ("root at an end", lambda x: x, 0.0, 1.0, {}),
    ("root at the other end", lambda x: x - 1.0, 0.0, 1.0, {}),
    ("reversed bracket", lambda x: x * x - 2.0, 2.0, 0.0, {}),
    (
        "Hertz energy",
        lambda d: 0.4 * 1.2e10 * d**2.5 - 1e-4,
        0.0,
        9e-3,
        {"xtol": 1e-20, "rtol": 1e-12},
    ),
    ("tiny scale", lambda d: d**1.5 * 3e9 - 2.0, 1e-300, 1e-3, {"xtol": 1e-18, "rtol": 1e-14}),
]


@pytest.mark.parametrize(("name", "f", "a", "b", "tol"), CASES, ids=[c[0] for c in CASES])
def test_the_root_is_scipy_s_to_the_last_bit(name, f, a, b, tol):
    ours = brentq(f, a, b, **tol)
    theirs = scipy_brentq(f, a, b, **tol)
    assert ours == theirs or (math.isnan(ours) and math.isnan(theirs)), (ours, theirs)
    assert abs(f(ours)) <= abs(f(a)) and abs(f(ours)) <= abs(f(b))


def test_bad_brackets_and_tolerances_are_named():
    with pytest.raises(ValueError, match="opposite signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="xtol must be > 0"):
        brentq(lambda x: x, -1.0, 1.0, xtol=0.0)
    with pytest.raises(ValueError, match="rtol must be at least"):
        brentq(lambda x: x, -1.0, 1.0, rtol=1e-17)
    with pytest.raises(ValueError, match="no root to within the tolerance after 3 steps"):
        brentq(lambda x: math.exp(x) - 2.0, -50.0, 50.0, maxiter=3)
