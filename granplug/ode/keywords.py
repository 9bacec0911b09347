"""The names :func:`~granplug.ode.solve` takes, granplug's and Julia's, in one place (for
``solve``, ``init``, ``ODEProblem.kwargs`` and ``remake``)."""

from __future__ import annotations

# solve's own keywords, besides the algorithm's options
SOLVE_KEYWORDS = (
    "saveat",
    "callback",
    "rtol",
    "atol",
    "observers",
    "save_samples",
    "progress",
    "dense",
    "observer_thread",
    "stop",
    "tstops",
    "save_idxs",
    "save_everystep",
)
# Julia's names of solve's tolerances, and of the algorithm options other names stand for
TOLERANCE_ALIASES = {"abstol": "atol", "reltol": "rtol"}
OPTION_ALIASES = {"maxiters": "max_num_steps", "dtmax": "max_step", "dt": "first_step"}


def tolerance_names(opts: dict, where: str) -> dict:
    """``opts`` with Julia's abstol/reltol under granplug's names; both names of one
    tolerance is a TypeError."""
    out = dict(opts)
    for julia, ours in TOLERANCE_ALIASES.items():
        if julia in out:
            if ours in out:
                raise TypeError(f"{where} got both {ours} and {julia}: give one")
            out[ours] = out.pop(julia)
    return out
