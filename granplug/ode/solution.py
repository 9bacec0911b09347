"""The result of :func:`~granplug.ode.solve`: saved times and states, statistics, events, and
interpolation between saved points."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .retcode import ReturnCode, as_retcode


class InterpolationWarning(UserWarning):
    """``sol(t)`` interpolates across samples saved further apart than the integrator's steps:
    the cubic between them does not follow the solution there."""


@dataclass(frozen=True)
class Event:
    """A callback that fired: time ``t`` (s), the callback's ``name``, the component ``index``
    of a vector callback (else 0), what the affect put in ``integrator.info``, and the state
    just before and just after the affect (``u_before``, ``u_after``)."""

    t: float
    name: str
    index: int = 0
    info: dict = field(default_factory=dict)
    u_before: np.ndarray | None = field(default=None, repr=False)
    u_after: np.ndarray | None = field(default=None, repr=False)


@dataclass
class Solution:
    """Saved times ``t`` (T,) and states ``u`` (T, n) of a solve.

    ``retcode`` is a :class:`~granplug.ode.ReturnCode` (a ``str``): ``"Success"``,
    ``"Terminated"`` (a callback ended it), ``"MaxIters"``, ``"DtLessThanMin"``,
    ``"ConvergenceFailure"``, ``"Unstable"`` or ``"Failure"`` (then ``message`` says why and
    ``t[-1]`` is the last time reached) or ``"Interrupted"`` (SIGINT or SIGTERM stopped it at
    a sample; see :class:`granplug.errors.Interrupted`). ``stats`` counts the work (RHS and
    Jacobian–vector evaluations, wall time in s, ...). ``sol(t)`` interpolates; ``sol[i]`` is
    the i-th saved state and ``sol[i, j]`` its component j, as in Julia.

    ``save_idxs``: the components of the state that ``u`` holds (``solve(...,
    save_idxs=...)``), or None for all of them.
    """

    t: np.ndarray
    u: np.ndarray
    prob: Any
    alg: str
    retcode: str = "Success"
    message: str = ""
    t_reached: float = float("nan")
    stats: dict = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    p: Any = None  # the parameters as the solve left them (callbacks may have changed them)
    # (t_start, p) for each stretch between events: the parameters in force there
    segments: list[tuple[float, Any]] = field(default_factory=list)
    # the integrator's own interpolant over every step (solve(..., dense=True)), else None
    dense: Any = field(default=None, repr=False)
    save_idxs: Any = field(default=None, repr=False)

    def __setattr__(self, name: str, value: Any) -> None:
        # a retcode given as a string ("Failure") is stored as its ReturnCode
        if name == "retcode" and isinstance(value, str):
            value = as_retcode(value)
        object.__setattr__(self, name, value)

    @property
    def success(self) -> bool:
        return self.retcode in (ReturnCode.Success, ReturnCode.Terminated)

    def __getitem__(self, index: Any) -> np.ndarray:
        """``sol[i]``: the i-th saved state (a row of ``u``); ``sol[i, j]``: its component
        ``j`` (an index of ``u``'s columns, i.e. of ``save_idxs`` when given); slices and
        arrays of indices as numpy takes them. Julia's ``sol[i]`` is the same (1-based
        there)."""
        return self.u[index]

    def __iter__(self):
        """The saved states in turn (rows of ``u``)."""
        return iter(self.u)

    def __repr__(self) -> str:
        """One line: what ended the run, how many samples of how many components over which
        span, the events and the RHS count, never the arrays themselves."""
        span = f"t = {self.t[0]:.6g} … {self.t[-1]:.6g}" if len(self.t) else "no samples"
        n = self.u.shape[1] if np.ndim(self.u) == 2 else 0
        parts = [repr(str(self.retcode)), f"alg={self.alg!r}", f"{len(self.t)} samples", span]
        parts.append(f"n={n}")
        if self.events:
            parts.append(f"{len(self.events)} event{'s' if len(self.events) > 1 else ''}")
        if "nfev" in self.stats:
            parts.append(f"nfev={self.stats['nfev']}")
        if self.message:
            parts.append(f"message={self.message!r}")
        return f"Solution({', '.join(parts)})"

    def __len__(self) -> int:
        return len(self.t)

    def __call__(self, t: float | np.ndarray, idxs: Any = None) -> np.ndarray:
        """The state at time(s) ``t``; with ``idxs`` (an index, a list or a slice of the
        state's components, as Julia's ``sol(t, idxs=...)``) only those components: ``(k,)``
        or one number at one time, ``(T, k)`` at several.

        After ``solve(..., save_idxs=...)`` the saved rows hold only those components:
        ``sol(t)`` then needs the dense output (which holds the whole state; ``idxs`` then
        counts in the whole state), since the cubic below needs the right-hand side of the
        whole state.

        With dense output (``solve(..., dense=True)``): the integrator's own interpolant of
        the step holding ``t`` (CVODE's polynomial, scipy's Runge–Kutta interpolant), as
        accurate as a sample saved there; at an event's time, the state before its affect.

        Otherwise: cubic Hermite interpolation between the bracketing saved samples, with
        derivatives from the problem's right-hand side (the parameters in force at each
        sample). Accurate to O(Δt⁴) in the sample spacing Δt. Warns
        (:class:`InterpolationWarning`) when a bracket is wider than ten times the
        integrator's mean step (``stats["steps"]``, else ``stats["nfev"]``, over the time
        reached): the samples are then too sparse for the cubic, e.g. a solve without
        ``saveat`` that kept t0 and t1 only; solve with ``dense=True``, or save at the times
        wanted, instead."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        if self.dense is not None:
            lo, hi = self.dense.t0, self.dense.t_end
            if ts.min() < lo or ts.max() > hi:
                raise ValueError(f"t outside the solved range [{lo:.6g}, {hi:.6g}] s")
            out = self.dense(ts)
            if self.save_idxs is not None and idxs is None:
                out = out[:, self.save_idxs]
            return _pick(out, t, idxs)
        if self.save_idxs is not None:
            raise ValueError(
                "sol(t) after save_idxs needs the dense output: solve with dense=True, or "
                "without save_idxs"
            )
        if len(self.t) < 2:
            raise ValueError("interpolation needs at least two saved samples")
        if ts.min() < self.t[0] or ts.max() > self.t[-1]:
            raise ValueError(f"t outside the saved range [{self.t[0]:.6g}, {self.t[-1]:.6g}] s")
        self._check_spacing(ts)
        out = np.empty((len(ts), self.u.shape[1]))
        for m, tm in enumerate(ts):
            k = int(np.clip(np.searchsorted(self.t, tm, side="right") - 1, 0, len(self.t) - 2))
            t0, t1 = self.t[k], self.t[k + 1]
            u0, u1 = self.u[k], self.u[k + 1]
            f0 = self._derivative(t0, u0)
            f1 = self._derivative(t1, u1)
            h = t1 - t0
            s = (tm - t0) / h
            h00 = (1 + 2 * s) * (1 - s) ** 2
            h10 = s * (1 - s) ** 2
            h01 = s * s * (3 - 2 * s)
            h11 = s * s * (s - 1)
            out[m] = h00 * u0 + h10 * h * f0 + h01 * u1 + h11 * h * f1
        return _pick(out, t, idxs)

    def _check_spacing(self, ts: np.ndarray) -> None:
        # a stepper that does not count its steps (scikit-sundae's) counts RHS calls, at
        # least one per step: the estimate of the mean step is then on the small side
        steps = self.stats.get("steps") or self.stats.get("nfev")
        if not steps:
            return
        mean_step = (self.t[-1] - self.t[0]) / steps
        k = np.clip(np.searchsorted(self.t, ts, side="right") - 1, 0, len(self.t) - 2)
        widest = float(np.max(self.t[k + 1] - self.t[k]))
        if widest > 10.0 * mean_step:
            warnings.warn(
                f"sol(t) interpolates between samples {widest:.3g} s apart, "
                f"{widest / mean_step:.0f} integrator steps: the cubic between them does not "
                "follow the solution; solve with dense=True, or save at these times (saveat), "
                "instead",
                InterpolationWarning,
                stacklevel=3,
            )

    def _derivative(self, t: float, u: np.ndarray) -> np.ndarray:
        p = self.segments[0][1] if self.segments else self.prob.p
        for t_start, p_seg in self.segments:
            if t >= t_start:
                p = p_seg
        du = np.empty_like(u)
        self.prob.f(t, u, du, p)
        return du


def _pick(out: np.ndarray, t: Any, idxs: Any) -> np.ndarray:
    """Rows ``out`` (T, n) at times ``t`` as ``sol(t, idxs)`` returns them."""
    if idxs is not None:
        out = out[:, idxs]
    return out[0] if np.ndim(t) == 0 else out
