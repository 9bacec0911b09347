"""Material regions (granplug/physics/regions.py and the shapes of plugins/regions/): which
points each shape contains, against hand-computed facts; their outlines; the rule that a later
region wins where regions overlap; and the scenario's errors, each naming its key."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import exact

import granplug
from granplug import Region, ScenarioError
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict

R = 9.025e-3
H = math.sqrt(3) * R  # the spacing of the lattice's rows


def region(shape: str, **options) -> Region:
    return get_plugins().get("region", shape)(**options)


def test_the_built_in_shapes_are_registered_through_the_hook():
    rows = {r["name"]: r for r in get_plugins().describe() if r["kind"] == "region"}
    for name in ("half-plane", "band", "disc", "annulus", "polygon"):
        module = "granplug_plugins.regions." + name.replace("-", "_")
        assert (rows[name]["plugin"], rows[name]["distribution"]) == (module, "granplug")


# --- contains: each shape's points, by hand -------------------------------------------------


def test_half_plane_holds_the_points_beyond_its_line():
    # normal [3, 4] is normalised to (0.6, 0.8): c·n̂ > 2 beyond the line 0.6x + 0.8y = 2
    hp = region("half-plane", normal=[3, 4], offset=2.0)
    points = [[0, 0], [0.6 * 2, 0.8 * 2], [3, 4], [10, -5], [-4, 6], [0, 2.6], [0, 2.4]]
    # 0.6x + 0.8y:  0,  2 (on the line: outside), 5,  2,  2.4,  2.08,  1.92
    np.testing.assert_array_equal(
        hp.contains(np.array(points)), [False, False, True, False, True, True, False]
    )


def test_band_holds_the_points_between_its_two_lines():
    band = region("band", normal=[0, -2], offset=-1.0, width=2.0)  # -1 < -y < 1
    y = np.array([-1.5, -1.0, -0.5, 0.0, 0.99, 1.0, 1.5])
    points = np.column_stack([np.full(len(y), 7.0), y])
    np.testing.assert_array_equal(
        band.contains(points), [False, False, True, True, True, False, False]
    )


def test_disc_holds_the_points_within_its_radius():
    disc = region("disc", centre=[1.0, 2.0], radius=5.0)
    # (4, 6) is 5 from the centre (a 3-4-5 triangle): on the circle, outside
    points = np.array([[1, 2], [4, 6], [4, 5.9], [-2, -1.9], [6.1, 2], [1, -2.99]])
    np.testing.assert_array_equal(disc.contains(points), [True, False, True, True, False, True])


def test_annulus_holds_the_points_between_its_circles():
    ring = region("annulus", inner_radius=1.0, outer_radius=2.0)  # centre defaults to 0, 0
    # distances 0, 1 (inner circle), 1.5, 1.9, 2 (outer circle), 1.697, 2.121
    points = np.array([[0, 0], [1, 0], [1.5, 0], [0, -1.9], [2, 0], [1.2, 1.2], [1.5, 1.5]])
    np.testing.assert_array_equal(
        ring.contains(points), [False, False, True, True, False, True, False]
    )


@pytest.mark.parametrize("order", [1, -1], ids=["anticlockwise", "clockwise"])
def test_polygon_holds_the_points_inside_its_edges(order):
    # an L: the unit square's notch at (1..2, 1..2) cut out of the square of side 2
    vertices = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]][::order]
    ell = region("polygon", vertices=vertices)
    points = np.array(
        [
            [0.5, 0.5],
            [1.5, 0.5],
            [0.5, 1.5],
            [1.5, 1.5],  # the notch
            [3.0, 0.5],
            [-0.1, 0.5],
            [0.5, 1.0],  # the ray towards +x runs along the horizontal edge (2, 1)-(1, 1)
            [0.5, 2.0],  # the ray runs along the top edge: outside
        ]
    )
    np.testing.assert_array_equal(
        ell.contains(points), [True, True, True, False, False, False, True, False]
    )


def test_shapes_on_the_lattice_hold_the_rings_of_beads_counted_by_hand():
    """About the centre bead of a hexagon of 5 beads per edge, the lattice's rings of six lie
    at 2R, 2√3R and 4R, and twelve beads at √28 R."""
    sites = scenario_from_dict({"basin": {"shape": "hexagon", "size": 5}}).geometry().sites
    assert len(sites) == 61
    assert region("disc", radius=2.5 * R).contains(sites).sum() == 1 + 6
    assert region("annulus", inner_radius=2.5 * R, outer_radius=4.5 * R).contains(sites).sum() == 12
    assert region("annulus", inner_radius=4.5 * R, outer_radius=5.5 * R).contains(sites).sum() == 12
    # the middle row and the row on either side: 9 + 8 + 8
    assert region("band", normal=[0, 1], offset=-1.5 * H, width=3 * H).contains(sites).sum() == 25
    # a triangle a little larger than the lattice's triangle of 5 rows (5 + 4 + 3 + 2 + 1
    # beads) whose corners are the centre bead, (8R, 0) and (4R, 4√3R)
    big = [[-R, -0.5 * R], [9 * R, -0.5 * R], [4 * R, 4 * H + 1.5 * R]]
    assert region("polygon", vertices=big).contains(sites).sum() == 15


# --- outlines --------------------------------------------------------------------------------


def test_outlines_are_the_shapes_boundaries():
    box = ((-1.0, -1.0), (2.0, 1.0))
    ((a, b),) = region("half-plane", normal=[1, 1], offset=0.0).outline(box)
    # the line x + y = 0 across the box: from (1, -1) to (-1, 1), in some order
    np.testing.assert_allclose(sorted([tuple(a), tuple(b)]), [(-1.0, 1.0), (1.0, -1.0)])
    lines = region("band", normal=[0, 1], offset=-0.5, width=1.0).outline(box)
    np.testing.assert_allclose(
        [sorted(map(tuple, line)) for line in lines],
        [[(-1.0, -0.5), (2.0, -0.5)], [(-1.0, 0.5), (2.0, 0.5)]],
    )
    assert region("half-plane", normal=[0, 1], offset=5.0).outline(box) == []  # misses it
    (circle,) = region("disc", centre=[1.0, 2.0], radius=0.5).outline(box)
    np.testing.assert_allclose(np.hypot(circle[:, 0] - 1.0, circle[:, 1] - 2.0), 0.5)
    np.testing.assert_allclose(circle[0], circle[-1])  # closed
    radii = [
        np.hypot(*line.T).mean()
        for line in region("annulus", inner_radius=0.2, outer_radius=0.7).outline(box)
    ]
    np.testing.assert_allclose(sorted(radii), [0.2, 0.7])
    (square,) = region("polygon", vertices=[[0, 0], [1, 0], [1, 1], [0, 1]]).outline(box)
    np.testing.assert_array_equal(square, [[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]])


# --- the later region wins -------------------------------------------------------------------


def _materials(size: int, regions: list[dict], beads: str = "steel") -> np.ndarray:
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "materials": {"beads": beads, "regions": regions},
        }
    )
    return np.array([m.name for m in sc.build_system().bead_materials])


def test_the_later_of_two_overlapping_half_planes_wins():
    """Hexagon 4: y < 0 is its three bottom rows (6 + 5 + 4 = 15 beads), of which 3 + 2 + 2
    have x > 0."""
    below = {"material": "polycarbonate", "normal": [0.0, -1.0]}
    right = {"material": "steel", "normal": [1.0, 0.0]}
    assert (_materials(4, [below, right]) == "polycarbonate").sum() == 15 - 7
    assert (_materials(4, [right, below]) == "polycarbonate").sum() == 15


def test_a_disc_listed_after_an_annulus_inside_it_wins():
    """Hexagon 5: the annulus 1.5R-5.5R holds the rings at 2R, 2√3R, 4R and √28R (6 + 6 + 6
    + 12 beads); a disc of 2.5R listed after it takes back the inner ring of 6, and listed
    before it keeps only the centre bead, which the annulus does not hold."""
    ring = {
        "shape": "annulus",
        "material": "polycarbonate",
        "inner_radius": 1.5 * R,
        "outer_radius": 5.5 * R,
    }
    disc = {"shape": "disc", "material": "polycarbonate", "radius": 2.5 * R}
    core = {**disc, "material": "steel"}
    assert (_materials(5, [ring, core]) == "polycarbonate").sum() == 30 - 6
    mats = _materials(5, [core, ring], beads="polycarbonate")
    assert (mats == "steel").sum() == 1 and mats[30] == "steel"  # bead 30: the centre
    assert (_materials(5, [ring, disc]) == "polycarbonate").sum() == 30 + 1


def test_a_region_left_holding_no_bead_is_an_error():
    outside = {"shape": "disc", "material": "polycarbonate", "centre": [1.0, 1.0], "radius": R}
    with pytest.raises(
        ScenarioError,
        match=exact(
            "[materials.regions.0] the disc region holds no bead: no bead centre of this basin "
            "lies in it"
        ),
    ):
        _materials(4, [outside])
    small = {"shape": "disc", "material": "polycarbonate", "radius": 2.5 * R}
    large = {"shape": "disc", "material": "steel", "radius": 4.5 * R}
    with pytest.raises(
        ScenarioError,
        match=exact(
            "[materials.regions.0] the disc region holds no bead: each of its 7 beads is in a "
            "later region (1), and the later wins"
        ),
    ):
        _materials(5, [small, large])


# --- scenario errors: read before anything is built ------------------------------------------


def known(kind: str) -> str:
    return ", ".join(get_plugins().registries[kind].names())


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"normal": [0, 1]}, "[materials.regions.0.material] this key is required"),
        ({"material": "gold", "normal": [0, 1]}, "[materials.regions.0.material] unknown material"),
        ({"material": "steel"}, "[materials.regions.0.normal] this key is required"),
        (
            {"material": "steel", "normal": [0, 0]},
            "[materials.regions.0.normal] [0, 0] is not allowed: expected a non-zero vector "
            "[nx, ny]",
        ),
        (
            {"material": "steel", "normal": [0, 1], "radius": 0.1},
            "[materials.regions.0.radius] unknown key 'radius'; known keys here: material, "
            "normal, offset, shape",
        ),
        (
            {"material": "steel", "shape": "hexagon"},
            "[materials.regions.0.shape] unknown region 'hexagon'; known regions: {region}",
        ),
        (
            {"material": "steel", "shape": "band", "normal": [0, 1], "width": 0},
            "[materials.regions.0.width] 0.0 is not allowed: expected a width > 0 (m)",
        ),
        (
            {"material": "steel", "shape": "disc"},
            "[materials.regions.0.radius] this key is required",
        ),
        (
            {"material": "steel", "shape": "disc", "radius": 0.1, "centre": [0, 0, 0]},
            "[materials.regions.0.centre] [0, 0, 0] is not allowed: expected a point [x, y]",
        ),
        (
            {"material": "steel", "shape": "annulus", "inner_radius": 0.02, "outer_radius": 0.01},
            "[materials.regions.0.outer_radius] 0.01 is not allowed: expected a radius > "
            "inner_radius = 0.02 m",
        ),
        (
            {"material": "steel", "shape": "polygon", "vertices": [[0, 0], [1, 0]]},
            "[materials.regions.0.vertices] [[0, 0], [1, 0]] is not allowed: expected a list "
            "of at least 3 points [x, y]",
        ),
        (
            {"material": "steel", "shape": "polygon", "vertices": [[0, 0], [1, 1], [1, 0], [0, 1]]},
            "[materials.regions.0.vertices] the polygon's edges 0 and 2 (from vertex 0 and from "
            "vertex 2) meet: expected the corners of a simple polygon, in order around it",
        ),
        (
            {"material": "steel", "shape": "polygon", "vertices": [[0, 0], [1, 0], [1, 0], [0, 1]]},
            "[materials.regions.0.vertices] vertices 1 and 2 are the same point: expected the "
            "corners of a simple polygon, in order around it",
        ),
        (
            {"material": "steel", "shape": "polygon", "vertices": [[0, 0], [2, 0], [1, 0], [0, 1]]},
            "[materials.regions.0.vertices] the polygon's edges 0 and 1 (from vertex 0 and from "
            "vertex 1) meet: expected the corners of a simple polygon, in order around it",
        ),
        (
            {"material": "steel", "shape": "polygon", "vertices": [[0, 0], [1, 0], [0, 1], [0, 0]]},
            "[materials.regions.0.vertices] vertices 3 and 0 are the same point: expected the "
            "corners of a simple polygon, in order around it",
        ),
    ],
    ids=lambda v: v.get("shape", "half-plane") if isinstance(v, dict) else None,
)
def test_a_bad_region_is_named_when_the_scenario_is_read(table, message):
    raw = {"basin": {"shape": "hexagon", "size": 4}, "materials": {"regions": [table]}}
    expected = message.format(region=known("region"))
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(raw, path="s.toml")
    assert str(err.value).startswith(f"s.toml: {expected}")
    assert "\n" not in str(err.value)


def test_a_region_made_in_python_checks_its_options():
    with pytest.raises(
        ScenarioError, match=exact("[disc.radius] -1.0 is not allowed: expected a radius > 0 (m)")
    ):
        region("disc", radius=-1)
    assert region("half-plane", normal=[0, 2]).opts == {"normal": [0, 2], "offset": 0.0}


def test_regions_come_back_in_order_from_the_scenario():
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "materials": {
                "regions": [
                    {"material": "polycarbonate", "normal": [0, -1]},
                    {"material": "steel", "shape": "disc", "radius": 2.5 * R},
                ]
            },
        }
    )
    assert sc.data["materials"]["regions"][0]["shape"] == "half-plane"  # the default
    half, disc = sc.regions()
    assert (half.name, disc.name) == ("half-plane", "disc")
    system = sc.build_system()
    assert [r.name for r in system.regions] == ["half-plane", "disc"]
    assert isinstance(granplug.Region, type) and isinstance(disc, granplug.Region)


def test_a_plugin_region_is_used_through_the_hook_and_its_contains_is_checked():
    from granplug import hookimpl
    from granplug.app.plugins import Plugins

    class Everything(Region):
        """Every centre; ``numbers`` makes contains() give 1.0 and 0.0 instead of booleans."""

        name = "everything"
        options = {"numbers": granplug.Option(bool, False, "a broken contains()")}

        def contains(self, sites):
            inside = np.ones(len(sites), dtype=bool)
            return inside.astype(float) if self.opts["numbers"] else inside

        def outline(self, extent):
            return []

    class Plugin:
        @hookimpl
        def register_regions(self, register):
            register(Everything)

    pl = Plugins(entry_points=False)
    pl.add(Plugin(), name="everything", distribution="test-everything")
    entry = pl.registries["region"].entry("everything")
    assert (entry.plugin, entry.distribution) == ("everything", "test-everything")
    raw = {
        "basin": {"shape": "hexagon", "size": 4},
        "materials": {"regions": [{"shape": "everything", "material": "polycarbonate"}]},
    }
    system = scenario_from_dict(raw, plugins=pl).build_system()
    assert {m.name for m in system.bead_materials} == {"polycarbonate"}
    raw["materials"]["regions"][0]["numbers"] = True
    with pytest.raises(
        ScenarioError,
        match=exact(
            "[materials.regions.0] region 'everything': contains() gave float64 of shape (37,) "
            "for 37 sites; expected (37,) booleans"
        ),
    ):
        scenario_from_dict(raw, plugins=pl).build_system()
