"""Beads of their own size (docs/model.md, "Beads of their own size"): the contacts found
against a brute-force search over every pair and every bead–wall couple (a hypothesis fuzz of
basins with random radii), no overlap at t = 0 unless precompressed, masses, coefficients,
strikers and the interior striker from each bead's radius by hand, a head-on collision of two
unequal beads against the analytic Hertz collision, and a struck crystal with a radius spread
against the independent model of tests/independent.py (all pairs, no neighbour list)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from independent import STEEL, R, field_error, hexagon, hexagon_lines, simulate_sizes
from scipy.optimize import brentq
from scipy.special import beta

import granplug
from granplug import Geometry, PluginError, ScenarioError, remake
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.physics.geometry import CONTACT_SKIN, TOUCH
from granplug.physics.system import SystemBuilder

PL = get_plugins()
STEEL_M = PL.get("material", "steel")
PC_M = PL.get("material", "polycarbonate")
HERTZ = PL.get("contact law", "hertz")()
WALL_HERTZ = PL.get("contact law", "wall-hertz")()


def _compliance(e: float, nu: float) -> float:
    return (1 - nu**2) / e


C_STEEL, C_PC = _compliance(193e9, 0.3), _compliance(2.3e9, 0.37)


def _build(geometry: Geometry, mats=None, precompression: float = 0.0, strike: bool = False):
    builder = SystemBuilder(
        geometry,
        mats or [STEEL_M] * geometry.n_beads,
        STEEL_M,
        HERTZ,
        WALL_HERTZ,
        precompression=precompression,
    )
    if strike:
        top = int(np.argmax(geometry.sites[:, 1]))
        builder.add_striker(top, (0.0, -1.0), 0.4)
    return builder.build()


# --- the brute force: every pair, every bead against every wall -----------------------------
def brute_pairs(sites: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(i, j), i < j, in order, of every two beads whose surface gap is within the skin:
    CONTACT_SKIN × the smaller radius plus TOUCH × (R_i + R_j) (docs/model.md)."""
    d = np.linalg.norm(sites[:, None] - sites[None], axis=2)
    gap = d - radii[:, None] - radii[None]
    skin = CONTACT_SKIN * np.minimum(radii[:, None], radii[None])
    skin += TOUCH * (radii[:, None] + radii[None])
    return np.argwhere(np.triu(gap <= skin, 1))


def brute_walls(g: Geometry) -> list[tuple[int, int, float]]:
    """(wall, bead, centre-to-line distance) of every bead on the inner side of a wall, from
    one radius to the skin (CONTACT_SKIN × its radius) away, projecting onto the segment
    (TOUCH × its radius of slack), walls in order and beads by index within a wall."""
    out = []
    radii = g.bead_radii
    for w, wall in enumerate(g.walls):
        p0, p1, n = (np.asarray(v, dtype=float) for v in (wall.start, wall.end, wall.normal))
        length = np.hypot(*(p1 - p0))
        for b, (site, r) in enumerate(zip(g.sites, radii, strict=True)):
            dist = float((site - p0) @ n)
            along = float((site - p0) @ (p1 - p0) / length)
            tol = TOUCH * r
            if -tol < dist - r < CONTACT_SKIN * r + tol and -tol < along < length + tol:
                out.append((w, b, dist))
    return out


def assert_contacts_are_the_brute_force(system, g: Geometry) -> None:
    a = system.arrays
    n_pairs = len(a.pair_i) - len(system.strikers)
    found = np.column_stack([a.pair_i[:n_pairs], a.pair_j[:n_pairs]])
    np.testing.assert_array_equal(found, brute_pairs(g.sites, g.bead_radii).reshape(-1, 2))
    walls = brute_walls(g)
    assert system.wall_index.tolist() == [w for w, _, _ in walls]
    assert a.wall_bead.tolist() == [b for _, b, _ in walls]
    np.testing.assert_array_equal(a.wall_radius, g.bead_radii[a.wall_bead])
    # a touching bead rests at its radius from the wall, a gapped one at its distance, each
    # less the one balancing overlap of a precompressed crystal (0 without)
    dist = np.array([d for _, _, d in walls])
    rest = np.where(dist > a.wall_radius * (1 + TOUCH), dist, a.wall_radius)
    overlap = rest - a.wall_gap
    if len(overlap):
        assert np.ptp(overlap) <= 1e-15 * R
        assert overlap[0] == 0.0 if system.precompression == 0 else overlap[0] > 0


