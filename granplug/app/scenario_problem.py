"""``ScenarioProblem``: a scenario as data, one trajectory of an ensemble or a sweep.

A :class:`ScenarioProblem` is a scenario's TOML structure (a dict of a few kB) plus dotted-key
overrides; the worker that runs it checks it, builds the crystal and integrates it there, so no
compiled function or large array is ever pickled. numba compiles the force kernels once per
worker process and reuses them for every later run in that process (set ``NUMBA_CACHE_DIR`` to
also keep the contact laws' machine code on disk).

``solve(ScenarioProblem(...))`` runs it (registered with :func:`granplug.ode.solve` below), so
an :class:`~granplug.ode.ensemble.EnsembleProblem` of scenarios needs nothing else from the ODE
layer.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import GranplugError
from ..ode import solve
from .runner import RunResult
from .scenario import Scenario, read_toml, scenario_from_dict


@dataclass(frozen=True)
class ScenarioProblem:
    """A scenario as data: ``raw`` is the scenario's TOML structure (nested dicts and lists, as
    read from the file, without a ``[sweep]`` table) and ``overrides`` maps dotted key paths
    (``"strikers.0.v0"``) to values applied on top of it.

    Solving it checks the scenario (:func:`~granplug.app.scenario.scenario_from_dict`), builds
    the crystal and integrates it in the process that solves it; the result is the run's
    :class:`~granplug.app.runner.RunResult`, whose ``metrics`` (front speed in m/s, maximum
    kinetic energy in J, energy drift, solver statistics with wall time in s) are what an
    ensemble keeps by default.
    """

    raw: dict
    overrides: dict = field(default_factory=dict)
    path: str | None = None

    @classmethod
    def from_file(cls, path: str | os.PathLike, overrides: dict | None = None) -> ScenarioProblem:
        """The scenario TOML file at ``path`` (a ``[sweep]`` table in it is left out)."""
        raw = read_toml(path)
        raw.pop("sweep", None)
        return cls(raw, dict(overrides or {}), str(path))

    def remake(self, overrides: dict | None = None, **more: Any) -> ScenarioProblem:
        """A copy with more overrides: ``remake({"strikers.0.v0": 0.8})``."""
        return ScenarioProblem(self.raw, {**self.overrides, **(overrides or {}), **more}, self.path)

    def scenario(self) -> Scenario:
        """The checked :class:`~granplug.app.scenario.Scenario` (raises ScenarioError if bad)."""
        return scenario_from_dict(self.raw, path=self.path, overrides=self.overrides)

    def run(self, alg: str | None = None) -> RunResult:
        """Check, build and integrate (no output folder, no progress bar); ``alg`` names a
        registered solver to use instead of the scenario's ``run.solver``."""
        prob = self if alg is None else self.remake({"run.solver": alg})
        return prob.scenario().run(None, progress=False)

    def ensemble_output(self, result: RunResult) -> dict:
        """What an ensemble keeps of a run by default: its metrics dict."""
        return result.metrics

    def warm_up(self) -> None:
        """Compile what a run needs: run it over a few samples (10 us after the last strike
        starts), or, if the short run is not a valid scenario, build its system and evaluate
        the right-hand side once."""
        scenario = self.scenario()
        start = max([s.get("at", 0.0) for s in scenario.data["strikers"]] or [0.0])
        t_short = start + 10 * min(scenario.data["run"]["save_every"], 1e-6)
        try:
            self.remake({"run.t_end": t_short, "run.saveat": None}).run()
            return
        except GranplugError:
            pass
        system = scenario.build_system()
        ode = scenario.problem(system)
        du = np.empty_like(ode.u0)
        ode.f(0.0, ode.u0, du, ode.p)


@solve.register(ScenarioProblem)
def _solve_scenario(
    prob: ScenarioProblem, alg: str | None = None, *, progress: bool | str = "auto", **kwargs: Any
) -> RunResult:
    """``solve(prob, alg)``: the scenario's run with no output folder; ``alg`` names a registered
    solver to use instead of the scenario's ``run.solver``."""
    if kwargs:
        raise TypeError(
            f"a ScenarioProblem takes its run options from the scenario; "
            f"override them instead of passing {sorted(kwargs)}"
        )
    if alg is not None and not isinstance(alg, str):
        raise TypeError("a ScenarioProblem's alg must be a registered solver's name")
    target = prob if alg is None else prob.remake({"run.solver": alg})
    return target.scenario().run(None, progress=progress)
