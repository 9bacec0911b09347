"""The plugin manager: a basin defined here runs end to end; duplicates and unknown names are
clear errors; hook implementations with wrong signatures are refused."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from granplug import Basin, Edge, Geometry, PluginError, Wall, hookimpl
from granplug.app.plugins import Plugins
from granplug.app.scenario import scenario_from_dict
from granplug.errors import ScenarioError, UnknownNameError


class Chain(Basin):
    """A vertical chain of ``size`` beads between a floor and a ceiling: a 1D Hertz chain."""

    name = "chain"

    def geometry(self):
        r = self.radius
        ys = (np.arange(self.size)[::-1] - (self.size - 1) / 2) * 2 * r
        sites = np.column_stack([np.zeros(self.size), ys])
        top, bottom = ys[0] + r, ys[-1] - r
        walls = [
            Wall("ceiling", (-r, top), (r, top), (0.0, -1.0)),
            Wall("floor", (-r, bottom), (r, bottom), (0.0, 1.0)),
        ]
        edges = {"top": Edge((0,), (0.0, -1.0)), "bottom": Edge((self.size - 1,), (0.0, 1.0))}
        return Geometry("chain", sites, r, walls, edges)


class ChainPlugin:
    @hookimpl
    def register_basins(self, register):
        register(Chain)


@pytest.fixture
def plugins():
    pl = Plugins(entry_points=False)
    pl.add(ChainPlugin(), name="chain-plugin", distribution="test-chain")
    return pl


def test_basin_plugin_runs_end_to_end(plugins):
    sc = scenario_from_dict(
        {
            "basin": {"shape": "chain", "size": 20},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 1.5e-3, "save_every": 1e-6},
        },
        plugins=plugins,
    )
    res = sc.run(progress=False)
    sys_ = res.system
    assert sys_.n_beads == 20 and sys_.n_contacts == 19 + 1 and sys_.n_wall_contacts == 2
    assert res.metrics["energy_drift"] < 1e-4
    v = sys_.velocity(res.solution.u)
    assert np.all(np.abs(v[..., 0]) < 1e-12)  # a straight chain stays straight
    # the solitary wave reached the floor and came back: the last bead moved down and up
    assert v[:, -1, 1].min() < -0.1
    entry = plugins.registries["basin"].entry("chain")
    assert (entry.plugin, entry.distribution) == ("chain-plugin", "test-chain")


def test_duplicate_name_names_both_plugins(plugins):
    class Again:
        @hookimpl
        def register_basins(self, register):
            register(Chain)

    with pytest.raises(PluginError) as err:
        plugins.add(Again(), name="again", distribution="test-again")
    msg = str(err.value)
    assert "'chain' is registered twice" in msg
    assert "test-chain" in msg and "test-again" in msg


def test_unknown_name_lists_the_known_ones(plugins):
    with pytest.raises(UnknownNameError) as err:
        plugins.get("basin", "octagon")
    assert "chain" in str(err.value) and "hexagon" in str(err.value)
    with pytest.raises(ScenarioError, match=r"\[basin.shape\].*known basins: chain, .*hexagon"):
        scenario_from_dict({"basin": {"shape": "octagon"}}, plugins=plugins)


def test_wrong_hook_signature_is_refused(plugins):
    class Bad:
        @hookimpl
        def register_basins(self, register, extra):
            register(Chain)

    with pytest.raises(PluginError, match="'bad'.*test-bad"):
        plugins.add(Bad(), name="bad", distribution="test-bad")


def test_registering_a_non_basin_is_refused(plugins):
    class Wrong:
        @hookimpl
        def register_basins(self, register):
            register(dict)

    with pytest.raises(PluginError, match="without a string `name`|not a Basin"):
        plugins.add(Wrong(), name="wrong", distribution="test-wrong")


def test_builtins_are_registered_through_the_hooks():
    pl = Plugins(entry_points=False)
    rows = {(r["kind"], r["name"]): r for r in pl.describe()}
    for kind, name in [
        ("basin", "hexagon"),
        ("material", "steel"),
        ("material", "polycarbonate"),
        ("contact law", "hertz"),
        ("contact law", "wall-hertz"),
        ("striker", "single"),
        ("solver", "cvode-adams"),
        ("solver", "scipy-dop853"),
        ("observer", "energy"),
        ("observer", "front"),
        ("observer", "snapshots"),
        ("observer", "rerun"),
    ]:
        assert (kind, name) in rows, (kind, name)
        assert rows[kind, name]["distribution"] == "granplug"


def test_plugins_command_lists_sources():
    out = subprocess.run(
        [sys.executable, "-m", "granplug.app.cli", "plugins"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "hexagon" in out and "granplug_plugins.basins.hexagon" in out


def test_trace_env_prints_hook_calls():
    code = "from granplug.app.plugins import Plugins; Plugins(entry_points=False)"
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "GRANPLUG_TRACE_PLUGINS": "1"},
        check=True,
    )
    assert "register_basins" in res.stderr


def test_a_misspelled_hook_is_refused_and_nothing_stays_registered(plugins):
    class Typo:
        @hookimpl
        def register_basin(self, register):  # the hook is register_basins
            register(Chain)

    with pytest.raises(PluginError, match="'typo'.*test-typo.*register_basin"):
        plugins.add(Typo(), name="typo", distribution="test-typo")
    assert not plugins.pm.has_plugin("typo")


def test_a_failing_registration_is_rolled_back(plugins):
    class Square(Chain):
        name = "square-for-tests"

    class Half:
        @hookimpl
        def register_basins(self, register):
            register(Square)
            raise RuntimeError("disk on fire")

    with pytest.raises(PluginError, match="'half'.*register_basins.*disk on fire"):
        plugins.add(Half(), name="half", distribution="test-half")
    assert "square-for-tests" not in plugins.registries["basin"]
    assert not plugins.pm.has_plugin("half")


def test_a_hook_without_register_is_refused(plugins):
    class NoArg:
        @hookimpl
        def register_basins(self):
            pass

    with pytest.raises(PluginError, match="'noarg'.*register_basins"):
        plugins.add(NoArg(), name="noarg", distribution="test-noarg")


def test_an_instance_where_a_class_is_needed_is_refused(plugins):
    class Inst:
        @hookimpl
        def register_basins(self, register):
            register(Chain())

    with pytest.raises(PluginError, match="expected a subclass of Basin"):
        plugins.add(Inst(), name="inst", distribution="test-inst")


def test_a_law_that_numba_cannot_compile_is_refused(plugins):
    from granplug import PairLaw

    class Plain(PairLaw):
        name = "plain-python"

        @staticmethod
        def force(delta, k):
            return k * delta

        potential = stiffness = force

    class LawPlugin:
        @hookimpl
        def register_contact_laws(self, register):
            register(Plain)

    with pytest.raises(PluginError, match="'laws'.*test-laws.*plain-python.*numba"):
        plugins.add(LawPlugin(), name="laws", distribution="test-laws")


def test_a_second_plugin_of_the_same_name_is_refused(plugins):
    with pytest.raises(PluginError, match="already loaded from distribution 'test-chain'"):
        plugins.add(ChainPlugin(), name="chain-plugin", distribution="other")
