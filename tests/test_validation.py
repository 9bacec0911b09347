"""Broken plugins are named, with their distribution, before any run starts."""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from granplug import Basin, Geometry, PairLaw, PluginError, Wall, hookimpl
from granplug.app.plugins import Plugins
from granplug.app.scenario import scenario_from_dict

R = 9.025e-3


def _basin(sites, walls=()):
    class Broken(Basin):
        name = "broken"

        def geometry(self):
            return Geometry("broken", np.asarray(sites, dtype=float), self.radius, list(walls))

    return Broken


def _plugins(**hooks):
    class P:
        pass

    for name, obj in hooks.items():

        def impl(self, register, obj=obj):
            register(obj)

        impl.__name__ = name
        setattr(P, name, hookimpl(impl))
    pl = Plugins(entry_points=False)
    pl.add(P(), name="broken-plugin", distribution="broken-dist")
    return pl


def _build(pl, **contact):
    return scenario_from_dict(
        {
            "basin": {"shape": "broken" if "basin" not in contact else contact.pop("basin")},
            "contact": contact,
            "run": {"t_end": 1e-4},
        },
        plugins=pl,
    ).build_system()


@pytest.mark.parametrize(
    ("sites", "walls", "words"),
    [
        ([[0.0, 0.0], [1.5 * R, 0.0]], (), "overlapping beads"),
        ([[0.0, 0.0], [2 * R, 0.0], [10 * R, 0.0]], (), "touching no other bead"),
        (
            [[0.0, 0.0], [2 * R, 0.0]],
            (Wall("w", (-R, -R), (3 * R, -R), (0.0, 2.0)),),
            "not a unit vector",
        ),
        ([[0.0, 0.0], [np.nan, 0.0]], (), "sites of shape \\(2, 2\\), 1 of them not finite"),
    ],
)
def test_broken_basins_are_named(sites, walls, words):
    pl = _plugins(register_basins=_basin(sites, walls))
    with pytest.raises(PluginError, match=f"'broken-plugin'.*'broken-dist'.*{words}"):
        _build(pl)


@nb.njit
def _force(delta, k):
    return k * delta**1.5


@nb.njit
def _wrong_potential(delta, k):
    return k * delta**2.5  # should be 0.4 k δ^2.5


@nb.njit
def _stiffness(delta, k):
    return 1.5 * k * math.sqrt(delta)


class Inconsistent(PairLaw):
    name = "inconsistent"
    force = _force
    potential = _wrong_potential
    stiffness = _stiffness

    def coefficient(self, mat_i, r_i, mat_j, r_j):
        return 1e9


def test_a_law_whose_force_is_not_the_derivative_of_its_potential_is_named():
    pl = _plugins(register_contact_laws=Inconsistent)
    with pytest.raises(
        PluginError,
        match="'broken-plugin'.*'broken-dist'.*inconsistent.*not the derivative of its potential",
    ):
        _build(pl, basin="hexagon", law="inconsistent")


def test_a_consistent_run_is_not_refused():
    pl = _plugins(register_basins=_basin([[0.0, 0.0], [2 * R, 0.0]]))
    assert _build(pl).n_contacts == 1


PAIR = [[0.0, 0.0], [2 * R, 0.0]]  # two touching beads in a row, centres at y = 0


def test_a_wall_whose_normal_points_out_of_the_basin_is_named(recwarn):
    """A floor one radius below the pair, its normal pointing down (out of the basin): a
    GeometryWarning naming the wall and its plugin; it holds no bead. Pointing up: 2, silent."""
    from granplug.errors import GeometryWarning

    flipped = Wall("floor", (-R, -R), (3 * R, -R), (0.0, -1.0))
    pl = _plugins(register_basins=_basin(PAIR, [flipped]))
    with pytest.warns(GeometryWarning) as caught:
        system = _build(pl)
    (w,) = caught
    assert str(w.message) == (
        "plugin 'broken-plugin' (distribution 'broken-dist'): wall 'floor' of basin 'broken' "
        "has its normal (0.0, -1.0) pointing out of the basin: 2 beads lie one radius behind "
        "it and none in front, so it holds none of them (the normal must point into the basin)"
    )
    assert system.n_wall_contacts == 0

    right = Wall("floor", (-R, -R), (3 * R, -R), (0.0, 1.0))
    recwarn.clear()
    system = _build(_plugins(register_basins=_basin(PAIR, [right])))
    assert system.n_wall_contacts == 2
    assert not [x for x in recwarn if issubclass(x.category, GeometryWarning)]


@pytest.mark.parametrize(
    ("start", "end", "contacts"),
    [
        # the beads' projections fall exactly on the wall's end points: both touch it
        ((0.0, -R), (2 * R, -R), 2),
        # within the 1e-6 R tolerance beyond the ends: still touching
        ((0.5e-6 * R, -R), (2 * R - 0.5e-6 * R, -R), 2),
        # a thousandth of a radius short at each end: neither touches
        ((1e-3 * R, -R), (2 * R - 1e-3 * R, -R), 0),
        # the wall ends under the first bead: that bead only
        ((-3 * R, -R), (0.0, -R), 1),
    ],
)
def test_a_bead_over_a_wall_s_end_point_touches_it(start, end, contacts):
    pl = _plugins(register_basins=_basin(PAIR, [Wall("floor", start, end, (0.0, 1.0))]))
    assert _build(pl).n_wall_contacts == contacts


@pytest.mark.parametrize(("shape", "size"), [("hexagon", 11), ("triangle", 21), ("circle", 43)])
def test_the_built_in_basins_raise_no_geometry_warning(shape, size):
    import warnings

    from granplug.errors import GeometryWarning

    with warnings.catch_warnings():
        warnings.simplefilter("error", GeometryWarning)
        system = scenario_from_dict(
            {"basin": {"shape": shape, "size": size}, "run": {"t_end": 1e-4}}
        ).build_system()
    assert system.n_wall_contacts > 0
