"""The interior six-wall striker at the centre of the paper's hexagon: freeze events located by
the integrator, frozen walls that stay frozen, six-fold symmetry, and energy bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import exact

from granplug.app.scenario import scenario_from_dict


@pytest.fixture(scope="module")
def burst():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 11},
            "strikers": [{"kind": "interior", "site": [0.0, 0.0], "v0": 0.4}],
            "run": {"t_end": 2e-3, "save_every": 2e-6},
        }
    )
    res = sc.run(progress=False)
    assert res.solution.retcode == "Success"
    return res.system, res.solution


def test_six_walls_replace_the_centre_bead(burst):
    system, _ = burst
    assert system.n_beads == 330
    assert len(system.moving_walls) == 6
    np.testing.assert_allclose(system.removed_sites, [[0.0, 0.0]], atol=1e-15)
    normals = np.array([w.normal for w in system.moving_walls])
    angles = np.sort(np.degrees(np.arctan2(normals[:, 1], normals[:, 0])) % 360)
    np.testing.assert_allclose(angles, [0, 60, 120, 180, 240, 300], atol=1e-9)


def test_exactly_six_freeze_events_and_walls_stay_frozen(burst):
    system, sol = burst
    freezes = [e for e in sol.events if e.name == "freeze"]
    assert len(freezes) == 6
    assert sorted(e.info["wall"] for e in freezes) == list(range(6))
    nq = system.nq
    # pinned to the root: the affect zeroes the displacement, so u_after says nothing; the
    # state handed to it is at the crossing (measured |u| ≤ 2.2e-19 m, against ~1e-8 m for a
    # freeze a step late), and by symmetry the six walls return together (measured spread
    # 1.8e-16 s at 285.33 µs)
    times = [e.t for e in freezes]
    assert max(times) - min(times) <= 5e-15
    for e in freezes:
        w = system.moving_walls[e.info["wall"]]
        assert abs(e.u_before[w.dof]) <= 5e-18
        assert e.info["velocity"] < 0  # it came back moving inwards
        assert e.u_after[w.dof] == 0.0 and e.u_after[nq + w.dof] == 0.0
        later = sol.t > e.t
        assert later.sum() > 100
        assert np.all(sol.u[later, w.dof] == 0.0)
        assert np.all(sol.u[later, nq + w.dof] == 0.0)


def test_energy_drops_by_the_frozen_walls_kinetic_energy(burst):
    system, sol = burst
    for e in sol.events:
        drop = system.total_energy(e.u_before) - system.total_energy(e.u_after)
        assert drop == pytest.approx(e.info["kinetic_energy"], rel=5e-13)  # measured ≤ 2.0e-14
    # between events the total energy is conserved
    te = system.total_energy(sol.u)
    t_last = max(e.t for e in sol.events)
    before = sol.t < min(e.t for e in sol.events)
    after = sol.t > t_last
    e0 = 6 * 0.5 * system.moving_walls[0].mass * 0.4**2
    assert te[0] == pytest.approx(e0, rel=1e-14)
    assert np.max(np.abs(te[before] - te[0])) / te[0] <= 1e-4
    assert np.max(np.abs(te[after] - te[after][0])) / te[after][0] <= 1e-4


def test_velocity_field_keeps_six_fold_symmetry(burst):
    system, sol = burst
    sites = system.geometry.sites
    c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    rot = np.array([[c, -s], [s, c]])
    rotated = sites @ rot.T
    image = np.array([int(np.argmin(np.sum((sites - p) ** 2, axis=1))) for p in rotated])
    np.testing.assert_allclose(sites[image], rotated, atol=1e-12)
    v = system.velocity(sol.u)
    # the velocity of bead i, turned by 60°, is the velocity of bead image[i]
    v_rot = v @ rot.T
    scale = np.max(np.abs(v))
    assert np.max(np.abs(v[:, image, :] - v_rot)) / scale <= 3e-9  # measured 1.2e-10


def test_bad_interior_sites_are_named():
    from granplug.errors import ScenarioError

    def build(site):
        return scenario_from_dict(
            {
                "basin": {"shape": "hexagon", "size": 5},
                "strikers": [{"kind": "interior", "site": site}],
                "run": {"t_end": 1e-4},
            }
        ).build_system()

    top_middle = [0.0, 4 * math.sqrt(3) * 9.025e-3]
    msg = (
        f"[strikers.0.site] the bead nearest {top_middle} has 4 neighbours, not 6: an interior "
        "striker needs a site inside the crystal, off the boundary"
    )
    with pytest.raises(ScenarioError, match=exact(msg)):
        build(top_middle)
    msg = (
        "[strikers.0.site] no bead within one radius of [1.0, 1.0] (m): the site is outside the "
        "basin"
    )
    with pytest.raises(ScenarioError, match=exact(msg)):
        build([1.0, 1.0])