def pair_overlaps(system) -> np.ndarray:
    """Each bead pair's overlap R_i + R_j − |rest| at zero displacements (m)."""
    a = system.arrays
    n_pairs = len(a.pair_i) - len(system.strikers)
    return a.pair_reach[:n_pairs] - np.hypot(*a.pair_rest[:n_pairs].T)


SHAPES = {"hexagon": range(2, 7), "triangle": range(2, 10), "circle": range(3, 14, 2)}


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    shape=st.sampled_from(sorted(SHAPES)),
    size_index=st.integers(0, 5),
    spread=st.one_of(st.just(0.2), st.floats(0.0, 0.2)),
    seed=st.integers(0, 2**32 - 1),
    precompression=st.sampled_from([0.0, 0.0, 1e-4]),
)
def test_a_basin_with_a_radius_spread_finds_the_brute_force_contacts(
    shape, size_index, spread, seed, precompression
):
    sizes = SHAPES[shape]
    size = sizes[size_index % len(sizes)]
    scenario = scenario_from_dict(
        {
            "basin": {"shape": shape, "size": size, "radius_spread": spread, "seed": seed},
            "contact": {"precompression": precompression},
            "run": {"t_end": 1e-5},
        }
    )
    system = scenario.build_system()
    g = system.geometry
    radii = g.bead_radii
    # R(1 − ε), ε on [0, spread]: never larger than R, never overlapping (a dense check)
    assert np.all(radii <= R) and np.all(radii >= R * (1 - spread))
    d = np.linalg.norm(g.sites[:, None] - g.sites[None], axis=2) + np.eye(len(radii)) * 1e3
    assert np.all(d >= (radii[:, None] + radii[None]) * (1 - 1e-12))
    assert_contacts_are_the_brute_force(system, g)
    # every lattice neighbour is a contact, gapped or not: the uniform crystal's count
    uniform = scenario_from_dict({"basin": {"shape": shape, "size": size}}).build_system()
    assert (system.n_contacts, system.n_wall_contacts) == (
        uniform.n_contacts,
        uniform.n_wall_contacts,
    )
    a = system.arrays
    over = pair_overlaps(system)
    gap = np.hypot(*(g.sites[a.pair_j] - g.sites[a.pair_i]).T) - a.pair_reach
    touching = gap <= TOUCH * a.pair_reach
    wall_over = a.wall_radius - a.wall_gap
    if precompression == 0:
        assert np.all(over <= 1e-12 * R) and np.all(wall_over <= 1e-15 * R)
    else:
        # every bond is shortened by δ0 = precompression × R: touching pairs overlap by δ0,
        # gapped ones by δ0 − gap (negative: a gap still open)
        delta0 = precompression * R
        np.testing.assert_allclose(over[touching], delta0, rtol=1e-9, atol=1e-12 * R)
        np.testing.assert_allclose(over[~touching], delta0 - gap[~touching], atol=1e-12 * R)
    # the elastic energy at rest is the Hertz energy (2/5) k δ^{5/2} of the contacts pressed
    pressed = [(a.pair_k, over), (a.wall_k, wall_over)]
    stored = sum(float(np.sum(0.4 * k * np.clip(o, 0, None) ** 2.5)) for k, o in pressed)
    energy = system.kernels.potential(np.zeros(system.nq), system.data)
    assert energy == pytest.approx(stored, rel=1e-9, abs=1e-30)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    size=st.integers(2, 5),
    low=st.floats(0.3, 1.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_radii_on_lattice_sites_find_the_brute_force_contacts(size, low, seed):
    """Radii anywhere in [low·R, R] on the hexagon's sites (gaps beyond the skin too, beads
    left without a contact): the contacts are still exactly the brute force's."""
    g = PL.get("basin", "hexagon")(size=size).geometry()
    radii = R * np.random.default_rng(seed).uniform(low, 1.0, g.n_beads)
    g = Geometry(g.basin, g.sites, g.radius, g.walls, g.edges, g.corners, radii=radii)
    system = _build(g, strike=True)
    assert_contacts_are_the_brute_force(system, g)
    assert np.all(pair_overlaps(system) <= 1e-12 * R)
    # the striker: the target's radius and material, touching the target, placed by it
    s = system.strikers[0]
    assert s.radius == radii[s.target] and s.material == STEEL_M
    centre = system.sphere_sites[s.sphere]
    np.testing.assert_allclose(
        centre, g.sites[s.target] + np.array([0.0, 2 * radii[s.target]]), rtol=0, atol=1e-15
    )
    assert system.arrays.pair_reach[-1] == 2 * radii[s.target]


# --- masses, coefficients and walls from each bead's radius, by hand --------------------------
def test_masses_coefficients_and_walls_come_from_each_bead_s_radius():
    """A big steel bead between a small polycarbonate one and a floor it does not touch:
    M = ρ(4/3)πR³, A = 4/3 (c_i + c_j)^{−1} √(R_iR_j/(R_i+R_j)), B = 4/3 (c_i + c_w)^{−1} √R_i,
    each from the bead's own radius; the small bead's gap to its neighbour and the big bead's
    to the floor are in the contacts, and nothing presses at t = 0."""
    from granplug import Wall

    r1, r2 = R, 0.7 * R
    gap = 0.1 * r2  # within the skin (0.5 × 0.7 R)
    sites = np.array([[0.0, 0.0], [r1 + r2 + gap, 0.0]])
    floor = Wall("floor", (-R, -1.2 * R), (3 * R, -1.2 * R), (0.0, 1.0))  # 0.2 R below bead 0
    g = Geometry("two", sites, R, [floor], radii=np.array([r1, r2]))
    system = _build(g, mats=[STEEL_M, PC_M])
    a = system.arrays
    masses = [8000 * 4 / 3 * math.pi * r1**3, 1200 * 4 / 3 * math.pi * r2**3]
    np.testing.assert_allclose(system.masses, np.repeat(masses, 2), rtol=1e-15)
    a_hand = 4 / 3 / (C_STEEL + C_PC) * math.sqrt(r1 * r2 / (r1 + r2))
    assert a.pair_k.tolist() == [pytest.approx(a_hand, rel=1e-14)]
    assert a.pair_reach.tolist() == [r1 + r2]
    np.testing.assert_allclose(a.pair_rest, [[r1 + r2 + gap, 0.0]], rtol=1e-15)
    assert a.wall_bead.tolist() == [0]
    assert a.wall_k.tolist() == [pytest.approx(4 / 3 / (2 * C_STEEL) * math.sqrt(r1), rel=1e-14)]
    assert a.wall_radius.tolist() == [r1]
    assert a.wall_gap.tolist() == [pytest.approx(1.2 * R, rel=1e-15)]
    assert system.kernels.potential(np.zeros(system.nq), system.data) == 0.0


def test_the_interior_striker_takes_the_removed_bead_s_radius():
    """Each moving wall stands on the removed bead's surface (gap = distance − R_removed from
    its neighbour), has the removed bead's mass, and presses its neighbour by the wall law with
    the neighbour's own radius."""
    d = {
        "basin": {"shape": "hexagon", "size": 4, "radius_spread": 0.1, "seed": 5},
        "strikers": [{"kind": "interior", "site": [0.0, 0.0]}],
    }
    full = scenario_from_dict({"basin": d["basin"]}).build_system().geometry
    centre = full.nearest_site((0.0, 0.0))
    r0 = full.bead_radii[centre]
    system = scenario_from_dict(d).build_system()
    g, a = system.geometry, system.arrays
    assert system.removed_radii.tolist() == [r0]
    assert len(system.moving_walls) == 6
    for k, w in enumerate(system.moving_walls):
        dist = np.hypot(*(g.sites[w.bead] - full.sites[centre]))
        assert a.mwall_gap[k] == pytest.approx(dist - r0, rel=1e-14)
        assert a.mwall_radius[k] == g.bead_radii[w.bead]
        b_hand = 4 / 3 / (2 * C_STEEL) * math.sqrt(g.bead_radii[w.bead])
        assert a.mwall_k[k] == pytest.approx(b_hand, rel=1e-14)
        assert w.mass == pytest.approx(8000 * 4 / 3 * math.pi * r0**3, rel=1e-14)


def test_a_two_bead_collision_of_unequal_beads_is_hertz_s():
    """Steel (R) hits polycarbonate (0.6 R) head on at v = 0.4 m/s: afterwards the velocities
    of an elastic collision, v1 = (m1 − m2)/(m1 + m2) v and v2 = 2 m1/(m1 + m2) v, and the
    contact lasts t_c = 2 (δm/v) (2/5) B(2/5, 1/2), δm = (5μv²/4A)^{2/5}, with the reduced mass
    μ and the reduced radius in A (measured: t_c to 1.5e-10, the velocities to 2.3e-8 v)."""
    r1, r2, v = R, 0.6 * R, 0.4
    g = Geometry("two", np.array([[0.0, 0.0], [r1 + r2, 0.0]]), R, [], radii=np.array([r1, r2]))
    system = _build(g, mats=[STEEL_M, PC_M])
    u0 = system.u0.copy()
    u0[system.nq] = v  # bead 0 moves at v towards bead 1
    prob = remake(system.ode_problem((0.0, 5e-4), rtol=1e-10), u0=u0)
    sol = granplug.solve(prob, dense=True, saveat=[0.0, 5e-4], progress=False)
    m1, m2 = 8000 * 4 / 3 * math.pi * r1**3, 1200 * 4 / 3 * math.pi * r2**3
    mu = m1 * m2 / (m1 + m2)
    a_hand = 4 / 3 / (C_STEEL + C_PC) * math.sqrt(r1 * r2 / (r1 + r2))
    delta_max = (5 * mu * v**2 / (4 * a_hand)) ** 0.4
    t_c = 2 * delta_max / v * 0.4 * beta(0.4, 0.5)

    def overlap(t: float) -> float:
        u = sol(t)
        return -(u[2] - u[0])  # R1 + R2 − |x2 − x1|, the beads on the x axis

    assert brentq(overlap, 0.5 * t_c, 1.5 * t_c, xtol=1e-16) == pytest.approx(t_c, rel=1e-8)
    after = system.velocity(sol.u[-1])
    np.testing.assert_allclose(
        after,
        [[(m1 - m2) / (m1 + m2) * v, 0.0], [2 * m1 / (m1 + m2) * v, 0.0]],
        rtol=0,
        atol=2e-7 * v,
    )


# --- a struck crystal with a radius spread, against the independent model ---------------------
def test_a_struck_crystal_with_a_radius_spread_matches_the_independent_model():
    """The hexagon of 4 beads per edge with a 1% radius spread (gaps up to 0.02 R = 180 µm,
    twenty times the strike's peak overlap), struck on its top edge at 0.4 m/s for 1 ms: the
    radii follow the documented rule, and the velocity field agrees with the independent model,
    where every pair and every wall line interacts (no neighbour list). granplug at rtol 1e-9;
    measured 6.3e-7. The same strike on equal beads is another wave (measured 1.36)."""
    n, spread, seed, t_end = 4, 0.01, 7, 1e-3
    x, _, top = hexagon(n)
    d = {
        "basin": {"shape": "hexagon", "size": n, "radius_spread": spread, "seed": seed},
        "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
        "run": {"t_end": t_end},
    }
    times = np.linspace(0.0, t_end, 11)

    def run(data):
        system = scenario_from_dict(data).build_system()
        prob = system.ode_problem((0.0, t_end), rtol=1e-9)
        return system, granplug.solve(prob, saveat=times, progress=False)

    system, sol = run(d)
    rule = R * (1 - np.random.default_rng(seed).uniform(0.0, spread, len(x)))
    np.testing.assert_array_equal(system.geometry.bead_radii, rule)  # in site order
    order = [int(np.argmin(np.sum((system.geometry.sites - p) ** 2, axis=1))) for p in x]
    v = simulate_sizes(
        x, rule[order], [STEEL] * len(x), hexagon_lines(n), times, target=top, eta=(0, -1), v0=0.4
    )
    assert field_error(system, sol, x, v) <= 1e-5
    equal, equal_sol = run({**d, "basin": {"shape": "hexagon", "size": n}})
    assert field_error(equal, equal_sol, x, v) > 0.3


# --- what is refused ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("radii", "words"),
    [
        ([R, 1.2 * R], "overlapping beads: 1 pairs closer than the sum of their radii"),
        ([R, 0.5 * R], r"touching no other bead, nor nearer one than the contact skin \(0.5 ×"),
        ([R, -R], "whose radius is not a finite number > 0"),
        ([R, np.nan], "whose radius is not a finite number > 0"),
        ([R, R, R], r"radii of shape \(3,\) for 2 beads"),
    ],
)
def test_radii_that_make_no_crystal_are_refused(radii, words):
    from granplug import Basin, hookimpl
    from granplug.app.plugins import Plugins

    class Pair(Basin):
        name = "pair"

        def geometry(self):
            sites = np.array([[0.0, 0.0], [2 * R, 0.0]])
            return Geometry("pair", sites, R, [], radii=np.array(radii))

    class Plugin:
        @hookimpl
        def register_basins(self, register):
            register(Pair)

    pl = Plugins(entry_points=False)
    pl.add(Plugin(), name="pair-plugin", distribution="pair-dist")
    with pytest.raises(PluginError, match=f"'pair-plugin'.*'pair-dist'.*{words}"):
        scenario_from_dict({"basin": {"shape": "pair"}}, plugins=pl).build_system()


@pytest.mark.parametrize(("key", "value"), [("radius_spread", 0.3), ("seed", -1)])
def test_a_radius_spread_beyond_the_skin_is_refused(key, value):
    with pytest.raises(ScenarioError, match=rf"\[basin\.{key}\] {value} is not allowed"):
        scenario_from_dict({"basin": {"shape": "triangle", key: value}})


def test_the_recording_holds_each_bead_s_radius(tmp_path):
    """The rerun observer logs every bead at its own radius (and load_recording reads them
    back); a crystal of equal beads gives the basin's one radius."""
    base = {
        "strikers": [{"kind": "single", "edge": "top"}],
        "run": {"t_end": 1e-5, "saveat": [0.0, 1e-5]},
        "observers": [{"kind": "rerun"}],
    }
    for basin, out in (
        ({"shape": "hexagon", "size": 3, "radius_spread": 0.1}, tmp_path / "spread"),
        ({"shape": "hexagon", "size": 3}, tmp_path / "equal"),
    ):
        result = scenario_from_dict({**base, "basin": basin}).run(out, progress=False)
        recorded = granplug.load_recording(out / "run.rrd")["radius"]
        np.testing.assert_array_equal(recorded, result.system.geometry.bead_radii)
    assert np.all(recorded == R)
