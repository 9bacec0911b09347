"""Running a scenario: build, integrate with the observers attached, measure, write outputs.

Everything that can fail on bad input (plugin names, options, edges, the system itself) fails
before the output folder is touched; a solver or observer failure mid-run still writes every
sample saved so far.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import measures
from .errors import ObserverError, SolverError
from .observers import Observer, State
from .ode import ODEProblem, Solution, solve


@dataclass
class RunResult:
    """What a run produced: the system, problem, solution, metrics and output folder."""

    system: Any
    problem: ODEProblem
    solution: Solution
    metrics: dict
    out: Path | None


class _Adapter:
    """Feeds a system-level observer from the ODE layer's ``on_sample(t, u)``."""

    def __init__(self, system, observer: Observer):
        self.system, self.observer, self.name = system, observer, observer.name

    def on_start(self, problem) -> None:
        self.observer.on_start(self.system, problem)

    def on_sample(self, t, u) -> None:
        self.observer.on_sample(t, State(self.system, t, u))

    def on_event(self, event) -> None:
        self.observer.on_event(event)

    def on_finish(self, solution) -> None:
        self.observer.on_finish(solution)


class _BatchAdapter(_Adapter):
    """An :class:`_Adapter` for an observer with ``on_samples(ts, us)``: batches go to it."""

    def on_samples(self, ts, us) -> None:
        self.observer.on_samples(ts, us)


def observe(system, observers: list[Observer]) -> list[_Adapter]:
    """Wrap system-level observers for :func:`granplug.ode.solve`'s ``observers=``."""
    return [
        (_BatchAdapter if callable(getattr(o, "on_samples", None)) else _Adapter)(system, o)
        for o in observers
    ]


def sample_times(scenario, observers: list[Observer]) -> np.ndarray:
    """The scenario's sample times plus any times the observers ask for."""
    t_end = scenario.data["run"]["t_end"]
    base = scenario.sample_times()
    if np.ndim(base) == 0:
        n = int(math.floor(t_end / base * (1 + 1e-12))) + 1
        times = base * np.arange(n)
    else:
        times = np.asarray(base, dtype=float)
    extra = np.asarray([t for o in observers for t in o.wanted_times(t_end)], dtype=float)
    # an observer's exact time replaces a grid time a rounding error away (275e-6 vs 0.275e-3)
    tol = 1e-9 * (float(np.min(np.diff(times))) if len(times) > 1 else t_end)
    grid = np.append(times, t_end)
    if len(extra):
        near = np.min(np.abs(grid[:, None] - extra[None, :]), axis=1) <= tol
        grid = grid[~near]
    merged = np.sort(np.concatenate([grid, extra]))
    keep = np.r_[True, np.diff(merged) > tol]
    return merged[keep]


def run_scenario(scenario, out: str | Path | None = None, *, progress: bool | str = "auto"):
    """See :meth:`granplug.scenario.Scenario.run`."""
    system = scenario.build_system()
    problem = scenario.problem(system)
    alg = scenario.algorithm()
    out_dir = Path(out) if out is not None else None
    # observers write files: without an output folder a run writes nothing, so none is attached
    observers = scenario.observers(out_dir) if out_dir is not None else []
    for n, observer in enumerate(observers):
        scenario.check_observer(n, observer, system)
    times = sample_times(scenario, observers)
    keep = scenario.data["run"]["keep_samples"]
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
    try:
        sol = solve(
            problem,
            alg,
            saveat=times,
            observers=observe(system, observers),
            save_samples=keep,
            progress=progress,
        )
    except ObserverError as err:
        if out_dir is not None and err.solution is not None:
            write_outputs(out_dir, scenario, system, err.solution, observers)
        raise
    metrics = write_outputs(out_dir, scenario, system, sol, observers)
    result = RunResult(system, problem, sol, metrics, out_dir)
    if not sol.success:
        raise SolverError(sol.message, t_reached=sol.t_reached, solution=sol)
    return result


def compute_metrics(
    scenario,
    system,
    sol: Solution,
    observers: list[Observer],
    energies: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict:
    """``metrics.json``'s content: front speed, energies, drift, solver statistics, scenario.
    ``energies`` are the kinetic and total energy per sample, if already computed."""
    calls = system_calls(sol)
    m: dict[str, Any] = {
        "title": scenario.title,
        "n_beads": system.n_beads,
        "n_contacts": system.n_contacts,
        "n_wall_contacts": system.n_wall_contacts,
        "retcode": sol.retcode,
        "message": sol.message,
        "t_reached": sol.t_reached,
        "front_speed": None,
        "max_kinetic_energy": None,
        "energy_drift": None,
        "solver": {"name": sol.alg, **sol.stats, **calls},
        "events": [{"t": e.t, "name": e.name, "index": e.index, **e.info} for e in sol.events],
    }
    if len(sol.t) > 1:
        ke, te = energies if energies is not None else _energies(system, sol)
        m["max_kinetic_energy"] = float(np.max(ke))
        m["energy_drift"] = _finite(measures.energy_drift(te, sol.t, [e.t for e in sol.events]))
        if _one_direction(system):
            s = system.strikers[0]
            rows = system.rows_from(s.target, s.direction)
            speed = measures.row_maxima(system.speed(sol.u), rows)
            m["front_speed"] = _finite(measures.front_speed(sol.t, speed, system.geometry.radius))
    for o in observers:
        for key, value in o.result().items():
            if m.get(key) is None:
                m[key] = value
    m["scenario"] = scenario.data
    return m


def _one_direction(system) -> bool:
    """The front speed is defined (MODEL.md) for strikes that share one direction."""
    dirs = {tuple(np.round(s.direction, 12)) for s in system.strikers}
    return len(dirs) == 1


def system_calls(sol: Solution) -> dict:
    calls = getattr(sol.p, "calls", None)
    if calls is None:
        return {}
    return {"rhs_calls": int(calls[0]), "jvp_calls": int(calls[1])}


def _energies(system, sol: Solution) -> tuple[np.ndarray, np.ndarray]:
    if not len(sol.t):
        return np.zeros(0), np.zeros(0)
    return (np.atleast_1d(system.kinetic_energy(sol.u)), np.atleast_1d(system.total_energy(sol.u)))


def write_outputs(out_dir, scenario, system, sol, observers) -> dict:
    """Write ``solution.npz`` and ``metrics.json`` into ``out_dir`` (if not None)."""
    energies = _energies(system, sol)
    metrics = compute_metrics(scenario, system, sol, observers, energies)
    if out_dir is None:
        return metrics
    rows = (
        system.rows_from(system.strikers[0].target, system.strikers[0].direction)
        if system.strikers
        else np.full(system.n_beads, -1)
    )
    np.savez(
        out_dir / "solution.npz",
        t=sol.t,
        position=system.geometry.sites,
        displacement=system.displacement(sol.u),
        velocity=system.velocity(sol.u),
        kinetic_energy=energies[0],
        total_energy=energies[1],
        material=np.array([m.name for m in system.bead_materials]),
        row=rows,
    )
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, default=_json))
    return metrics


def _finite(x: float) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def _json(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return str(obj)
