"""The three built-in basins: bead and wall-contact counts of the paper's crystals, the circle's
wall rules of §3.3 one by one, geometric invariants every basin must satisfy, edge and corner
errors, and short strikes that conserve energy and keep the triangle's mirror symmetry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import exact
from scipy.spatial import cKDTree

from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.errors import ScenarioError

R = 9.025e-3
S3 = math.sqrt(3.0)
SIX = np.array([(2.0, 0.0), (1.0, S3), (-1.0, S3), (-2.0, 0.0), (-1.0, -S3), (1.0, -S3)])

# The paper's circle (43 beads in the middle row): bead counts of rows k = 0 (middle) .. 24 (top),
# from m² + 3k² ≤ 42² with m ≡ k (mod 2); the bottom half mirrors it.
CIRCLE_43_UPPER = [
    43,
    42,
    41,
    42,
    41,
    42,
    41,
    40,
    39,
    40,
    39,
    38,
    37,
    36,
    35,
    34,
    31,
    30,
    29,
    26,
    23,
    22,
    17,
    14,
    7,
]


def geometry(shape: str, size: int):
    return get_plugins().get("basin", shape)(size=size).geometry()


def build(shape: str, size: int):
    return scenario_from_dict({"basin": {"shape": shape, "size": size}}).build_system()


def neighbour_pairs(sites: np.ndarray) -> np.ndarray:
    return cKDTree(sites).query_pairs(2 * R * (1 + 1e-9), output_type="ndarray")


def wall_touches(system) -> list[list[np.ndarray]]:
    """Per bead, the inward normals of the walls it touches at t = 0."""
    touches: list[list[np.ndarray]] = [[] for _ in range(system.n_beads)]
    for b, nrm in zip(system.arrays.wall_bead, system.arrays.wall_normal, strict=True):
        touches[int(b)].append(np.asarray(nrm))
    return touches


def occupied(sites: np.ndarray) -> set[tuple[int, int]]:
    """Sites as integer lattice coordinates (x / R, y / (√3R)), for exact neighbour look-ups."""
    return {(round(x / R), round(y / (S3 * R))) for x, y in sites}


# --- counts ------------------------------------------------------------------------------------


def expected_counts(shape: str, size: int) -> tuple[int, int]:
    """(beads, wall contacts) by rule: the hexagon 3n(n−1)+1 beads, n on each of 6 edges (a
    corner bead on two); the triangle n(n+1)/2 beads, n on each of 3 edges; the circle its site
    rule and the walls §3.3 gives each bead (re-derived below)."""
    if shape == "hexagon":
        return 3 * size * (size - 1) + 1, 6 * size
    if shape == "triangle":
        return size * (size + 1) // 2, 3 * size
    return circle_count(size), sum(len(w) for w in expected_circle_walls(geometry(shape, size)))


@pytest.mark.parametrize(
    ("shape", "size", "paper"),
    [("hexagon", 11, (331, 66)), ("triangle", 21, (231, 63)), ("circle", 43, (1615, None))],
)
def test_paper_counts(shape, size, paper):
    system = build(shape, size)
    beads, walls = expected_counts(shape, size)
    assert (system.n_beads, system.n_wall_contacts) == (beads, walls)
    assert beads == paper[0] and walls == (paper[1] or walls)  # the paper's figures


@pytest.mark.parametrize("size", [13, 15, 27])
def test_small_circle_counts(size):
    system = build("circle", size)
    assert (system.n_beads, system.n_wall_contacts) == expected_counts("circle", size)


def test_triangle_rows_and_corners():
    g = geometry("triangle", 21)
    ys = np.unique(np.round(g.sites[:, 1] / (S3 * R), 9))
    counts = [int(np.sum(np.isclose(g.sites[:, 1], y * S3 * R, atol=1e-9 * R))) for y in ys]
    assert counts == list(range(21, 0, -1))
    system = build("triangle", 21)
    touches = wall_touches(system)
    # 21 beads on each of 3 edges = 63: each corner bead lies on two edges, hence two walls.
    for name, corner in g.corners.items():
        assert len(touches[corner.bead]) == 2, name
        bisector = sum(touches[corner.bead])
        np.testing.assert_allclose(
            corner.direction, bisector / np.linalg.norm(bisector), atol=1e-12
        )
        np.testing.assert_allclose(
            corner.direction,
            -g.sites[corner.bead] / np.linalg.norm(g.sites[corner.bead]),
            atol=1e-12,
        )
    assert g.sites[g.corners["top"].bead][1] == pytest.approx(np.max(g.sites[:, 1]))
    assert sum(len(t) for t in touches) == 63


# --- the circle's wall rules (§3.3) -------------------------------------------------------------


def circle_rows(g) -> dict[int, np.ndarray]:
    """Row k -> bead indices of that row, left to right."""
    ks = np.round(g.sites[:, 1] / (S3 * R)).astype(int)
    return {int(k): np.nonzero(ks == k)[0][np.argsort(g.sites[ks == k, 0])] for k in np.unique(ks)}


def test_circle_sites_follow_the_site_rule():
    g = geometry("circle", 43)
    rows = circle_rows(g)
    assert sorted(rows) == list(range(-24, 25))
    assert [len(rows[k]) for k in range(25)] == CIRCLE_43_UPPER
    assert [len(rows[-k]) for k in range(25)] == CIRCLE_43_UPPER
    np.testing.assert_allclose(g.sites[rows[0][21]], (0.0, 0.0), atol=1e-15)
    dist = np.hypot(*g.sites.T)
    assert np.all(dist <= 42 * R * (1 + 1e-12))
    # No lattice site within the circle is left out: the next site beyond each row end is
    # outside (the rows are symmetric, so the right end suffices).
    for k, row in rows.items():
        x_next = g.sites[row[-1], 0] + 2 * R
        assert math.hypot(x_next, k * S3 * R) > 42 * R


def expected_circle_walls(g) -> list[set[tuple[float, float]]]:
    """The walls §3.3 gives each bead, as a set of rounded inward normals, from the paper's
    words applied to the row counts and the lattice neighbours (independently of the plugin).

    c_k is row k's count, 0 beyond the top and bottom rows.
    tilt: c_k differs by one from both neighbours, monotonically -> the end beads get a wall along
    the lattice line through the row ends; vertical: any other row end, unless c_k is smaller
    than both neighbours; horizontal: a bead with no neighbour above (below) gets a wall above
    (below).
    """
    rows = circle_rows(g)
    sites = occupied(g.sites)

    def count(k: int) -> int:
        return len(rows.get(k, ()))

    want: list[set[tuple[float, float]]] = [set() for _ in range(g.n_beads)]
    for k, row in rows.items():
        c, lo, hi = count(k), count(k - 1), count(k + 1)
        tilt = abs(lo - c) == 1 and abs(hi - c) == 1 and (lo - c) * (c - hi) > 0
        bare = c < lo and c < hi
        for end, sx in ((row[-1], 1.0), (row[0], -1.0)):
            if tilt:
                s = 1.0 if c > hi else -1.0  # rows shortening upwards: the wall faces down
                want[end].add((round(-sx * S3 / 2, 9), round(-s * 0.5, 9)))
            elif not bare:
                want[end].add((-sx, 0.0))
        for b in row:
            m, kk = round(g.sites[b, 0] / R), k
            if (m - 1, kk + 1) not in sites and (m + 1, kk + 1) not in sites:
                want[b].add((0.0, -1.0))
            if (m - 1, kk - 1) not in sites and (m + 1, kk - 1) not in sites:
                want[b].add((0.0, 1.0))
    return want


@pytest.mark.parametrize("size", [15, 43])
def test_circle_walls_follow_the_three_rules(size):
    g = geometry("circle", size)
    system = build("circle", size)
    got = [
        {(round(float(n[0]), 9) + 0.0, round(float(n[1]), 9) + 0.0) for n in t}
        for t in wall_touches(system)
    ]
    want = expected_circle_walls(g)
    assert got == want
    # one wall per rule that applies: no bead touches two walls of the same orientation
    assert sum(len(t) for t in wall_touches(system)) == sum(len(w) for w in want)


def test_circle_43_each_rule_explicitly():
    g = geometry("circle", 43)
    rows = circle_rows(g)
    touches = wall_touches(build("circle", 43))

    def normals(bead):
        return [tuple(np.round(n, 12) + 0.0) for n in touches[bead]]

    # tilt: rows 10..14 hold 39, 38, 37, 36, 35 beads, each one fewer than the row below; their
    # right ends lie on a 60° lattice line and touch one wall along it, facing down-left.
    tilt_n = (round(-S3 / 2, 12), -0.5)
    for k in range(10, 15):
        assert normals(rows[k][-1]) == [tilt_n]
    ends = g.sites[[rows[k][-1] for k in range(10, 15)]]
    np.testing.assert_allclose(np.diff(ends, axis=0), [[-R, S3 * R]] * 4, atol=1e-12)
    # the lower-left tilt run mirrors it, facing up-right
    for k in range(-14, -9):
        assert normals(rows[k][0]) == [(round(S3 / 2, 12), 0.5)]
    # vertical: row 9 (40) is longer than both neighbours (39, 39); row 15 (34) steps down by
    # 3 to row 16 (31), so its end is not on a tilt line; the middle row (43) and the top row.
    for k in (0, 9, 15, 24, -9, -24):
        assert (1.0, 0.0) in normals(rows[k][0]) and (-1.0, 0.0) in normals(rows[k][-1])
    # rows 3 and 5 (42) share one vertical wall across row 4 (41), whose end it does not touch
    (wall,) = [
        w
        for w in g.walls
        if w.normal == (-1.0, 0.0) and w.start[1] < g.sites[rows[3][0], 1] < w.end[1]
    ]
    assert wall.start[1] < g.sites[rows[5][0], 1] < wall.end[1]
    assert wall.start[0] == pytest.approx(42 * R)
    # no end walls: rows 2, 4 (41) and 8 (39) are shorter than both neighbours (42, 42; 40, 40);
    # their end beads sit in a one-bead notch between the longer rows' ends.
    for k in (2, 4, 8, -2, -4, -8):
        assert normals(rows[k][0]) == [] and normals(rows[k][-1]) == []
        assert len(rows[k - 1]) > len(rows[k]) < len(rows[k + 1])
    # horizontal: the whole top row (7) and bottom row; in row 23 (14 beads, x = ±13R .. ±R)
    # under row 24 (7 beads, |x| ≤ 6R) the beads with |x| ≥ 9R have nobody above.
    for b in rows[24]:
        assert (0.0, -1.0) in normals(b)
    for b in rows[-24]:
        assert (0.0, 1.0) in normals(b)
    for b in rows[23]:
        x = g.sites[b, 0]
        assert ((0.0, -1.0) in normals(b)) == (abs(x) > 8 * R)
    assert sum((0.0, -1.0) in normals(b) for b in rows[23]) == 6
    # the step from row 15 (34) to row 16 (31): row 15's end bead has a vertical wall and a
    # horizontal one on top; the bead next to it (x = 31R) is in the inner corner, unwalled.
    assert sorted(normals(rows[15][-1])) == [(-1.0, 0.0), (0.0, -1.0)]
    assert normals(rows[15][-2]) == []


def test_circle_size_must_be_odd():
    msg = "[basin.size] 42 is not allowed: expected an odd integer ≥ 3"
    with pytest.raises(ScenarioError, match=exact(msg)):
        scenario_from_dict({"basin": {"shape": "circle", "size": 42}})
    msg = "[circle.size] 42 is not allowed: expected an odd integer ≥ 3"
    with pytest.raises(ValueError, match=exact(msg)):
        geometry("circle", 42)
    assert get_plugins().get("basin", "circle")().size == 43


def circle_count(size: int) -> int:
    """Sites (m·R, k·√3R) with m ≡ k (mod 2) and m² + 3k² ≤ (size − 1)², counted row by row
    without building them: row k holds the m of one parity in |m| ≤ √((size−1)² − 3k²)."""
    rho2 = (size - 1) ** 2
    total = 0
    for k in range(-math.isqrt(rho2 // 3), math.isqrt(rho2 // 3) + 1):
        top = math.isqrt(rho2 - 3 * k * k)
        top -= (top - k) % 2  # the largest m ≤ top of row k's parity
        total += top + 1  # m = -top, -top + 2, ..., top
    return total


def test_circle_count_rule_matches_the_built_circles():
    assert [circle_count(s) for s in (13, 15, 27, 43)] == [
        geometry("circle", s).n_beads for s in (13, 15, 27, 43)
    ]
    assert circle_count(43) == 2 * sum(CIRCLE_43_UPPER) - CIRCLE_43_UPPER[0] == 1615


def test_a_million_bead_circle_by_the_count_rule():
    # size 1051 is the largest odd size under a million beads (the rule, nothing built)
    assert circle_count(1051) == 999_853
    assert circle_count(1051) < 1_000_000 < circle_count(1053)


@pytest.mark.slow
def test_circle_scales_to_a_million_beads():
    g = geometry("circle", 1051)
    assert g.n_beads == circle_count(1051)
    assert len(g.walls) < 5000
    assert np.abs(np.mean(g.sites, axis=0)).max() < 1e-12


# --- invariants of every basin -------------------------------------------------------------------

BASINS = [
    ("hexagon", 11),
    ("hexagon", 4),
    ("triangle", 21),
    ("triangle", 6),
    ("circle", 43),
    ("circle", 15),
    ("circle", 13),
    ("circle", 27),
]


@pytest.fixture(scope="module", params=BASINS, ids=[f"{s}-{n}" for s, n in BASINS])
def basin(request):
    shape, size = request.param
    return shape, geometry(shape, size), build(shape, size)


def test_no_beads_overlap_and_all_are_connected(basin):
    _, g, _ = basin
    tree = cKDTree(g.sites)
    assert len(tree.query_pairs(2 * R * (1 - 1e-9))) == 0
    pairs = neighbour_pairs(g.sites)
    degree = np.bincount(pairs.ravel(), minlength=g.n_beads)
    assert degree.min() >= 2
    assert degree.max() <= 6


def test_origin_is_the_centroid(basin):
    shape, g, _ = basin
    assert np.abs(np.mean(g.sites, axis=0)).max() < 1e-12 * R
    if shape != "triangle":  # hexagon and circle: the centre bead is the origin
        assert np.min(np.hypot(*g.sites.T)) < 1e-15


def test_walls_are_tangent_unit_inward_and_cut_no_bead(basin):
    shape, g, system = basin
    for w in g.walls:
        p0, p1, n = (np.asarray(v, dtype=float) for v in (w.start, w.end, w.normal))
        assert np.hypot(*n) == pytest.approx(1.0, abs=1e-14), w.name
        assert abs(np.dot(p1 - p0, n)) < 1e-12 * R, w.name  # the normal is normal to it
        assert np.dot(-p0, n) > 0, w.name  # the centroid is on the inner side
        # every bead centre is at least one radius from the segment: walls cut no bead
        t = p1 - p0
        s = np.clip((g.sites - p0) @ t / (t @ t), 0.0, 1.0)
        d = np.hypot(*(g.sites - p0 - s[:, None] * t).T)
        assert d.min() >= R * (1 - 1e-9), w.name
        # a convex basin has every bead on the inner side of every wall's whole line (the
        # circle is not convex: the line of a short wall runs through beads further on)
        if shape != "circle":
            assert np.min((g.sites - p0) @ n) > -R * 1e-9, w.name
    # every wall holds a bead, and every contact starts with zero overlap
    assert set(system.wall_index.tolist()) == set(range(len(g.walls)))
    for b, w in zip(system.arrays.wall_bead, system.wall_index, strict=True):
        wall = g.walls[w]
        gap = (g.sites[b] - np.asarray(wall.start)) @ np.asarray(wall.normal)
        assert gap == pytest.approx(R, rel=1e-9)
    np.testing.assert_allclose(system.arrays.wall_gap, R)


def contact_directions(g, system) -> list[list[np.ndarray]]:
    dirs: list[list[np.ndarray]] = [[] for _ in range(g.n_beads)]
    for i, j in neighbour_pairs(g.sites):
        e = (g.sites[j] - g.sites[i]) / (2 * R)
        dirs[i].append(e)
        dirs[j].append(-e)
    for b, n in zip(system.arrays.wall_bead, system.arrays.wall_normal, strict=True):
        dirs[int(b)].append(-np.asarray(n))  # a wall pushes along +n, so it blocks motion along -n
    return dirs


def test_every_bead_is_held(basin):
    """No bead can move, to first order, without pressing on a neighbour or a wall: the
    directions of its contacts leave no angular gap of 180° or more."""
    _, g, system = basin
    for b, dirs in enumerate(contact_directions(g, system)):
        ang = np.sort(np.arctan2(*np.array(dirs)[:, ::-1].T))
        gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
        assert gaps.max() < np.pi - 1e-9, (b, g.sites[b] / R)


def test_boundary_beads_touch_a_wall(basin):
    """A bead with fewer than six neighbours touches a wall, except (circle, by §3.3) a bead
    whose only missing neighbour sits between two present ones: the end of a row shorter than
    both neighbours, or the inner corner of a step. Such a bead is locked in its notch."""
    shape, g, system = basin
    sites = occupied(g.sites)
    touches = wall_touches(system)
    unwalled = []
    for b, (x, y) in enumerate(g.sites):
        m, k = round(x / R), round(y / (S3 * R))
        present = [(m + int(dx), k + round(dy / S3)) in sites for dx, dy in SIX]
        if all(present) or touches[b]:
            continue
        missing = [i for i in range(6) if not present[i]]
        unwalled.append(b)
        assert len(missing) == 1, (b, g.sites[b] / R)
        i = missing[0]
        assert present[(i - 1) % 6] and present[(i + 1) % 6]
    if shape != "circle":
        assert unwalled == []
    elif g.n_beads == 1615:
        # rows shorter than both neighbours (±2, ±4, ±8) leave both ends in a notch, and each
        # step of 3 or more beads between rows (15→16, 18→19, 19→20, 21→22, 22→23, 23→24 and
        # their mirrors) one inner-corner bead on each side
        c = {k: CIRCLE_43_UPPER[abs(k)] for k in range(-24, 25)}
        notches = sum(c[k - 1] > c[k] < c[k + 1] for k in range(-23, 24))
        steps = sum(abs(c[k] - c[k + 1]) >= 3 for k in range(-24, 24))
        assert (notches, steps) == (6, 12)
        assert len(unwalled) == 2 * notches + 2 * steps


def test_edges_are_rows_of_walled_beads(basin):
    _, g, system = basin
    touches = wall_touches(system)
    for name, edge in g.edges.items():
        n = np.asarray(edge.normal)
        assert np.hypot(*n) == pytest.approx(1.0, abs=1e-14), name
        pts = g.sites[list(edge.beads)]
        if len(pts) > 1:
            steps = np.diff(pts, axis=0)
            np.testing.assert_allclose(np.hypot(*steps.T), 2 * R, rtol=1e-9)
            np.testing.assert_allclose(steps @ n, 0.0, atol=1e-12 * R)
        for b in edge.beads:
            assert any(np.allclose(t, n, atol=1e-12) for t in touches[b]), (name, b)
        assert np.dot(-pts[0], n) > 0, name


# --- names: edges and corners --------------------------------------------------------------------


def test_edge_and_corner_names():
    tri = geometry("triangle", 21)
    assert list(tri.edges) == ["bottom", "left", "right"]
    assert list(tri.corners) == ["top", "lower-left", "lower-right"]
    circ = geometry("circle", 43)
    assert {"top", "bottom", "left", "right"} <= set(circ.edges)
    np.testing.assert_allclose(circ.edge("top").normal, (0.0, -1.0))
    np.testing.assert_allclose(circ.edge("bottom").normal, (0.0, 1.0))
    assert len(circ.edge("top").beads) == 7 and circ.corners == {}
    with pytest.raises(ScenarioError, match="no edge 'top'.*bottom, left, right"):
        tri.edge("top")
    with pytest.raises(ScenarioError, match="no corner 'left'.*top, lower-left, lower-right"):
        tri.corner("left")
    with pytest.raises(ScenarioError, match=r"no corner 'top'.*\(none\)"):
        circ.corner("top")
    with pytest.raises(ScenarioError, match="no edge 'upper'.*top, bottom"):
        circ.edge("upper")


def test_striking_a_missing_edge_is_a_scenario_error():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "triangle", "size": 6},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
        }
    )
    with pytest.raises(ScenarioError, match="strikers.0.edge.*bottom, left, right"):
        sc.build_system()


# --- short strikes ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("shape", "size", "edge"),
    [("triangle", 6, "bottom"), ("circle", 15, "bottom"), ("circle", 15, "upper-right")],
)
def test_short_strike_conserves_energy(shape, size, edge):
    sc = scenario_from_dict(
        {
            "basin": {"shape": shape, "size": size},
            "strikers": [{"kind": "single", "edge": edge, "v0": 0.4}],
            "run": {"t_end": 3e-4, "save_every": 1e-6},
        }
    )
    res = sc.run(progress=False)
    assert (res.system.n_beads, res.system.n_wall_contacts) == expected_counts(shape, size)
    assert res.metrics["energy_drift"] <= 1e-4  # measured 3.4e-5, 9.3e-6, 4.6e-5
    # the wave has reached the walls: a wall contact is pressed by a good part of δc, the
    # overlap of two beads colliding at v0 (measured 0.65 δc, 0.32 δc, 0.33 δc)
    u = res.solution.u
    disp = res.system.displacement(u)
    a = res.system.arrays
    press = np.einsum("tbk,bk->tb", disp[:, a.wall_bead, :], -a.wall_normal)
    mass = 8000.0 * 4 / 3 * math.pi * R**3
    coeff = 4 / 3 / (2 * (1 - 0.3**2) / 193e9) * math.sqrt(R / 2)
    delta_c = (5 * mass * 0.4**2 / (8 * coeff)) ** 0.4  # ¼ M v0² = (2/5) A δc^{5/2}
    assert press.max() >= 0.15 * delta_c


def test_triangle_strike_is_mirror_symmetric():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "triangle", "size": 7},
            "strikers": [{"kind": "single", "edge": "bottom", "v0": 0.4}],
            "run": {"t_end": 5e-4, "save_every": 1e-6},
        }
    )
    res = sc.run(progress=False)
    system = res.system
    sites = system.geometry.sites
    assert sites[system.strikers[0].target][0] == pytest.approx(0.0, abs=1e-15)
    tree = cKDTree(sites)
    dist, mirror = tree.query(sites * [-1.0, 1.0])
    assert dist.max() < 1e-12 * R
    v = system.velocity(res.solution.u)
    mirrored = v[:, mirror, :] * np.array([-1.0, 1.0])
    scale = np.max(np.abs(v))
    assert scale > 0.01
    assert np.max(np.abs(v - mirrored)) / scale <= 2e-12  # measured 6.8e-14
    assert res.metrics["energy_drift"] <= 1e-4  # measured 3.2e-5
