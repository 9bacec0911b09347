"""scipy's explicit Runge–Kutta and LSODA integrators, step by step, for cross-checks.

Events are located like ``solve_ivp`` does: a sign change of a condition over a step, refined by
Brent's method on the step's dense output (granplug's :func:`~granplug.physics.roots.brentq`,
which takes scipy's steps).
"""

from __future__ import annotations

import numpy as np

from granplug import Algorithm, Option, hookimpl
from granplug.ode import StepResult
from granplug.physics.roots import brentq

from ._steps import first_step_option


class ScipyRK45(Algorithm):
    """scipy's RK45 (Dormand–Prince 5(4))."""

    name = "scipy-rk45"
    method = "RK45"  # the scipy.integrate class: imported when it solves, not with the plugins
    options = {
        "max_step": Option(
            float, float("inf"), "largest step, s", check=lambda x: x > 0, expect="a step > 0 (s)"
        ),
        "first_step": first_step_option("scipy's own estimate"),
    }

    def stepper(self, prob, *, rtol, atol, events):
        return _Stepper(self, prob, rtol, atol, events)


class ScipyDOP853(ScipyRK45):
    """scipy's DOP853 (Dormand–Prince 8(5,3)), the tight-tolerance reference."""

    name = "scipy-dop853"
    method = "DOP853"


class ScipyLSODA(ScipyRK45):
    """scipy's LSODA (Adams/BDF switching)."""

    name = "scipy-lsoda"
    method = "LSODA"


class _Stepper:
    def __init__(self, alg, prob, rtol, atol, events):
        f, packed = prob.f.f, prob.f.packed(prob.p)
        self.p = prob.p

        def fun(t, y):
            du = np.empty_like(y)
            f(t, y, du, packed)
            return du

        self.fun = fun
        self.alg, self.rtol, self.atol, self.events = alg, rtol, atol, events
        self.solver = None
        self.t_bound = None
        self.nfev = 0
        self.steps = 0
        self.restarts = -1
        self.history = None  # a StepHistory once keep_dense() is called
        self.n = prob.u0.size

    def keep_dense(self):
        """Keep each step's own dense output (scipy's interpolant of the step)."""
        from granplug.ode.dense import StepHistory

        self.history = StepHistory(self.n)

    def dense_output(self):
        return self.history

    def reset(self, t, u):
        """(Re)start at ``(t, u)``: a new stretch of the dense output, if kept."""
        if self.history is not None:
            self.history.new_segment(t)
        self._restart(t, u)

    def _restart(self, t, u, t_bound=None):
        if self.solver is not None:
            self.nfev += self.solver.nfev
        self.restarts += 1
        self.t_bound = t_bound if t_bound is not None else self.alg_t_end
        import scipy.integrate

        self.solver = getattr(scipy.integrate, self.alg.method)(
            self.fun,
            t,
            np.array(u, dtype=float),
            self.t_bound,
            rtol=self.rtol,
            atol=self.atol,
            max_step=self.alg.opts["max_step"],
            first_step=self.alg.opts.get("first_step") or None,
        )
        self.dense = None
        self.t_prev, self.t_cur = t, t
        self.pending = None
        self.g_prev = self._g(t, self.solver.y) if self.events else None

    alg_t_end = np.inf

    def _g(self, t, y):
        out = np.empty(self.events.n)
        self.events.g(t, y, out, self.p)
        return out

    def advance(self, tout, tstop):
        if tstop != self.t_bound:
            self._restart(self.t_cur, self._y_at(self.t_cur), t_bound=tstop)
        while True:
            if self.pending is not None and self.pending[0] <= tout:
                return self._take_root()
            if tout <= self.t_cur:
                return StepResult(tout, self._y_at(tout), "ok")
            failed = self._step_once()
            if failed is not None:
                return failed

    def step(self, tstop):
        """One step of the scipy solver, not past ``tstop``: "ok" at its end, "root" at the
        first event within it, "fail"."""
        if tstop != self.t_bound:
            self._restart(self.t_cur, self._y_at(self.t_cur), t_bound=tstop)
        if self.pending is None and self.t_cur < tstop:
            failed = self._step_once()
            if failed is not None:
                return failed
        if self.pending is not None:
            return self._take_root()
        return StepResult(self.t_cur, self.solver.y, "ok")

    def _step_once(self) -> StepResult | None:
        """One step of the scipy solver, its events located: the failure, or None."""
        msg = self.solver.step()
        self.steps += 1
        if self.solver.status == "failed":
            return StepResult(
                self.solver.t, self.solver.y, "fail", message=f"{self.alg.name}: {msg}"
            )
        self.t_prev, self.t_cur = self.solver.t_old, self.solver.t
        self.dense = None  # built when a sample or an event needs it, not at every step
        if self.history is not None:
            self.history.add(self.t_cur, self._dense())
        if self.events:
            self._find_roots()
        return None

    def _take_root(self) -> StepResult:
        """The event found in the last step: the solver's time moves to it."""
        t_root, roots = self.pending
        self.pending = None
        y = self._y_at(t_root)
        self.t_cur = t_root
        return StepResult(t_root, y, "root", roots)

    def interpolate(self, t):
        """The state at ``t`` (s) within the last step, from the step's dense output."""
        return np.array(self._y_at(t))

    def _y_at(self, t):
        return self.solver.y if t == self.solver.t else self._dense()(t)

    def _dense(self):
        if self.dense is None:
            self.dense = self.solver.dense_output()
        return self.dense

    def _find_roots(self):
        g_new = self._g(self.t_cur, self.solver.y)
        found = []
        for k, d in enumerate(self.events.directions):
            a, b = self.g_prev[k], g_new[k]
            up = a < 0 <= b
            down = a > 0 >= b
            if (d == 0 and (up or down)) or (d == 1 and up) or (d == -1 and down):
                dense = self._dense()

                def gk(t, k=k, dense=dense):
                    return self._g(t, dense(t))[k]

                # the dense output may not bracket the zero exactly as the step values do
                # (LSODA's interpolant): then the crossing is placed at the step's end
                ga, gb = gk(self.t_prev), gk(self.t_cur)
                if ga * gb < 0:
                    t_r = brentq(gk, self.t_prev, self.t_cur, xtol=1e-15, rtol=1e-14)
                else:
                    t_r = self.t_cur
                found.append((float(t_r), k))
        self.g_prev = g_new
        if found:
            t_first = min(t for t, _ in found)
            tol = 1e-12 * max(abs(t_first), 1e-300)
            self.pending = (t_first, tuple(k for t, k in found if t - t_first <= tol))

    def stats(self):
        nfev = self.nfev + (self.solver.nfev if self.solver is not None else 0)
        return {"nfev": nfev, "steps": self.steps, "restarts": max(self.restarts, 0)}


@hookimpl
def register_solvers(register):
    register(ScipyRK45)
    register(ScipyDOP853)
    register(ScipyLSODA)
