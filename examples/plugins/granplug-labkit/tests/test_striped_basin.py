"""The striped basin (two sizes of bead): its packing checked by hand (no overlap, every small
bead touching its four big neighbours, every wall touching the beads it faces), and a strike
run through the installed entry point, as a user's scenario file would."""

from __future__ import annotations

import math

import granplug
import numpy as np
import pytest
from granplug import ScenarioError
from granplug.app.plugins import get_plugins

from granplug_labkit.basin import SMALLEST_RATIO, Striped

R = 9.025e-3  # m

SCENARIO = """\
title = "striped crystal: rows of big and small steel beads, top edge struck"

[basin]
shape = "striped"
size = 6
rows = 5
ratio = 0.5

[[strikers]]
kind = "single"
edge = "top"
v0 = 0.4

[run]
t_end = 3.0e-4
save_every = 1.0e-6
"""


@pytest.mark.parametrize("ratio", [SMALLEST_RATIO, 0.5, 0.6, 0.8, 0.99])
def test_the_packing_touches_where_it_should_and_overlaps_nowhere(ratio):
    n, rows = 5, 7
    g = Striped(size=n, radius=R, rows=rows, ratio=ratio).geometry()
    radii = g.bead_radii
    assert g.n_beads == 4 * n + 3 * (n - 1)
    assert sorted(set(radii.tolist())) == sorted({R, ratio * R})
    d = np.linalg.norm(g.sites[:, None] - g.sites[None], axis=2)
    gap = d - radii[:, None] - radii[None]
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= -1e-12 * R  # nothing overlaps
    touching = np.abs(gap) <= 1e-9 * R
    small = np.nonzero(radii < R)[0]
    big = np.nonzero(radii == R)[0]
    # each small bead sits in a hollow: four big neighbours touching it
    assert all(touching[s, big].sum() == 4 for s in small)
    # each big bead touches its row neighbours (one or two); big beads of rows two apart
    # touch only at the smallest ratio
    big_big = touching[np.ix_(big, big)].sum() // 2
    assert big_big == 4 * (n - 1) + (3 * n if math.isclose(ratio, SMALLEST_RATIO) else 0)
    for wall in g.walls:
        nrm = np.asarray(wall.normal)
        dist = (g.sites - np.asarray(wall.start)) @ nrm
        assert dist.min() == pytest.approx(R, rel=1e-12)  # held beads touch, none beyond
        held = np.isclose(dist, R, rtol=1e-9)
        assert np.all(radii[held] == R)
        expected = n if wall.name in ("top", "bottom") else (rows + 1) // 2
        assert held.sum() == expected


def test_a_strike_on_the_striped_crystal_runs_through_the_entry_point(tmp_path):
    """The basin comes from the installed package (plugin 'labkit'); the run conserves energy
    and each bead weighs ρ(4/3)πr³ of its own radius."""
    (row,) = [r for r in get_plugins().describe() if (r["kind"], r["name"]) == ("basin", "striped")]
    assert (row["plugin"], row["distribution"]) == ("labkit", "granplug-labkit")
    path = tmp_path / "striped.toml"
    path.write_text(SCENARIO)
    result = granplug.load_scenario(path).run(progress=False)
    system = result.system
    n, r = 6, 0.5 * R  # the scenario's size and small radius
    assert system.n_beads == 3 * n + 2 * (n - 1)
    # in-row big pairs, four per small bead, big pairs two rows apart (gap 0.236 R, within
    # the skin) and the striker's
    assert system.n_contacts == 3 * (n - 1) + 4 * 2 * (n - 1) + 2 * n + 1
    assert system.n_wall_contacts == 2 * n + 2 * 3
    masses = system.masses[: 2 * system.n_beads : 2]
    radii = system.geometry.bead_radii
    np.testing.assert_allclose(masses, 8000 * 4 / 3 * math.pi * radii**3, rtol=1e-14)
    assert set(radii.tolist()) == {R, r}
    assert result.metrics["energy_drift"] <= 1e-4  # measured 1.6e-6
    assert result.metrics["max_kinetic_energy"] > 0


def test_a_ratio_whose_big_beads_would_overlap_is_refused():
    with pytest.raises(ScenarioError, match=r"\[striped.ratio\] 0.4 is not allowed"):
        Striped(ratio=0.4)
