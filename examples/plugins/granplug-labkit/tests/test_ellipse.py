"""The ellipse region: which bead centres it holds, counted by hand, and a scenario naming it
run through the installed entry point."""

from __future__ import annotations

import json
import math

import granplug
import numpy as np
import pytest
from granplug.app.cli import main
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict

R = 9.025e-3


def ellipse(**options):
    return get_plugins().get("region", "ellipse")(**options)


def test_the_ellipse_is_registered_by_the_installed_package(capsys):
    entry = get_plugins().registries["region"].entry("ellipse")
    assert (entry.plugin, entry.distribution) == ("labkit", "granplug-labkit")
    assert main(["plugins"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()]
    assert ["region", "ellipse", "labkit", "granplug-labkit", "0.1.0"] in rows


def test_ellipse_holds_the_points_inside_it():
    # semi-axes 2 (turned to 30° from +x) and 1 about (1, -1)
    e = ellipse(centre=[1.0, -1.0], semi_axes=[2.0, 1.0], angle=30.0)
    u = np.array([math.cos(math.pi / 6), math.sin(math.pi / 6)])
    w = np.array([-u[1], u[0]])
    c = np.array([1.0, -1.0])
    points = np.array([c, c + 1.99 * u, c + 2.01 * u, c + 0.99 * w, c + 1.01 * w, c + 1.5 * w])
    np.testing.assert_array_equal(e.contains(points), [True, True, False, True, False, False])
    (line,) = e.outline(((-5.0, -5.0), (5.0, 5.0)))
    d = line - c
    np.testing.assert_allclose((d @ u / 2.0) ** 2 + (d @ w) ** 2, 1.0)


@pytest.mark.parametrize(("angle", "count"), [(0.0, 5 + 2 * 4), (90.0, 3 + 2 * 2 + 2 * 1)])
def test_an_ellipse_on_the_lattice_holds_the_beads_counted_by_hand(angle, count):
    """Semi-axes 4.5R and 2.5R about the centre bead of a hexagon of 5. Along x: the middle
    row's beads with |x| < 4.5R (5) and, in the rows at y = ±√3R, |x| < 4.5R·√(1 − 3/6.25)
    = 3.2R (4 each). Turned upright: |x| < 2.5R in the middle row (3), |x| < 2.3R at ±√3R (2
    each), |x| < 1.6R at ±2√3R (1 each)."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "materials": {
                "regions": [
                    {
                        "shape": "ellipse",
                        "material": "polycarbonate",
                        "semi_axes": [4.5 * R, 2.5 * R],
                        "angle": angle,
                    }
                ]
            },
        }
    )
    names = [m.name for m in sc.build_system().bead_materials]
    assert names.count("polycarbonate") == count


def test_a_scenario_with_an_ellipse_runs_through_the_entry_point(tmp_path):
    """An upright polycarbonate ellipse in the paper's steel hexagon, struck on its top edge:
    the run keeps its energy (drift below 1e-4, as the built-in laws do at the default rtol)
    and solution.npz names the ellipse's beads."""
    f = tmp_path / "ellipse.toml"
    f.write_text(
        f"""
[basin]
shape = "hexagon"
size = 6

[[materials.regions]]
shape = "ellipse"
material = "polycarbonate"
semi_axes = [{6.5 * R}, {3.5 * R}]
angle = 90.0

[[strikers]]
kind = "single"
edge = "top"

[run]
t_end = 4e-4
save_every = 1e-5

[[observers]]
kind = "energy"
plot = ""
"""
    )
    out = tmp_path / "out"
    assert main(["run", str(f), "--out", str(out), "--no-progress"]) == 0
    data = np.load(out / "solution.npz")
    x = data["position"]
    inside = (x[:, 0] / (3.5 * R)) ** 2 + (x[:, 1] / (6.5 * R)) ** 2 < 1
    np.testing.assert_array_equal(data["material"], np.where(inside, "polycarbonate", "steel"))
    assert granplug.load_scenario(f).data["materials"]["regions"][0]["shape"] == "ellipse"
    assert json.loads((out / "metrics.json").read_text())["energy_drift"] < 1e-4
