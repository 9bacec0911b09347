"""The neighbour grid that finds the contacts at t = 0 against an independent search: scipy's
k-d tree, on lattices, random clouds, lines, clusters and duplicates."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from granplug.physics.geometry import bead_pairs, contact_reach, lattice_rows
from granplug.physics.neighbours import NeighbourGrid


def _clouds():
    rng = np.random.default_rng(7)
    hexagon, _ = lattice_rows([5, 6, 7, 8, 7, 6, 5], -3, 1.0)
    yield "hexagonal lattice", hexagon, 2.0 * (1 + 1e-9)
    yield "random cloud", rng.uniform(-5.0, 5.0, (400, 2)), 0.7
    yield "far-off cloud", rng.uniform(1e3, 1e3 + 2.0, (200, 2)), 0.3
    yield "one line", np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)]), 0.1
    yield "one column", np.column_stack([np.zeros(60), np.arange(60.0)]), 1.0
    yield "clusters", np.concatenate([rng.normal(c, 0.05, (50, 2)) for c in (0.0, 3.0)]), 0.2
    yield "duplicates", np.repeat(rng.uniform(0, 1, (20, 2)), 3, axis=0), 0.25
    yield "one site", np.array([[0.5, 0.5]]), 1.0
    yield "no site", np.zeros((0, 2)), 1.0


CLOUDS = list(_clouds())


def _as_set(pairs) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in np.asarray(pairs).reshape(-1, 2)}


@pytest.mark.parametrize(("name", "sites", "r"), CLOUDS, ids=[c[0] for c in CLOUDS])
@pytest.mark.parametrize("cell_factor", [1.0, 1.7])
def test_pairs_are_the_k_d_tree_s(name, sites, r, cell_factor):
    pairs = NeighbourGrid(sites, cell_factor * r).pairs(r)
    assert pairs.dtype == np.int64 and pairs.shape[1:] == (2,)
    assert np.all(pairs[:, 0] < pairs[:, 1])
    assert len(_as_set(pairs)) == len(pairs), "a pair is found twice"
    expected = (
        _as_set(cKDTree(sites).query_pairs(r, output_type="ndarray")) if len(sites) else set()
    )
    assert _as_set(pairs) == expected


@pytest.mark.parametrize(("name", "sites", "r"), CLOUDS, ids=[c[0] for c in CLOUDS])
def test_balls_are_the_k_d_tree_s(name, sites, r):
    grid = NeighbourGrid(sites, r)
    rng = np.random.default_rng(11)
    lo, hi = (sites.min(axis=0), sites.max(axis=0)) if len(sites) else (np.zeros(2), np.ones(2))
    centres = rng.uniform(lo - 2 * r, hi + 2 * r, (25, 2))
    if len(sites):
        centres = np.concatenate([centres, sites[:3]])  # on a site: the site itself is in
    for centre in centres:
        for radius in (0.0, 0.5 * r, 3.0 * r, 1e3):
            found = grid.ball(centre, radius)
            assert found.dtype == np.int64
            assert np.all(np.diff(found) > 0), "not ascending"
            if len(sites):
                expected = sorted(cKDTree(sites).query_ball_point(centre, radius))
            else:
                expected = []
            assert found.tolist() == expected, (centre, radius)


@pytest.mark.parametrize(("name", "sites", "r"), CLOUDS, ids=[c[0] for c in CLOUDS])
def test_points_near_a_site_are_the_k_d_tree_s(name, sites, r):
    rng = np.random.default_rng(5)
    lo, hi = (sites.min(axis=0), sites.max(axis=0)) if len(sites) else (np.zeros(2), np.ones(2))
    points = np.concatenate([rng.uniform(lo - 2 * r, hi + 2 * r, (300, 2)), [[np.nan, 0.0]]])
    found = NeighbourGrid(sites, r).near(points, r)
    assert found.dtype == bool and found.shape == (len(points),)
    assert not found[-1]
    if len(sites):
        expected = cKDTree(sites).query(points[:-1], distance_upper_bound=r)[0] <= r
    else:
        expected = np.zeros(len(points) - 1, dtype=bool)
    assert found[:-1].tolist() == expected.tolist()


def test_balls_of_no_radius_an_infinite_one_or_around_no_point():
    sites = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]])
    grid = NeighbourGrid(sites, 1.0)
    assert grid.ball([1.0, 0.0], 0.0).tolist() == [1]
    assert grid.ball([0.0, 0.0], float("inf")).tolist() == [0, 1, 2]
    for centre, radius in (([0.0, 0.0], float("nan")), ([0.0, 0.0], -1.0), ([np.nan, 0.0], 1.0)):
        assert grid.ball(centre, radius).tolist() == []


def test_pairs_wider_than_the_cells_are_refused_and_bad_cells_named():
    grid = NeighbourGrid(np.zeros((3, 2)), 1.0)
    with pytest.raises(ValueError, match="cells at least that wide"):
        grid.pairs(1.5)
    with pytest.raises(ValueError, match="cells at least that wide"):
        grid.near(np.zeros((1, 2)), 1.5)
    for cell in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="finite length > 0"):
            NeighbourGrid(np.zeros((3, 2)), cell)
    with pytest.raises(ValueError, match="finite"):
        NeighbourGrid(np.array([[0.0, np.nan]]), 1.0)


def test_bead_pairs_of_mixed_sizes_are_the_hand_counted_ones():
    """A big bead with small ones on its rim, one small bead just beyond the skin: every
    touching pair and the gapped pair within the skin, sorted, with their gaps."""
    big, small = 1.0, 0.25
    rim = big + small
    angles = np.deg2rad([0.0, 90.0, 180.0])
    sites = np.concatenate(
        [
            [[0.0, 0.0]],
            np.column_stack([rim * np.cos(angles), rim * np.sin(angles)]),
            # gap 0.1 to the big bead (within the skin 0.5 x 0.25) and beyond the others
            [[0.0, -(rim + 0.1)]],
            # gap 0.2 > the skin to the big bead: no pair
            [[3.0, 3.0]],
        ]
    )
    radii = np.array([big, small, small, small, small, small])
    pairs, gaps = bead_pairs(sites, radii)
    assert pairs.tolist() == [[0, 1], [0, 2], [0, 3], [0, 4]]
    np.testing.assert_allclose(gaps, [0.0, 0.0, 0.0, 0.1], atol=1e-12)
    assert contact_reach(radii) == pytest.approx(2.5 * big + 2e-6 * big)
