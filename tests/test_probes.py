"""The built-in ``probes`` observer (per-bead |v|, velocity and ü·η) and the rerun observer's
``probe_beads`` scalar series.

Every recording here goes to a file: nothing opens a network connection, and rerun's analytics
stay off through ``CI`` (see tests/test_rerun_observer.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import exact
from granplug_plugins.observers import probes as probes_module
from matplotlib.image import imread

from granplug import ScenarioError
from granplug.app.plugins import DEFAULT_PLUGINS, Plugins, get_plugins
from granplug.app.scenario import scenario_from_dict

PROBES = "granplug_plugins.observers.probes"
FINE = 1e-7  # s between samples of the acceleration check
T_PULSE = 1e-4  # s: the struck bead's first pulse is over by 85 us


@pytest.fixture(scope="module")
def plugins() -> Plugins:
    """The built-ins with the probes observer (registered here until it is a default one)."""
    if PROBES in DEFAULT_PLUGINS:
        return get_plugins()
    pl = Plugins(entry_points=False)
    pl.add(probes_module, name=PROBES)
    return pl


def scenario(
    plugins,
    probe: dict | None = None,
    *,
    size: int = 11,
    t_end: float = T_PULSE,
    save_every: float = FINE,
    strikers=None,
    observers=None,
    **run,
):
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": size},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}]
            if strikers is None
            else strikers,
            "run": {"t_end": t_end, "save_every": save_every, **run},
            "observers": observers
            if observers is not None
            else [{"kind": "probes", **(probe or {})}],
        },
        plugins=plugins,
    )


def run_with_observers(sc, out):
    """Run ``sc`` into ``out``; return (result, {name: the observer the runner used})."""
    made = []
    make = sc.observers

    def capture(out="."):
        made.extend(make(out))
        return made

    sc.observers = capture
    res = sc.run(out=out, progress=False)
    return res, {o.name: o for o in made}


def probe(plugins, system, **opts):
    """A probes observer with ``opts`` checked as a scenario would, and its selection."""
    sc = scenario(plugins, opts)
    (obs,) = sc.observers()
    return obs, obs.select(system)


@pytest.fixture(scope="module")
def pulse(plugins, tmp_path_factory):
    """The paper's hexagon struck at 0.4 m/s, 0.1 ms sampled every 0.1 us (tight tolerances,
    so the finite differences measure the probe, not the integrator), probing the first three
    beads of the strike line."""
    out = tmp_path_factory.mktemp("probes")
    res, obs = run_with_observers(scenario(plugins, {"line": 3}, rtol=1e-8), out)
    return res, obs["probes"], out


def test_acceleration_is_the_derivative_of_the_saved_velocity(pulse):
    res, obs, _ = pulse
    sol, system = res.solution, res.system
    s = obs.series()
    target = system.strikers[0].target
    assert s["beads"][0] == target
    eta = np.asarray(system.strikers[0].direction)
    t = sol.t
    np.testing.assert_array_equal(s["t"], t)
    v = system.velocity(sol.u)[:, target] @ eta  # the saved samples, not the probe's copy
    fd = (v[2:] - v[:-2]) / (t[2:] - t[:-2])
    a = s["accel"][1:-1, 0]
    peak = np.max(np.abs(a))
    assert peak > 5e3  # m/s²: the strike's pulse, not a crystal at rest
    # the whole first pulse: pushed (a > 0) then braked by its neighbours (a < 0)
    assert a.max() > 0.5 * peak and a.min() < -0.5 * peak
    assert np.max(np.abs(fd - a)) <= 1e-3 * peak
    # the other probed beads too, where the wave has reached them
    for k in (1, 2):
        vk = system.velocity(sol.u)[:, s["beads"][k]] @ eta
        fdk = (vk[2:] - vk[:-2]) / (t[2:] - t[:-2])
        assert np.max(np.abs(fdk - s["accel"][1:-1, k])) <= 1e-3 * peak


def test_speeds_and_velocities_are_the_saved_ones(pulse):
    res, obs, out = pulse
    sol, system = res.solution, res.system
    s = obs.series()
    beads = s["beads"]
    np.testing.assert_array_equal(s["speed"], system.speed(sol.u)[:, beads])
    np.testing.assert_array_equal(s["vx"], system.velocity(sol.u)[:, beads, 0])
    np.testing.assert_array_equal(s["vy"], system.velocity(sol.u)[:, beads, 1])
    # only the probed beads' series are kept: (T, 3) arrays, not (T, N)
    assert s["speed"].shape == (len(sol.t), 3)
    # the CSV holds the same numbers, t then four columns per bead
    table = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)
    names = table.dtype.names
    assert names[0] == "t_s" and len(names) == 1 + 4 * 3
    assert names[1:5] == tuple(
        f"bead{beads[0]}_{q}" for q in ("speed_m_s", "vx_m_s", "vy_m_s", "accel_m_s2")
    )
    np.testing.assert_array_equal(table["t_s"], sol.t)
    for k, i in enumerate(beads):
        np.testing.assert_array_equal(table[f"bead{i}_speed_m_s"], s["speed"][:, k])
        np.testing.assert_array_equal(table[f"bead{i}_accel_m_s2"], s["accel"][:, k])


def test_plot_is_a_real_png(pulse):
    _, _, out = pulse
    image = imread(out / "probes.png")
    assert image.ndim == 3 and image.shape[0] > 400 and image.shape[1] > 400
    assert image[..., :3].std() > 0.05  # lines drawn, not a blank canvas


def test_strike_line_goes_down_the_middle(pulse):
    res, obs, _ = pulse
    system = res.system
    beads = obs.series()["beads"]
    sites = system.geometry.sites
    target = system.strikers[0].target
    np.testing.assert_allclose(sites[beads, 0], sites[target, 0], atol=1e-12)
    # every second row on the strike line: rows 1, 3, 5
    rows = system.rows_from(target, system.strikers[0].direction)
    assert rows[beads].tolist() == [1, 3, 5]
    assert obs.labels()[0] == f"bead {target} (row 1)"


@pytest.mark.parametrize("k", [1, 2, 7, 21])
def test_row_selection_is_exactly_the_row(plugins, paper_system, k):
    obs, beads = probe(plugins, paper_system, row=k)
    s = paper_system.strikers[0]
    rows = paper_system.rows_from(s.target, s.direction)
    assert sorted(beads.tolist()) == np.nonzero(rows == k)[0].tolist()
    assert len(beads) > 0
    # in order across the strike direction
    across = paper_system.geometry.sites[beads] @ np.array([-s.direction[1], s.direction[0]])
    assert np.all(np.diff(across) > 0)


def test_beads_sites_and_row_combine_without_repeats(plugins, paper_system):
    g = paper_system.geometry
    target = paper_system.strikers[0].target
    site = (g.sites[5] + [0.4 * g.radius, 0.0]).tolist()  # off-centre, within one radius
    _, beads = probe(plugins, paper_system, beads=[7, target], sites=[site], row=1)
    assert beads[:3].tolist() == [7, target, 5]
    assert len(set(beads.tolist())) == len(beads)
    rows = paper_system.rows_from(target, paper_system.strikers[0].direction)
    assert set(beads[3:].tolist()) == set(np.nonzero(rows == 1)[0].tolist()) - {target}


def test_default_is_the_whole_strike_line(plugins, paper_system):
    _, beads = probe(plugins, paper_system)
    assert len(beads) == 11  # the middle column of the paper's hexagon: rows 1, 3, ..., 21


@pytest.fixture(scope="module")
def paper_system(plugins):
    return scenario(plugins).build_system()


@pytest.mark.parametrize(
    ("opts", "key", "words"),
    [
        ({"beads": [0, 331]}, "beads", "no bead 331"),
        ({"sites": [[0.0, 0.0], [1.0, 0.0]]}, "sites", "no bead within one radius"),
        ({"sites": [[0.0, 0.6 * 9.025e-3 * 2]]}, "sites", "no bead within one radius"),
        ({"row": 22}, "row", "no bead in row 22"),
        ({"line": 12}, "line", "only 11 beads"),
    ],
)
def test_bad_choices_name_the_key(plugins, paper_system, opts, key, words):
    obs = scenario(plugins, opts).observers()[0]
    with pytest.raises(ScenarioError, match=words) as info:
        obs.select(paper_system)
    assert info.value.key == key
    assert f"[{key}]" in str(info.value)


def test_a_bad_bead_stops_the_run_before_anything_is_written(plugins, tmp_path):
    sc = scenario(plugins, {"beads": [1000]}, t_end=1e-5)
    out = tmp_path / "out"
    with pytest.raises(ScenarioError, match=r"\[observers.0.beads\] probes: no bead 1000") as info:
        sc.run(out=out, progress=False)
    assert info.value.key == "observers.0.beads"
    assert not out.exists()


def test_no_striker_needs_a_direction(plugins, tmp_path):
    sc = scenario(plugins, {"beads": [3]}, size=4, strikers=[])
    obs = sc.observers()[0]
    system = sc.build_system()
    msg = (
        "[direction] probes: the run has no striker, so the acceleration needs an explicit "
        "direction [x, y]"
    )
    with pytest.raises(ScenarioError, match=exact(msg)) as info:
        obs.select(system)
    assert info.value.key == "direction"
    row = scenario(plugins, {"row": 2, "direction": [0, -1]}, size=4, strikers=[]).observers()[0]
    msg = "[row] probes: the run has no striker to count rows or a strike line from"
    with pytest.raises(ScenarioError, match=exact(msg)) as info:
        row.select(system)
    assert info.value.key == "row"
    ok = scenario(plugins, {"beads": [3], "direction": [0.0, -2.0]}, size=4, strikers=[])
    ok_obs = ok.observers()[0]
    assert ok_obs.select(system).tolist() == [3]
    np.testing.assert_allclose(ok_obs.eta, [0.0, -1.0])


@pytest.mark.parametrize(
    ("opts", "key"),
    [
        ({"beads": [-1]}, "beads"),
        ({"beads": ["a"]}, "beads"),
        ({"beads": [True]}, "beads"),
        ({"sites": [[0.0]]}, "sites"),
        ({"sites": [0.0, 0.0]}, "sites"),
        ({"row": -1}, "row"),
        ({"line": -2}, "line"),
        ({"direction": [0, 0]}, "direction"),
        ({"colour": 1}, "colour"),
    ],
)
def test_bad_options_are_rejected_when_the_scenario_loads(plugins, opts, key):
    with pytest.raises(ScenarioError) as info:
        scenario(plugins, opts)
    assert info.value.key == f"observers.0.{key}"


# --- the rerun observer's probe_beads ---------------------------------------------------------
def test_rerun_logs_each_probed_bead_as_its_own_series(plugins, tmp_path):
    import pyarrow as pa
    from rerun.chunk import RrdReader

    target = scenario(plugins, size=4).build_system().strikers[0].target
    probed = [target, 2]
    sc = scenario(
        plugins,
        size=4,
        t_end=3e-5,
        save_every=1e-6,
        observers=[
            {"kind": "rerun", "path": "run.rrd", "batch": 8, "probe_beads": [*probed, target]}
        ],
    )
    res = sc.run(out=tmp_path, progress=False)
    sol, system = res.solution, res.system
    assert system.speed(sol.u)[:, target].max() > 0.1  # the struck bead moved
    path = tmp_path / "run.rrd"
    for bead in probed:
        entity = f"/probes/bead_{bead}/speed"
        chunks = RrdReader(path).stream().filter(content=entity, is_static=False).to_chunks()
        # in bulk: one chunk per batch of 8 samples (31 samples: 4 chunks), not one per sample
        assert sorted(c.num_rows for c in chunks) == [7, 8, 8, 8]
        table = pa.Table.from_batches([c.to_record_batch() for c in chunks])
        t = table.column("sim_time").cast(pa.int64()).to_numpy()
        order = np.argsort(t)
        np.testing.assert_array_equal(t[order], np.rint(sol.t * 1e9).astype(np.int64))
        speed = np.asarray(table.column("Scalars:scalars").to_pylist())[order, 0]
        np.testing.assert_array_equal(speed, system.speed(sol.u)[:, bead])
        names = RrdReader(path).stream().filter(content=entity, is_static=True).to_chunks()
        assert names[0].to_record_batch().to_pydict()["SeriesLines:names"] == [
            [f"bead {bead} |v| (m/s)"]
        ]
    # a bead listed twice is logged once
    entities = {c.entity_path for c in RrdReader(path).stream().to_chunks()}
    assert {e for e in entities if e.startswith("/probes")} == {
        f"/probes/bead_{b}/speed" for b in probed
    }


def test_rerun_probe_beads_must_exist(plugins, tmp_path):
    sc = scenario(
        plugins,
        size=4,
        t_end=1e-5,
        save_every=1e-6,
        observers=[{"kind": "rerun", "path": "run.rrd", "probe_beads": [37]}],
    )
    with pytest.raises(ScenarioError, match=r"\[observers.0.probe_beads\] rerun: no bead 37"):
        sc.run(out=tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
    with pytest.raises(ScenarioError) as info:
        scenario(plugins, observers=[{"kind": "rerun", "probe_beads": [-1]}])
    assert info.value.key == "observers.0.probe_beads"
