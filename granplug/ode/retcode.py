"""``ReturnCode``: how a solve ended, as DifferentialEquations.jl's ``ReturnCode`` names it.

Each code is a ``str`` (``ReturnCode.Success == "Success"``), so code comparing
``sol.retcode`` with a string, or writing it into JSON, keeps working and sees the same words.
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np


class ReturnCode(enum.StrEnum):
    """How a solve ended. Successful: ``Success`` (reached t1), ``Terminated`` (a callback
    ended it, :class:`~granplug.ode.TerminateSteadyState` included). Unsuccessful:
    ``MaxIters`` (the step limit, ``maxiters`` / ``max_num_steps``, was reached between two
    outputs), ``DtLessThanMin`` (the step fell to the smallest the integrator allows),
    ``ConvergenceFailure`` (the nonlinear iteration kept failing), ``Unstable`` (the state
    became NaN or infinite), ``Failure`` (any other failure: a right-hand side or callback
    that raised, an observer that failed, another integrator error), ``Interrupted``
    (SIGINT or SIGTERM). ``Default`` is an integrator's code before it has stepped."""

    Default = "Default"
    Success = "Success"
    Terminated = "Terminated"
    MaxIters = "MaxIters"
    DtLessThanMin = "DtLessThanMin"
    ConvergenceFailure = "ConvergenceFailure"
    Unstable = "Unstable"
    Failure = "Failure"
    Interrupted = "Interrupted"

    @property
    def successful(self) -> bool:
        """Whether the run ended as asked (``Success`` or ``Terminated``), as Julia's
        ``SciMLBase.successful_retcode``."""
        return self in (ReturnCode.Success, ReturnCode.Terminated)


# what an integrator's failure message says -> the code (CVODE's flag names, as the native
# stepper and scikit-sundae report them, and scipy's messages)
_FAILURES = (
    ("CV_TOO_MUCH_WORK", ReturnCode.MaxIters),
    ("too much work", ReturnCode.MaxIters),
    ("after 'max_num_steps'", ReturnCode.MaxIters),  # scikit-sundae's words
    ("CV_ERR_FAILURE", ReturnCode.DtLessThanMin),
    ("step size is less than", ReturnCode.DtLessThanMin),
    ("CV_CONV_FAILURE", ReturnCode.ConvergenceFailure),
    ("convergence test failed", ReturnCode.ConvergenceFailure),
)


def failure_code(message: str, u: Any = None) -> ReturnCode:
    """The code of an integrator failure said by ``message`` (``Failure`` when unknown);
    ``Unstable`` when the state ``u`` where it gave up holds a NaN or an infinity."""
    if u is not None and not np.all(np.isfinite(u)):
        return ReturnCode.Unstable
    low = message.lower()
    for key, code in _FAILURES:
        if key.lower() in low:
            return code
    if "nan" in low.split() or "inf" in low.split():
        return ReturnCode.Unstable
    return ReturnCode.Failure


def as_retcode(value: str) -> ReturnCode | str:
    """``value`` as a :class:`ReturnCode` when it names one, else as it is."""
    try:
        return ReturnCode(value)
    except ValueError:
        return value
