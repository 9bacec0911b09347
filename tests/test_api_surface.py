"""The public API as a user meets it: api.md's table names every public name, a Solution's
repr is one short line, and an ensemble without a reduction does not claim it failed to
converge."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import granplug
from granplug import EnsembleProblem, ODEProblem, solve

API = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def oscillator(t, u, du, p):
    du[0] = u[1]
    du[1] = -p[0] * u[0]


def test_api_md_table_names_every_public_name():
    text = API.read_text()
    section = text[text.index("## Public names") : text.index("Further public modules")]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "`" in line]
    named = {name for line in rows for name in re.findall(r"`([A-Za-z_]+)`", line)}
    assert named == set(granplug.__all__)


def test_solution_repr_is_one_short_line():
    prob = ODEProblem(oscillator, np.array([1.0, 0.0]), (0.0, 10.0), np.array([1.0]))
    sol = solve(prob, saveat=1e-3, progress=False)
    text = repr(sol)
    assert "\n" not in text and len(text) < 200
    assert text.startswith("Solution('Success', alg='cvode-adams', 10001 samples, t = 0 … 10, n=2")
    assert "array" not in text


def test_converged_is_none_without_a_reduction():
    prob = ODEProblem(oscillator, np.array([1.0, 0.0]), (0.0, 1.0), np.array([1.0]))
    plain = solve(EnsembleProblem(prob), trajectories=2, progress=False)
    assert plain.stats["converged"] is None and plain.converged is None

    def reduction(u, batch, ix):
        return [*(u or []), *batch], ix.stop >= 2

    reduced = solve(
        EnsembleProblem(prob, reduction=reduction), trajectories=4, batch_size=2, progress=False
    )
    assert reduced.stats["converged"] is True and reduced.stats["trajectories"] == 2


def test_remake_makes_the_default_tolerances_again_for_a_new_span_or_v0():
    from conftest import hexagon_dict

    from granplug import remake
    from granplug.app.scenario import scenario_from_dict

    system = scenario_from_dict(hexagon_dict(11)).build_system()
    prob = system.ode_problem((0.0, 2e-3))
    # a shorter span: the wave reaches fewer beads, the tolerances shrink as for a new problem
    short = remake(prob, tspan=(0.0, 1e-4))
    fresh = system.ode_problem((0.0, 1e-4))
    assert short.kwargs["rtol"] == fresh.kwargs["rtol"] < prob.kwargs["rtol"]
    np.testing.assert_array_equal(short.kwargs["atol"], fresh.kwargs["atol"])
    # v0 doubled in u0: the tolerances of a system struck at 0.8 m/s
    u0 = prob.u0.copy()
    u0[system.nq :] *= 2.0
    faster = remake(prob, u0=u0)
    at_08 = scenario_from_dict(hexagon_dict(11, v0=0.8)).build_system().ode_problem((0.0, 2e-3))
    np.testing.assert_allclose(faster.kwargs["atol"], at_08.kwargs["atol"], rtol=1e-9)
    assert faster.kwargs["rtol"] == pytest.approx(at_08.kwargs["rtol"], rel=1e-12)
    # the same v0 in u0, or given kwargs: nothing is remade
    np.testing.assert_array_equal(
        remake(prob, u0=prob.u0.copy()).kwargs["atol"], prob.kwargs["atol"]
    )
    mine = remake(prob, tspan=(0.0, 1e-4), kwargs={"rtol": 1e-5})
    assert mine.kwargs == {"rtol": 1e-5}
    # a problem that does not say how its tolerances were made keeps them
    plain = ODEProblem(oscillator, np.array([1.0, 0.0]), (0.0, 1.0), kwargs={"rtol": 1e-8})
    assert remake(plain, tspan=(0.0, 5.0)).kwargs == {"rtol": 1e-8}
