"""The example third-party package examples/plugins/granplug-square, installed into the test
environment (``make install`` does it): found through its entry point, listed by
``granplug plugins``, and its basin, power law and observer used through scenarios.

Skipped, with the reason, when the package is not installed."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

from granplug import ContinuousCallback, Geometry, solve
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.system import SystemBuilder

try:
    DIST = metadata.distribution("granplug-square")
except metadata.PackageNotFoundError:
    DIST = None

pytestmark = pytest.mark.skipif(
    DIST is None,
    reason="the example plugin package is not installed: "
    "pip install -e examples/plugins/granplug-square (make install does it)",
)

SIZE = 6
V0 = 0.4  # m/s


def square_dict(
    law: str = "power", wall_law: str = "wall-power", *, observers=(), **contact
) -> dict:
    """A 6 × 6 square struck at the middle of its top edge, 0.2 ms of it."""
    return {
        "basin": {"shape": "square", "size": SIZE},
        "contact": {"law": law, "wall_law": wall_law, **contact},
        "strikers": [{"kind": "single", "edge": "top", "v0": V0}],
        "run": {"t_end": 2e-4, "save_every": 1e-6},
        "observers": list(observers),
    }


@pytest.fixture(scope="module")
def power_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("square-power")
    sc = scenario_from_dict(square_dict(alpha=1.5, observers=[{"kind": "arrival"}]))
    return sc.run(out, progress=False)


def test_the_package_is_loaded_through_its_entry_point():
    eps = [ep for ep in DIST.entry_points if ep.group == "granplug"]
    assert [(ep.name, ep.value) for ep in eps] == [("square", "granplug_square.plugin")]
    rows = {(r["kind"], r["name"]): r for r in get_plugins().describe()}
    for key in [
        ("basin", "square"),
        ("contact law", "power"),
        ("contact law", "wall-power"),
        ("observer", "arrival"),
    ]:
        assert key in rows, key
        assert rows[key]["distribution"] == "granplug-square"
        assert rows[key]["plugin"] == "square"
        assert rows[key]["version"] == DIST.version


def test_it_shows_up_in_granplug_plugins():
    out = subprocess.run(
        [sys.executable, "-m", "granplug.app.cli", "plugins"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    lines = {tuple(line.split()[:2]): line.split() for line in out.splitlines() if line.strip()}
    for kind, name in [("basin", "square"), ("observer", "arrival")]:
        assert (kind, name) in lines, out
        assert "granplug-square" in lines[kind, name]
    power = [line for line in out.splitlines() if line.split()[2:3] == ["power"]]
    assert power and "granplug-square" in power[0]


def test_a_struck_square_runs_end_to_end(power_run):
    system = power_run.system
    n = SIZE * SIZE
    assert system.n_beads == n
    # square lattice: 2n(n−1) touching pairs plus the striker; 4n wall contacts
    assert system.n_contacts == 2 * SIZE * (SIZE - 1) + 1
    assert system.n_wall_contacts == 4 * SIZE
    assert power_run.solution.retcode == "Success"
    assert power_run.metrics["energy_drift"] < 1e-4
    speed = system.speed(power_run.solution.u)
    top = system.geometry.edge("top")
    struck = top.middle
    assert speed[:, struck].max() > 0.1 * V0
    # the wave runs down the struck column: its bottom bead moved
    column = [
        b
        for b in range(n)
        if np.isclose(system.geometry.sites[b, 0], system.geometry.sites[struck, 0])
    ]
    assert len(column) == SIZE
    assert speed[:, column[0]].max() > 1e-3


def test_alpha_one_and_a_half_is_exactly_hertz(power_run):
    hertz = scenario_from_dict(square_dict("hertz", "wall-hertz")).run(progress=False)
    a, b = power_run.solution, hertz.solution
    np.testing.assert_array_equal(a.t, b.t)
    va, vb = power_run.system.velocity(a.u), hertz.system.velocity(b.u)
    scale = np.max(np.abs(vb))
    assert np.max(np.abs(va - vb)) <= 1e-12 * scale
    np.testing.assert_allclose(
        power_run.system.arrays.pair_k, hertz.system.arrays.pair_k, rtol=1e-15
    )
    np.testing.assert_allclose(
        power_run.system.arrays.wall_k, hertz.system.arrays.wall_k, rtol=1e-15
    )


def test_a_linear_spring_contact_lasts_half_a_period():
    """α = 1: two free beads, one moving at V0 towards the other, separate after
    π·√(μ/k), μ = M/2 the reduced mass and k the spring constant (N/m)."""
    pl = get_plugins()
    steel = pl.get("material", "steel")
    law = pl.get("contact law", "power")(alpha=1.0)
    wall_law = pl.get("contact law", "wall-power")(alpha=1.0)
    r = 9.025e-3
    geometry = Geometry("pair", np.array([[-r, 0.0], [r, 0.0]]), r, [])
    system = SystemBuilder(geometry, [steel, steel], steel, law, wall_law).build()
    assert (system.n_contacts, system.n_wall_contacts) == (1, 0)
    nq = system.nq
    system.u0[nq] = V0  # bead 0 moves towards bead 1 along +x

    k = law.coefficient(steel, r, steel, r)
    mu = steel.sphere_mass(r) / 2.0
    duration = math.pi * math.sqrt(mu / k)

    sites = system.sphere_sites[:2]

    def overlap(t, u, p):
        c = sites + u[:4].reshape(2, 2)
        return 2.0 * r - math.hypot(c[1, 0] - c[0, 0], c[1, 1] - c[0, 1])

    release = ContinuousCallback(
        overlap, lambda integ: integ.terminate(), direction=-1, name="release"
    )
    prob = system.ode_problem((0.0, 3.0 * duration))
    sol = solve(prob, callback=release, rtol=1e-10, atol=1e-16)
    assert sol.retcode == "Terminated"
    assert [e.name for e in sol.events] == ["release"]
    assert sol.events[0].t == pytest.approx(duration, rel=5e-9)  # measured 2.8e-10
    # an elastic collision of equal masses: the velocities are exchanged
    v = system.velocity(sol.u[-1])
    np.testing.assert_allclose(v[:, 0], [0.0, V0], atol=5e-9)  # measured 1.8e-10 m/s


def test_the_arrival_csv_has_one_row_per_bead_and_the_struck_bead_first(power_run):
    path = power_run.out / "arrival.csv"
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    system = power_run.system
    assert len(rows) == system.n_beads
    assert [int(r["bead"]) for r in rows] == list(range(system.n_beads))
    np.testing.assert_allclose(
        [[float(r["x"]), float(r["y"])] for r in rows], system.geometry.sites
    )
    t = np.array([float(r["arrival_time"]) for r in rows])
    struck = system.geometry.edge("top").middle
    assert np.isfinite(t[struck])
    assert t[struck] == np.nanmin(t)
    assert np.sum(np.isfinite(t)) >= 2
    assert power_run.metrics["arrived_beads"] == int(np.sum(np.isfinite(t)))
