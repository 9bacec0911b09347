"""granplug-square's own tests: the square basin's geometry, the power law's functions and
coefficients, the arrival observer, and a scenario run through the installed entry point."""

from __future__ import annotations

import csv
import math
from importlib import metadata
from pathlib import Path

import granplug
import numpy as np
import pytest
from granplug import Material, ScenarioError

from granplug_square import Arrival, Power, Square, WallPower, power_functions

# The README's scenario. It is not kept as a .toml file under examples/: granplug's own test
# suite runs every .toml file there as one of its scenarios.
SCENARIO = """\
title = "square packing, top edge struck, power law"

[basin]
shape = "square"
size = 6

[contact]
law = "power"
wall_law = "wall-power"
alpha = 1.5

[[strikers]]
kind = "single"
edge = "top"
v0 = 0.4

[run]
t_end = 2.0e-4
save_every = 1.0e-6

[[observers]]
kind = "arrival"
threshold = 1.0e-3
"""
STEEL = Material("test-steel", 7900.0, 193e9, 0.3)
R = 9.025e-3  # m


# --- the basin ------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 6])
def test_square_sites_edges_corners_and_walls(n):
    g = Square(size=n, radius=R).geometry()
    assert g.basin == "square" and g.n_beads == n * n
    np.testing.assert_allclose(g.sites.mean(axis=0), 0.0, atol=1e-15)
    # nearest neighbours at exactly 2R, nobody closer: no overlaps, nobody alone
    d = np.linalg.norm(g.sites[:, None] - g.sites[None], axis=2)
    np.fill_diagonal(d, np.inf)
    np.testing.assert_allclose(d.min(axis=1), 2 * R, rtol=1e-12)
    touching = np.isclose(d, 2 * R, rtol=1e-9).sum()
    assert touching == 2 * 2 * n * (n - 1)  # each pair counted twice
    assert set(g.edges) == {"top", "bottom", "left", "right"}
    assert set(g.corners) == {"upper-left", "upper-right", "lower-left", "lower-right"}
    half = (n - 1) * R
    for name, axis, value in [
        ("top", 1, half),
        ("bottom", 1, -half),
        ("left", 0, -half),
        ("right", 0, half),
    ]:
        edge = g.edge(name)
        assert len(edge.beads) == n
        np.testing.assert_allclose(g.sites[list(edge.beads), axis], value, atol=1e-15)
        # the inward normal points at the centre
        assert np.dot(edge.normal, -g.sites[edge.middle]) > 0
    for corner in g.corners.values():
        assert math.hypot(*corner.direction) == pytest.approx(1.0)
        assert np.dot(corner.direction, g.sites[corner.bead]) < 0
    assert g.corner("upper-left").bead == g.edge("top").beads[0] == g.edge("left").beads[-1]
    for wall in g.walls:
        assert math.hypot(*wall.normal) == pytest.approx(1.0)
        edge = g.edge(wall.name)
        # every bead of the edge is one radius in front of its wall
        rel = g.sites[list(edge.beads)] - np.asarray(wall.start)
        np.testing.assert_allclose(rel @ np.asarray(wall.normal), R, rtol=1e-12)


def test_an_unknown_edge_lists_the_square_edges():
    g = Square(size=3).geometry()
    with pytest.raises(ScenarioError, match="top, bottom, left, right"):
        g.edge("upper-left")


# --- the power law --------------------------------------------------------------------------
@pytest.mark.parametrize("alpha", [1.0, 1.25, 1.5, 2.0, 3.0])
def test_force_is_the_derivative_of_the_potential(alpha):
    force, potential, stiffness = power_functions(alpha)
    k = 1.0e9
    for delta in [1e-7, 1e-6, 1e-5]:
        h = 1e-4 * delta
        du = (potential(delta + h, k) - potential(delta - h, k)) / (2 * h)
        df = (force(delta + h, k) - force(delta - h, k)) / (2 * h)
        assert force(delta, k) == pytest.approx(k * delta**alpha, rel=1e-13)
        assert du == pytest.approx(force(delta, k), rel=1e-7)
        assert df == pytest.approx(stiffness(delta, k), rel=1e-7)
        assert potential(delta, k) == pytest.approx(
            k * delta ** (alpha + 1) / (alpha + 1), rel=1e-13
        )


