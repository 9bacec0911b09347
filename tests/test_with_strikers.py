"""System.with_strikers: the same crystal struck at another speed, without building it again,
is the crystal a scenario with that speed builds: the same initial state, the same delayed
strikes and freezes, the same tolerances, so the same trajectory bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from granplug.app.scenario import scenario_from_dict
from granplug.ode import solve


def build(strikers, size=5, t_end=3e-4):
    return scenario_from_dict(
        {"basin": {"shape": "hexagon", "size": size}, "strikers": strikers, "run": {"t_end": t_end}}
    ).build_system()


def same_run(a, b, t_end=3e-4):
    pa, pb = a.ode_problem((0.0, t_end)), b.ode_problem((0.0, t_end))
    np.testing.assert_array_equal(pa.u0, pb.u0)
    assert pa.kwargs["rtol"] == pb.kwargs["rtol"]
    np.testing.assert_array_equal(pa.kwargs["atol"], pb.kwargs["atol"])
    sa = solve(pa, saveat=2e-5, progress=False)
    sb = solve(pb, saveat=2e-5, progress=False)
    np.testing.assert_array_equal(sa.u, sb.u)
    assert [(e.t, e.name) for e in sa.events] == [(e.t, e.name) for e in sb.events]
    return sa


def test_one_speed_for_a_striker_and_a_delayed_one():
    two = [
        {"kind": "single", "edge": "top", "v0": 0.4},
        {"kind": "single", "edge": "bottom", "v0": 0.4, "at": 1e-4},
    ]
    fast = [{**s, "v0": 0.8} for s in two]
    sol = same_run(build(two).with_strikers(0.8), build(fast))
    assert [e.name for e in sol.events] == ["strike"]  # the delayed one starts at 0.1 ms


def test_one_speed_per_striker():
    two = [
        {"kind": "single", "edge": "top", "v0": 0.4},
        {"kind": "single", "edge": "bottom", "v0": 0.4},
    ]
    other = [{**two[0], "v0": 0.2}, {**two[1], "v0": 0.6}]
    system = build(two).with_strikers([0.2, 0.6])
    assert [s.v0 for s in system.strikers] == [0.2, 0.6]
    same_run(system, build(other))


def test_the_interior_strikers_walls_take_the_speed():
    inner = [{"kind": "interior", "site": [0.0, 0.0], "v0": 0.4}]
    system = build(inner, t_end=1.5e-3).with_strikers(0.6)
    assert {w.v0 for w in system.moving_walls} == {0.6}
    sol = same_run(system, build([{**inner[0], "v0": 0.6}], t_end=1.5e-3), t_end=1.5e-3)
    assert sum(e.name == "freeze" for e in sol.events) == 6


def test_bad_speeds_are_refused():
    system = build([{"kind": "single", "edge": "top", "v0": 0.4}])
    with pytest.raises(ValueError, match="2 speeds for the 1 strikers"):
        system.with_strikers([0.1, 0.2])
    with pytest.raises(ValueError, match="finite speed ≥ 0"):
        system.with_strikers(-1.0)
    with pytest.raises(ValueError, match="finite speed ≥ 0"):
        system.with_strikers(float("nan"))
    assert system.with_strikers(0.4).strikers == system.strikers  # nothing else changes


def test_remake_of_a_scenario_problem_adds_overrides():
    from pathlib import Path

    import granplug
    from granplug import ScenarioProblem

    demo = Path(__file__).resolve().parents[1] / "examples" / "hexagon_edge_strike.toml"
    sp = ScenarioProblem.from_file(demo, overrides={"run.t_end": 1e-4})
    fast = granplug.remake(sp, overrides={"strikers.0.v0": 0.8})
    assert isinstance(fast, ScenarioProblem)
    assert fast.overrides == {"run.t_end": 1e-4, "strikers.0.v0": 0.8}
    assert fast.scenario().build_system().strikers[0].v0 == 0.8
    with pytest.raises(TypeError, match="remake takes an ODEProblem"):
        granplug.remake(object(), tspan=(0.0, 1.0))
