"""The configurations beyond the single edge strike, each against the independent model of
tests/independent.py (its own neighbours, coefficients, strikers, moving walls and freeze
events, on scipy's DOP853 at rtol 1e-11): angled, array and two-striker strikes, a corner of the
triangle, precompression with a delayed strike, other materials (all-polycarbonate, walls of
polycarbonate, a region with a non-unit normal and an offset, a striker on a polycarbonate
bead), and the interior six-wall striker at the centre and off it, freeze times included.

granplug runs at rtol 1e-8 (atol scales with it), where its own error is about 1e-6 of the
velocity field; every bound is set 10-30x above the figure measured for it (in the comment).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import (
    POLYCARBONATE,
    STEEL,
    R,
    field_error,
    hexagon,
    simulate,
    sphere_mass,
    touching_walls,
)

import granplug
from granplug.app.scenario import scenario_from_dict

V0 = 0.4
T_END = 3e-4
PC = POLYCARBONATE


def _run(d: dict, t_end: float = T_END, n_times: int = 7):
    system = scenario_from_dict(d).build_system()
    times = np.linspace(0.0, t_end, n_times)
    prob = system.ode_problem((0.0, t_end), rtol=1e-8)
    sol = granplug.solve(prob, saveat=times, progress=False)
    assert sol.retcode == "Success"
    return system, sol, times


def _hexagon(n: int, strikers: list, t_end: float = T_END, **extra) -> dict:
    return {
        "basin": {"shape": "hexagon", "size": n},
        "strikers": strikers,
        "run": {"t_end": t_end},
        **extra,
    }


X4, WALLS4, TOP4 = hexagon(4)
STEEL4 = [STEEL] * len(X4)


def test_angled_strike_matches_the_independent_model():
    theta = math.radians(30.0)
    eta = (-math.sin(theta), -math.cos(theta))  # the top normal (0, -1) turned clockwise
    system, sol, times = _run(_hexagon(4, [{"kind": "angled", "angle": 30.0, "v0": V0}]))
    v, _, _ = simulate(X4, STEEL4, WALLS4, times, strikers=[dict(target=TOP4, eta=eta, v0=V0)])
    assert field_error(system, sol, X4, v) <= 2e-5  # measured 1.2e-6
    # the mirror-image strike is another wave altogether (measured 1.25)
    mirrored = (math.sin(theta), -math.cos(theta))
    v, _, _ = simulate(X4, STEEL4, WALLS4, times, strikers=[dict(target=TOP4, eta=mirrored, v0=V0)])
    assert field_error(system, sol, X4, v) > 0.5


def test_array_strike_matches_the_independent_model():
    system, sol, times = _run(_hexagon(4, [{"kind": "array", "edge": "top", "v0": V0}]))
    tops = np.nonzero(np.isclose(X4[:, 1], X4[:, 1].max()))[0]
    assert len(tops) == 4
    strikers = [dict(target=int(b), eta=(0.0, -1.0), v0=V0) for b in tops]
    v, _, _ = simulate(X4, STEEL4, WALLS4, times, strikers=strikers)
    assert field_error(system, sol, X4, v) <= 1e-5  # measured 5.0e-7


def test_two_strikers_match_the_independent_model():
    strikers = [
        {"kind": "single", "edge": "top", "v0": V0},
        {"kind": "single", "edge": "bottom", "v0": 0.3},
    ]
    system, sol, times = _run(_hexagon(4, strikers))
    bottom = int(np.argmin(X4[:, 1] + 1e-6 * np.abs(X4[:, 0])))
    ref = [dict(target=TOP4, eta=(0.0, -1.0), v0=V0), dict(target=bottom, eta=(0.0, 1.0), v0=0.3)]
    v, _, _ = simulate(X4, STEEL4, WALLS4, times, strikers=ref)
    assert field_error(system, sol, X4, v) <= 2e-5  # measured 1.0e-6


def test_corner_of_the_triangle_matches_the_independent_model():
    n = 6
    x = np.array(
        [
            ((m - (n - k - 1) / 2) * 2 * R, k * math.sqrt(3) * R)
            for k in range(n)
            for m in range(n - k)
        ]
    )
    x -= x.mean(axis=0)
    apex = x[-1]
    lines = [
        ((0.0, 1.0), x[0]),
        ((math.sqrt(3) / 2, -0.5), apex),
        ((-math.sqrt(3) / 2, -0.5), apex),
    ]
    d = {
        "basin": {"shape": "triangle", "size": n},
        "strikers": [{"kind": "corner", "corner": "top", "v0": V0}],
        "run": {"t_end": T_END},
    }
    system, sol, times = _run(d)
    eta = -apex / np.hypot(*apex)  # the apex's bisector points at the centroid
    v, _, _ = simulate(
        x,
        [STEEL] * len(x),
        touching_walls(x, lines),
        times,
        strikers=[dict(target=len(x) - 1, eta=eta, v0=V0)],
    )
    assert field_error(system, sol, x, v) <= 1e-5  # measured 5.7e-7


@pytest.mark.parametrize("at", [0.0, 5e-5])
def test_precompressed_strike_matches_the_independent_model(at):
    """δ0 = 1e-4 R: the independent model shrinks the lattice to spacing 2R − δ0 and derives the
    walls' balancing overlap itself; the delayed strike starts touching its target's position
    at that instant."""
    strike = {"kind": "single", "edge": "top", "v0": V0, "at": at}
    d = _hexagon(4, [strike], contact={"precompression": 1e-4})
    system, sol, times = _run(d, n_times=13)
    v, _, _ = simulate(
        X4,
        STEEL4,
        WALLS4,
        times,
        strikers=[dict(target=TOP4, eta=(0.0, -1.0), v0=V0, at=at)],
        delta0=1e-4 * R,
    )
    assert field_error(system, sol, X4, v) <= 1e-4  # measured 4.2e-6 (at 0), 3.5e-6 (at 50 µs)


@pytest.mark.parametrize(
    ("materials", "beads", "wall"),
    [
        ({"beads": "polycarbonate"}, "all", STEEL),
        ({"walls": "polycarbonate"}, "none", PC),
        # normal [0, 3] is normalised; offset 1.5·√3R puts the top two rows (9 beads) in the
        # region, so the striker is a polycarbonate sphere on a polycarbonate bead
        (
            {
                "regions": [
                    {
                        "material": "polycarbonate",
                        "normal": [0.0, 3.0],
                        "offset": 1.5 * math.sqrt(3) * R,
                    }
                ]
            },
            "top two rows",
            STEEL,
        ),
    ],
    ids=["all-polycarbonate", "polycarbonate-walls", "region-offset-normal"],
)
def test_other_materials_match_the_independent_model(materials, beads, wall):
    d = _hexagon(4, [{"kind": "single", "edge": "top", "v0": V0}], materials=materials)
    system, sol, times = _run(d)
    if beads == "all":
        mats = [PC] * len(X4)
    elif beads == "none":
        mats = STEEL4
    else:
        mats = [PC if p[1] > 1.5 * math.sqrt(3) * R else STEEL for p in X4]
        assert sum(m is PC for m in mats) == 4 + 5
    order = [int(np.argmin(np.hypot(*(system.geometry.sites - p).T))) for p in X4]
    assert [system.bead_materials[k].name for k in order] == [m_name(m) for m in mats]
    (s,) = system.strikers
    assert s.material.name == m_name(mats[TOP4])
    v, _, _ = simulate(
        X4, mats, WALLS4, times, strikers=[dict(target=TOP4, eta=(0.0, -1.0), v0=V0)], wall_mat=wall
    )
    # measured 2.6e-7 (all PC), 6.6e-7 (PC walls), 1.5e-7 (region); steel walls instead of
    # PC ones under an all-PC crystal differ by 1.8e-2
    assert field_error(system, sol, X4, v) <= 1e-5


def m_name(m) -> str:
    return "polycarbonate" if m is PC else "steel"


def _interior_reference(x, walls, site, times):
    """The independent model of an interior strike: the bead at ``site`` removed, six walls of
    its mass starting at v0 towards its neighbours."""
    c = int(np.argmin(np.hypot(*(x - site).T)))
    keep = np.array([k for k in range(len(x)) if k != c])
    xi = x[keep]
    wi = [(int(np.nonzero(keep == b)[0][0]), nrm) for b, nrm in walls]
    near = [k for k in range(len(xi)) if abs(math.hypot(*(xi[k] - x[c])) - 2 * R) < 1e-9]
    assert len(near) == 6
    moving = [
        dict(bead=k, normal=(xi[k] - x[c]) / (2 * R), v0=V0, mass=sphere_mass(STEEL), mat=STEEL)
        for k in near
    ]
    v, _, freezes = simulate(xi, [STEEL] * len(xi), wi, times, moving=moving)
    return xi, v, freezes


@pytest.mark.parametrize(
    ("n", "site", "t_end", "bound", "time_bound"),
    [
        # measured 8.9e-7 and 2.4e-12 s (the six freezes at 250.65 µs)
        (4, (0.0, 0.0), 3.2e-4, 2e-5, 5e-11),
        # measured 1.8e-6 and 1.6e-10 s (freezes at 250.7, 275.2 (2), 285.3 (3) µs)
        (5, (2 * R, 0.0), 3.2e-4, 4e-5, 3e-9),
    ],
    ids=["centre", "off-centre"],
)
def test_interior_strike_and_its_freezes_match_the_independent_model(
    n, site, t_end, bound, time_bound
):
    x, walls, _ = hexagon(n)
    d = _hexagon(n, [{"kind": "interior", "site": list(site), "v0": V0}], t_end)
    system, sol, times = _run(d, t_end, n_times=9)
    xi, v, freezes = _interior_reference(x, walls, np.asarray(site), times)
    assert field_error(system, sol, xi, v) <= bound
    got = sorted(e.t for e in sol.events if e.name == "freeze")
    want = sorted(t for t, _, _ in freezes)
    assert len(got) == len(want) == 6
    np.testing.assert_allclose(got, want, rtol=0, atol=time_bound)
    # each wall froze at its root: displacement zero to rounding (measured ≤ 6.6e-19 m,
    # against 1e-8 m for a freeze one 0.1 µs step late at the walls' ~0.1 m/s)
    for e in sol.events:
        w = system.moving_walls[e.info["wall"]]
        assert abs(e.u_before[w.dof]) <= 1e-17
        assert e.info["velocity"] == pytest.approx(e.u_before[system.nq + w.dof], rel=1e-15)


def test_the_centre_burst_freezes_all_six_walls_at_one_time():
    d = _hexagon(4, [{"kind": "interior", "site": [0.0, 0.0], "v0": V0}], 6e-4)
    _, sol, _ = _run(d, 6e-4, n_times=13)
    times = [e.t for e in sol.events]
    assert len(times) == 6
    # symmetry: one time for the six (measured spread 3.9e-17 s at 250.65 µs)
    assert max(times) - min(times) <= 1e-15


# --- symmetries of the circle and of the triangle's interior burst ------------------------------
def _rotation(degrees: float) -> np.ndarray:
    a = math.radians(degrees)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _symmetry_error(res, m: np.ndarray) -> float:
    """max |v(image(i)) − M v(i)| over beads and samples, relative to max |v|, where image(i)
    is the bead at M x_i (M orthogonal: a mirror or a rotation about the origin)."""
    system = res.system
    sites = system.geometry.sites
    images = sites @ m.T
    image = np.array([int(np.argmin(np.hypot(*(sites - p).T))) for p in images])
    np.testing.assert_allclose(sites[image], images, atol=1e-12 * R)
    v = system.velocity(res.solution.u)
    return float(np.max(np.abs(v[:, image, :] - v @ m.T)) / np.max(np.abs(v)))


MIRROR_X = np.diag([-1.0, 1.0])
MIRROR_Y = np.diag([1.0, -1.0])


@pytest.mark.parametrize(
    ("shape", "size", "striker", "symmetries", "bound"),
    [
        # measured 3.6e-14
        ("circle", 15, {"kind": "single", "edge": "bottom"}, [MIRROR_X], 1e-12),
        # measured 3.1e-13, 3.7e-13
        ("circle", 15, {"kind": "interior", "site": [0.0, 0.0]}, [MIRROR_X, MIRROR_Y], 1e-11),
        # measured 1.5e-13 (mirror) and 1.9e-12 (the 120° turn about the centroid bead)
        (
            "triangle",
            7,
            {"kind": "interior", "site": [0.0, 0.0]},
            [MIRROR_X, _rotation(120)],
            3e-11,
        ),
    ],
    ids=["circle-bottom", "circle-interior", "triangle-interior"],
)
def test_circle_and_triangle_strikes_keep_their_symmetries(shape, size, striker, symmetries, bound):
    sc = scenario_from_dict(
        {
            "basin": {"shape": shape, "size": size},
            "strikers": [{**striker, "v0": V0}],
            "run": {"t_end": 5e-4, "save_every": 1e-6},
        }
    )
    res = sc.run(progress=False)
    sites = res.system.geometry.sites
    rim = np.hypot(*sites.T) > 0.7 * np.hypot(*sites.T).max()
    assert np.max(res.system.speed(res.solution.u)[:, rim]) > 0.1 * V0  # measured ≥ 0.15 m/s
    for m in symmetries:
        assert _symmetry_error(res, m) <= bound
    if striker["kind"] == "interior":
        assert len(res.solution.events) == 6  # every wall came back and froze
    assert res.metrics["energy_drift"] <= 1e-4  # measured 1.5e-5, 3.4e-5, 3.8e-5