def test_functions_are_built_once_per_exponent():
    """granplug compiles one kernel per set of law functions: laws with one α share them."""
    assert Power(alpha=2.0).functions() == Power(alpha=2.0).functions()
    assert Power(alpha=2.0).functions() == WallPower(alpha=2.0).functions()
    assert Power(alpha=2.0).functions() != Power(alpha=1.0).functions()
    assert Power().alpha == 1.5


def test_coefficients_are_hertz():
    a = Power().coefficient(STEEL, R, STEEL, R)
    b = WallPower().coefficient(STEEL, R, STEEL)
    compliance = 2 * (1 - 0.3**2) / 193e9
    assert a == pytest.approx(4 / 3 / compliance * math.sqrt(R / 2), rel=1e-15)
    assert b == pytest.approx(4 / 3 / compliance * math.sqrt(R), rel=1e-15)


def test_alpha_below_one_is_refused():
    with pytest.raises(ScenarioError, match="alpha.*≥ 1"):
        Power(alpha=0.5)


# --- the observer ---------------------------------------------------------------------------
class _System:
    def __init__(self, n):
        self.n_beads = n
        self.geometry = Square(size=2).geometry()


class _State:
    def __init__(self, speed):
        self.speed = np.asarray(speed, dtype=float)


def test_arrival_interpolates_between_samples_and_writes_nan_for_never(tmp_path):
    obs = Arrival(out=tmp_path, threshold=1.0)
    obs.on_start(_System(4), None)
    obs.on_sample(0.0, _State([2.0, 0.0, 0.0, 0.0]))  # bead 0 is already moving
    obs.on_sample(1.0, _State([2.0, 0.5, 0.0, 0.0]))
    obs.on_sample(2.0, _State([0.0, 3.0, 0.0, 0.5]))  # bead 1 crosses 1 m/s at t = 1.2 s
    obs.on_sample(3.0, _State([0.0, 0.0, 2.0, 0.0]))
    obs.on_finish(None)
    with (tmp_path / "arrival.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    t = [float(r["arrival_time"]) for r in rows]
    assert t[:3] == [0.0, pytest.approx(1.2), pytest.approx(2.5)]
    assert math.isnan(t[3])
    assert obs.result() == {"arrived_beads": 3}


# --- through granplug -----------------------------------------------------------------------
def test_registered_through_the_entry_point():
    dist = metadata.distribution("granplug-square")
    eps = [ep for ep in dist.entry_points if ep.group == "granplug"]
    assert [ep.value for ep in eps] == ["granplug_square.plugin"]


@pytest.fixture
def example(tmp_path):
    path = tmp_path / "square_edge_strike.toml"
    path.write_text(SCENARIO)
    return path


def test_the_readme_scenario_is_the_tested_one():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert SCENARIO in readme


def test_the_example_scenario_runs(example, tmp_path):
    out = tmp_path / "out"
    result = granplug.load_scenario(example).run(out, progress=False)
    system = result.system
    assert system.n_beads == 36 and system.n_wall_contacts == 24
    assert result.metrics["energy_drift"] < 1e-4
    with (out / "arrival.csv").open() as fh:
        t = np.array([float(r["arrival_time"]) for r in csv.DictReader(fh)])
    assert len(t) == 36
    struck = system.geometry.edge("top").middle
    assert t[struck] == np.nanmin(t)
    # a square packing struck square-on: the wave stays in the struck column
    column = np.isclose(system.geometry.sites[:, 0], system.geometry.sites[struck, 0])
    assert np.all(np.isfinite(t[column]))
    # and reaches its beads in order, top to bottom
    order = np.argsort(-system.geometry.sites[column, 1])
    assert np.all(np.diff(t[column][order]) > 0)


def test_alpha_reaches_the_laws_from_the_contact_table(example):
    sc = granplug.load_scenario(example, overrides={"contact.alpha": 2.0})
    system = sc.build_system()
    assert system.pair_law.alpha == system.wall_law.alpha == 2.0
    with pytest.raises(ScenarioError, match=r"contact\.alpha"):
        granplug.load_scenario(example, overrides={"contact.alpha": 0.5})
