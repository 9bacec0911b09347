"""The step options the built-in solvers share: the largest step, the first step tried and
the steps allowed between two samples, each with one check."""

from __future__ import annotations

from granplug import Option


def max_step_option() -> Option:
    """``max_step``: the largest step, s; 0 for unbounded."""
    return Option(
        float, 0.0, "largest step, s (0: unbounded)", check=lambda x: x >= 0, expect="≥ 0 (s)"
    )


def first_step_option(estimate: str, *, dt: bool = True) -> Option:
    """``first_step``: the first step tried, s; 0 for the solver's ``estimate`` of it
    (``dt``: the option that ``solve``'s ``dt`` sets)."""
    doc = f"the first step tried, s (0: {estimate})" + ("; solve's dt" if dt else "")
    return Option(float, 0.0, doc, check=lambda x: x >= 0, expect="≥ 0 (s)")


def max_num_steps_option() -> Option:
    """``max_num_steps``: steps allowed between two saved samples."""
    return Option(
        int,
        1_000_000,
        "steps allowed between two saved samples",
        check=lambda n: n >= 1,
        expect="an integer ≥ 1",
    )
