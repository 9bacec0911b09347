"""The built-in ``rerun`` observer: the .rrd file it writes, read back with Rerun's own reader.

Every recording here goes to a file (mode "save"): nothing opens a network connection. Rerun's
analytics stay off through ``CI`` (its analytics pipeline turns itself off when ``CI`` is set,
unless ``FORCE_RERUN_ANALYTICS`` is), set for this module and for the ``rerun`` CLI it runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from conftest import exact, rrd_verify
from granplug_plugins.observers.rerun import speed_colors
from rerun.chunk import RrdReader

from granplug import ObserverError, PresetTimeCallback, ScenarioError, solve
from granplug.app.runner import observe
from granplug.app.scenario import scenario_from_dict

SAVE_EVERY = 1e-6
T_END = 1e-4


def scenario(t_end: float = T_END, **rerun_opts):
    """The size-4 hexagon struck on its top edge at 0.4 m/s, recorded to run.rrd."""
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": t_end, "save_every": SAVE_EVERY},
            "observers": [{"kind": "rerun", "path": "run.rrd", **rerun_opts}],
        }
    )


def temporal(path: Path, entity: str) -> dict[str, np.ndarray]:
    """Every temporal row of ``entity`` in the .rrd file, sorted by sim_time (ns), with each
    component column as an array of shape (rows, ...)."""
    chunks = RrdReader(path).stream().filter(content=entity, is_static=False).to_chunks()
    batches = [c.to_record_batch() for c in chunks]
    assert batches, f"no temporal data at {entity}"
    table = pa.Table.from_batches(batches).combine_chunks()
    t = table.column("sim_time").cast(pa.int64()).to_numpy()
    order = np.argsort(t, kind="stable")
    out = {"sim_time": t[order]}
    for name in table.column_names:
        if name in ("sim_time", "rerun.controls.RowId"):
            continue
        rows = table.column(name).to_pylist()
        out[name] = np.asarray([rows[i] for i in order])
    return out


def static(path: Path, entity: str) -> dict:
    """The static components of ``entity``: name -> the logged list."""
    chunks = RrdReader(path).stream().filter(content=entity, is_static=True).to_chunks()
    out = {}
    for c in chunks:
        for name, rows in c.to_record_batch().to_pydict().items():
            if name != "rerun.controls.RowId":
                out[name] = rows[0]
    return out


def sim_time_ns(t: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t) * 1e9).astype(np.int64)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One short run, batches of 16 samples (so several batches and a partial last one)."""
    out = tmp_path_factory.mktemp("rerun")
    res = scenario(batch=16).run(out=out, progress=False)
    return res, out / "run.rrd"


def test_file_written_and_verified(run):
    _, path = run
    assert path.is_file()
    assert path.stat().st_size > 10_000  # 101 samples × 37 beads of positions alone: ~30 kB
    rrd_verify(path)


def test_one_recording_of_application_granplug(run):
    _, path = run
    recordings = RrdReader(path).recordings()
    assert len(recordings) == 1
    assert recordings[0].application_id == "granplug"


def test_beads_are_drawn_at_their_sites_by_default(run):
    """Only the colours change from sample to sample; the centres are the static sites."""
    res, path = run
    sol, system = res.solution, res.system
    beads = temporal(path, "/crystal/beads")
    np.testing.assert_array_equal(beads["sim_time"], sim_time_ns(sol.t))
    assert "Points2D:positions" not in beads and "Points2D:colors" in beads
    sites = np.asarray(static(path, "/crystal/beads")["Points2D:positions"], dtype=np.float32)
    np.testing.assert_array_equal(sites, system.geometry.sites.astype(np.float32))
    # what is not drawn: the beads move by well under a hundredth of a radius
    assert np.abs(system.displacement(sol.u)).max() < 1e-2 * system.geometry.radius


def test_bead_positions_match_the_samples(tmp_path):
    res = scenario(batch=16, displacement=True).run(out=tmp_path, progress=False)
    path = tmp_path / "run.rrd"
    sol, system = res.solution, res.system
    assert len(sol.t) == round(T_END / SAVE_EVERY) + 1
    beads = temporal(path, "/crystal/beads")
    np.testing.assert_array_equal(beads["sim_time"], sim_time_ns(sol.t))
    assert "Points2D:positions" not in static(path, "/crystal/beads")  # static would win
    expected = (system.geometry.sites + system.displacement(sol.u)).astype(np.float32)
    got = beads["Points2D:positions"]
    assert got.shape == (len(sol.t), system.n_beads, 2)
    np.testing.assert_array_equal(got.astype(np.float32), expected)
    # The strike moved beads: the check compares motion, not only the lattice.
    assert np.abs(system.displacement(sol.u)).max() > 1e-7


def wave_scale(n_beads: int, v0: float = 0.4) -> float:
    """The default colour top: 3 √(2E/M) for one striker of a bead's mass at v0 and n_beads
    beads, E = ½ m v0² and M = n_beads m, so 3 v0 / √n_beads."""
    return 3.0 * v0 / np.sqrt(n_beads)


def test_velocity_arrows_and_colours(run):
    res, path = run
    sol, system = res.solution, res.system
    arrows = temporal(path, "/crystal/velocity")
    scale = static(path, "/crystal/velocity")["arrow_scale_s"][0]
    radius = system.geometry.radius
    top = wave_scale(37)  # 0.197 m/s for the 37 beads of the size-4 hexagon
    assert scale == pytest.approx(2.0 * radius / top, rel=1e-12)  # 2 radii at the top
    v = system.velocity(sol.u)
    # rounded to multiples of a power of two q ≤ 2e-3 top × scale (option precision), so each
    # velocity is within 1e-3 top, as the static velocity_precision_m_s says
    q = 2.0 ** np.floor(np.log2(2e-3 * top * scale))
    precision = static(path, "/crystal/velocity")["velocity_precision_m_s"][0]
    assert precision == pytest.approx(0.5 * q / scale, rel=1e-12) and precision <= 1e-3 * top
    vectors = arrows["Arrows2D:vectors"]
    np.testing.assert_array_equal(vectors, np.rint(vectors / q) * q)
    np.testing.assert_allclose(vectors, v * scale, rtol=1e-7, atol=0.5 * q)
    # the arrows' feet are the bead sites, logged once (the beads move micrometres, about a
    # thousandth of a radius, so the feet stay under the drawn beads' centres)
    assert "Arrows2D:origins" not in arrows
    feet = np.asarray(static(path, "/crystal/velocity")["Arrows2D:origins"], dtype=np.float32)
    np.testing.assert_array_equal(feet, system.geometry.sites.astype(np.float32))
    drawn = np.asarray(static(path, "/crystal/beads")["Points2D:positions"], dtype=np.float32)
    np.testing.assert_array_equal(drawn, feet)

    colours = temporal(path, "/crystal/beads")["Points2D:colors"].astype(np.uint32)
    info = static(path, "/crystal/beads")
    assert info["colormap"] == ["viridis"]
    assert info["color_speed_min_m_s"] == [0.0]
    assert info["color_speed_max_m_s"] == [pytest.approx(top, rel=1e-12)]
    assert info["Points2D:radii"] == [pytest.approx(radius)]
    # Each colour is viridis at |v| / top (one level either way for float32 rounding).
    lut = speed_colors().tolist()
    first, last = {}, {}
    for level, c in enumerate(lut):
        first.setdefault(c, level)
        last[c] = level
    expected = np.minimum(system.speed(sol.u) / top * 255, 255).astype(int)
    low = np.vectorize(first.get)(colours)
    high = np.vectorize(last.get)(colours)
    assert np.all((low - 1 <= expected) & (expected <= high + 1))
    assert np.all(colours[system.speed(sol.u) == 0.0] == lut[0])
    assert expected.max() > 100  # the struck bead reaches well up the scale


def test_batches_of_send_columns(run):
    """One chunk per entity and batch: 101 samples in batches of 16 are 7 chunks."""
    _, path = run
    for entity in ("/crystal/beads", "/crystal/velocity", "/energy/kinetic", "/energy/total"):
        chunks = RrdReader(path).stream().filter(content=entity, is_static=False).to_chunks()
        assert sorted(c.num_rows for c in chunks) == [5] + [16] * 6


def test_energies_match(run):
    res, path = run
    sol, system = res.solution, res.system
    ke = temporal(path, "/energy/kinetic")
    te = temporal(path, "/energy/total")
    np.testing.assert_array_equal(ke["sim_time"], sim_time_ns(sol.t))
    np.testing.assert_array_equal(te["sim_time"], sim_time_ns(sol.t))
    np.testing.assert_allclose(
        ke["Scalars:scalars"][:, 0], system.kinetic_energy(sol.u), rtol=1e-12
    )
    np.testing.assert_allclose(te["Scalars:scalars"][:, 0], system.total_energy(sol.u), rtol=1e-12)
    assert te["Scalars:scalars"][0, 0] == pytest.approx(0.5 * system.masses[-1] * 0.4**2)


def test_static_walls_and_striker_text(run):
    res, path = run
    walls = static(path, "/crystal/walls")
    g = res.system.geometry
    assert len(walls["LineStrips2D:strips"]) == len(g.walls) == 6
    for strip, wall in zip(walls["LineStrips2D:strips"], g.walls, strict=True):
        np.testing.assert_allclose(strip, [wall.start, wall.end], rtol=1e-6)
    for entity in ("/crystal/walls", "/crystal/beads", "/crystal/velocity"):
        # y up on screen: Rerun's 2D view draws y downwards.
        np.testing.assert_array_equal(static(path, entity)["Transform3D:scale"], [[1, -1, 1]])
    scales = static(path, "/info/scales")["TextDocument:text"][0]
    assert "viridis" in scales and f"to {wave_scale(37):.4g} m/s" in scales
    text = static(path, "/info/strikers")["TextDocument:text"][0]
    s = res.system.strikers[0]
    assert "| single |" in text and f"| {s.target} |" in text and "| 0.4 |" in text


def test_every_nth_sample(tmp_path):
    res = scenario(t_end=3e-5, every=4, batch=3, displacement=True).run(
        out=tmp_path, progress=False
    )
    sol = res.solution
    assert len(sol.t) == 31
    beads = temporal(tmp_path / "run.rrd", "/crystal/beads")
    np.testing.assert_array_equal(beads["sim_time"], sim_time_ns(sol.t[::4]))
    assert len(beads["sim_time"]) == 8
    expected = res.system.geometry.sites + res.system.displacement(sol.u[::4])
    np.testing.assert_array_equal(beads["Points2D:positions"], expected.astype(np.float32))


def test_events_logged_at_their_sim_time(tmp_path):
    sc = scenario(t_end=3e-5)
    system = sc.build_system()
    problem = sc.problem(system)
    (observer,) = sc.observers(tmp_path)

    def affect(integrator):
        integrator.info["note"] = "marked"

    mark = PresetTimeCallback((1.2e-5,), affect, name="mark")
    sol = solve(
        problem,
        saveat=SAVE_EVERY,
        callback=mark,
        observers=observe(system, [observer]),
        progress=False,
    )
    assert [e.name for e in sol.events] == ["mark"]
    events = temporal(tmp_path / "run.rrd", "/events")
    np.testing.assert_array_equal(events["sim_time"], [12_000])
    assert events["TextLog:text"][0] == ["mark[0] at t = 1.2e-05 s: note = marked"]
    assert events["TextLog:level"][0] == ["INFO"]
    assert len(temporal(tmp_path / "run.rrd", "/crystal/beads")["sim_time"]) == len(sol.t)


def test_two_runs_in_one_process_get_their_own_recordings(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    scenario(t_end=1e-5).run(out=a, progress=False)
    scenario(t_end=2e-5).run(out=b, progress=False)
    ra = RrdReader(a / "run.rrd").recordings()[0]
    rb = RrdReader(b / "run.rrd").recordings()[0]
    assert ra.recording_id != rb.recording_id
    assert len(temporal(a / "run.rrd", "/crystal/beads")["sim_time"]) == 11
    assert len(temporal(b / "run.rrd", "/crystal/beads")["sim_time"]) == 21


def test_a_batch_rerun_refuses_fails_the_run(tmp_path, monkeypatch):
    """A batch Rerun refuses (here its send_columns raises, as for a full disk) fails the run
    with an ObserverError naming the observer, and the samples saved so far are written."""
    import rerun as rr

    sent = []
    send_columns = rr.RecordingStream.send_columns

    def refuse_the_second_batch(self, entity_path, **kwargs):
        sent.append(entity_path)
        if sent.count("crystal/beads") == 2:
            raise OSError("disk full")
        send_columns(self, entity_path, **kwargs)

    monkeypatch.setattr(rr.RecordingStream, "send_columns", refuse_the_second_batch)
    with pytest.raises(ObserverError, match="'rerun' failed: OSError: disk full") as err:
        scenario(t_end=1e-3, batch=4).run(out=tmp_path, progress=False)
    # refused at the second batch of 4: the run stops at the end of the solver's batch of
    # samples (up to 256, handed to the observer at once) that held it, long before t_end
    assert 8 <= len(err.value.solution.t) <= 1 + 256 < 1001
    assert (tmp_path / "solution.npz").is_file()


def test_bad_options_are_rejected():
    msg = "[observers.0.mode] 'stream' is not allowed: expected one of save, spawn, connect"
    with pytest.raises(ScenarioError, match=exact(msg)):
        scenario(mode="stream")
    msg = "[observers.0.every] 0 is not allowed: expected an integer ≥ 1"
    with pytest.raises(ScenarioError, match=exact(msg)):
        scenario(every=0)


def test_striker_logged_at_its_centre(run):
    """The exterior striker's centre (m) is sphere_sites + its displacement, and it moves at
    v0 along its direction at t = 0."""
    res, path = run
    sol, system = res.solution, res.system
    (s,) = system.strikers
    strikers = temporal(path, "/crystal/strikers")
    np.testing.assert_array_equal(strikers["sim_time"], sim_time_ns(sol.t))
    got = strikers["Points2D:positions"]
    assert got.shape == (len(sol.t), 1, 2)
    q = slice(2 * s.sphere, 2 * s.sphere + 2)
    expected = (system.sphere_sites[s.sphere] + sol.u[:, q]).astype(np.float32)
    np.testing.assert_array_equal(got[:, 0].astype(np.float32), expected)
    # It starts at v0 along its direction: over its first 3 µs (contact has barely slowed it,
    # by < 0.1 %) it covers v0 × 3 µs = 1.2 µm; float32 centres near 0.065 m resolve 7.5 nm,
    # so 1 % of v0.
    velocity = (got[3, 0].astype(float) - got[0, 0]) / (3 * SAVE_EVERY)
    np.testing.assert_allclose(velocity, 0.4 * np.asarray(s.direction), rtol=0, atol=4e-3)
    np.testing.assert_allclose(
        sol.u[0, system.nq + 2 * s.sphere : system.nq + 2 * s.sphere + 2],
        0.4 * np.asarray(s.direction),
    )
    info = static(path, "/crystal/strikers")
    assert info["Points2D:radii"] == [pytest.approx(s.radius)]
    assert len(info["Points2D:colors"]) == 1
    assert info["Points2D:colors"][0] not in speed_colors().tolist()
    np.testing.assert_array_equal(info["Transform3D:scale"], [[1, -1, 1]])
    # A single strike has no moving walls, so no such entity.
    assert not RrdReader(path).stream().filter(content="/crystal/moving_walls").to_chunks()


@pytest.fixture(scope="module")
def interior(tmp_path_factory):
    """The size-5 hexagon struck from inside: six walls that freeze at about 0.29 ms."""
    out = tmp_path_factory.mktemp("rerun_interior")
    res = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "strikers": [{"kind": "interior", "site": [0.0, 0.0]}],
            "run": {"t_end": 4e-4, "save_every": 2e-6},
            "observers": [{"kind": "rerun", "path": "run.rrd", "batch": 64}],
        }
    ).run(out=out, progress=False)
    return res, out / "run.rrd"


def test_moving_walls_logged_as_segments(interior):
    res, path = interior
    sol, system = res.solution, res.system
    walls = system.moving_walls
    assert len(walls) == 6 and not system.strikers
    segments = temporal(path, "/crystal/moving_walls")
    np.testing.assert_array_equal(segments["sim_time"], sim_time_ns(sol.t))
    strips = segments["LineStrips2D:strips"]
    assert strips.shape == (len(sol.t), 6, 2, 2)
    radius = system.geometry.radius
    for k, w in enumerate(walls):
        n = np.asarray(w.normal)
        gap = system.arrays.mwall_gap[k]
        foot = system.geometry.sites[w.bead] - (gap - sol.u[:, w.dof])[:, None] * n
        middle = strips[:, k].astype(float).mean(axis=1)
        np.testing.assert_allclose(middle, foot, rtol=0, atol=1e-6 * radius)
        # A segment 2R long, perpendicular to the normal.
        d = strips[:, k, 1].astype(float) - strips[:, k, 0]
        np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 2 * radius, rtol=1e-5)
        np.testing.assert_allclose(d @ n, 0.0, atol=1e-5 * radius)
    # The walls moved outwards (towards their beads) before freezing.
    assert np.all(sol.u[:, [w.dof for w in walls]].max(axis=0) > 1e-7)

    freezes = [e for e in sol.events if e.name == "freeze"]
    assert sorted(e.info["wall"] for e in freezes) == list(range(6))
    for e in freezes:
        after = segments["sim_time"] > sim_time_ns(e.t)
        assert after.sum() > 10
        frozen = strips[after, e.info["wall"]]
        np.testing.assert_array_equal(frozen, np.broadcast_to(frozen[0], frozen.shape))
    # Frozen where they started: back at displacement 0.
    for k, w in enumerate(walls):
        start = strips[0, k]
        np.testing.assert_allclose(strips[-1, k], start, atol=1e-6 * radius)
        assert sol.u[-1, w.dof] == 0.0

    info = static(path, "/crystal/moving_walls")
    np.testing.assert_array_equal(info["Transform3D:scale"], [[1, -1, 1]])
    assert info["LineStrips2D:colors"] != static(path, "/crystal/walls")["LineStrips2D:colors"]
    assert not RrdReader(path).stream().filter(content="/crystal/strikers").to_chunks()


def test_v_max_and_arrow_set_the_scales(tmp_path):
    res = scenario(t_end=2e-5, v_max=0.05, arrow=3.0).run(out=tmp_path, progress=False)
    path = tmp_path / "run.rrd"
    sol, system = res.solution, res.system
    radius = system.geometry.radius
    scale = static(path, "/crystal/velocity")["arrow_scale_s"][0]
    assert scale == pytest.approx(3.0 * radius / 0.05, rel=1e-15)  # 3 radii at 0.05 m/s
    arrows = temporal(path, "/crystal/velocity")["Arrows2D:vectors"]
    # within option precision (1e-3) of v_max
    np.testing.assert_allclose(
        arrows, system.velocity(sol.u) * scale, rtol=0, atol=1e-3 * 0.05 * scale
    )
    assert static(path, "/crystal/beads")["color_speed_max_m_s"] == [0.05]
    # beads faster than v_max get the top colour; the struck bead reaches 0.064 m/s
    colours = temporal(path, "/crystal/beads")["Points2D:colors"].astype(np.uint32)
    fast = system.speed(sol.u) > 0.05 * (1 + 1e-6)
    assert fast.any()
    assert np.all(colours[fast] == speed_colors()[-1])


@pytest.mark.parametrize(
    ("opts", "call"),
    [
        ({"mode": "spawn"}, ("spawn",)),
        ({"mode": "connect"}, ("connect_grpc", None)),
        (
            {"mode": "connect", "url": "rerun+http://10.0.0.7:9876/proxy"},
            ("connect_grpc", "rerun+http://10.0.0.7:9876/proxy"),
        ),
    ],
)
def test_spawn_and_connect_modes_call_rerun_and_write_no_file(tmp_path, monkeypatch, opts, call):
    """The viewer calls are replaced by recorders: nothing is spawned or connected to."""
    import rerun as rr

    calls = []
    monkeypatch.setattr(
        rr.RecordingStream, "spawn", lambda self, **kw: calls.append(("spawn",)), raising=True
    )
    monkeypatch.setattr(
        rr.RecordingStream,
        "connect_grpc",
        lambda self, url=None, **kw: calls.append(("connect_grpc", url)),
        raising=True,
    )
    res = scenario(t_end=5e-6, **opts).run(out=tmp_path, progress=False)
    assert res.solution.retcode == "Success"
    assert calls == [call]
    assert not (tmp_path / "run.rrd").exists()


def test_interior_walls_energy_sets_the_colour_scale(interior):
    """Six walls of a bead's mass at 0.4 m/s among the 60 beads left: E = 6 · ½ m v0²,
    M = 60 m, so the top is 3 √(2E/M) = 3 · 0.4 · √(6/60)."""
    res, path = interior
    assert res.system.n_beads == 60
    top = static(path, "/crystal/beads")["color_speed_max_m_s"][0]
    assert top == pytest.approx(3 * 0.4 * np.sqrt(6 / 60), rel=1e-12)
    # no striker direction, so no front rows; six freezes, so no "no events" line
    assert not RrdReader(path).stream().filter(content="/front/**").to_chunks()
    texts = temporal(path, "/events")["TextLog:text"]
    assert len(texts) == 6 and all(t[0].startswith("freeze[") for t in texts)


def test_wall_labels_sit_outside_the_basin_clear_of_the_striker(run):
    res, path = run
    g, system = res.system.geometry, res.system
    labels = static(path, "/crystal/labels")
    assert labels["Points2D:labels"] == [w.name for w in g.walls]
    assert labels["Points2D:show_labels"] == [True]
    sites = np.asarray(labels["Points2D:positions"])
    striker = system.sphere_sites[system.strikers[0].sphere]
    for site, wall in zip(sites, g.walls, strict=True):
        # three radii outside the wall's line, on the side away from the beads
        depth = (site - np.asarray(wall.start)) @ np.asarray(wall.normal)
        assert depth == pytest.approx(-3 * g.radius)
        assert np.hypot(*(site - striker)) >= 3 * g.radius * (1 - 1e-12)
        beads = np.hypot(*(g.sites - site).T)
        assert beads.min() > 3 * g.radius
    # the striker's label is kept for hovering, not drawn over the "top" label
    assert static(path, "/crystal/strikers")["Points2D:show_labels"] == [False]


def independent_rows(system) -> np.ndarray:
    """Row of each bead counted from the struck bead's row (1) along the strike, √3R apart."""
    s = system.strikers[0]
    rel = (system.geometry.sites - system.geometry.sites[s.target]) @ np.asarray(s.direction)
    return np.rint(rel / (np.sqrt(3) * system.geometry.radius)).astype(int) + 1


def test_front_rows_maxima_and_arrival(run):
    """The size-4 hexagon has 7 rows: m_k(t) of each, and row k at the time of m_k's first
    peak; no front speed (the front never reaches row 10)."""
    res, path = run
    sol, system = res.solution, res.system
    rows = independent_rows(system)
    assert rows.max() == 7
    speed = system.speed(sol.u)
    expected = np.stack([speed[:, rows == k].max(axis=1) for k in range(1, 8)], axis=1)
    got = temporal(path, "/front/row_max")
    np.testing.assert_array_equal(got["sim_time"], sim_time_ns(sol.t))
    np.testing.assert_allclose(got["Scalars:scalars"], expected, rtol=1e-15)
    names = static(path, "/front/row_max")["SeriesLines:names"]
    assert names == [f"row {k} max |v| (m/s)" for k in range(1, 8)]

    arrival = temporal(path, "/front/arrival/rows")
    k = arrival["Scalars:scalars"][:, 0]
    t = arrival["sim_time"] * 1e-9
    # the front peaks in row 1 at ~50 µs, then ~35 µs per row (√3R at ~425 m/s): rows 1 and
    # 2 within the run's 100 µs, in that order
    assert list(k[:2]) == [1.0, 2.0]
    assert 40e-6 < t[0] < t[1] < 100e-6
    for row, time in zip(k, t, strict=True):
        m = expected[:, int(row) - 1]
        peak = int(np.argmin(np.abs(sol.t - time)))
        # the peak: m_k's largest sample near t_k reaches half of m_k's maximum
        near = m[max(peak - 1, 0) : peak + 2]
        assert near.max() >= 0.5 * m.max()
    assert not RrdReader(path).stream().filter(content="/front/arrival/fit").to_chunks()
    text = static(path, "/info/front")["TextDocument:text"][0]
    assert "did not reach row 10" in text and "| 1 |" in text


def test_front_speed_line_when_the_front_reaches_row_10(tmp_path):
    """Size 6: 11 rows, 0.6 ms. The fit joins (t_1, 1) and (t_10, 10), named with the speed
    9h / (t_10 − t_1), which is metrics.json's front speed."""
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 6},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 6e-4, "save_every": SAVE_EVERY},
            "observers": [{"kind": "rerun", "path": "run.rrd"}],
        }
    )
    res = sc.run(out=tmp_path, progress=False)
    path = tmp_path / "run.rrd"
    speed = res.metrics["front_speed"]
    assert 300 < speed < 600
    fit = temporal(path, "/front/arrival/fit")
    assert list(fit["Scalars:scalars"][:, 0]) == [1.0, 10.0]
    t1, t10 = fit["sim_time"] * 1e-9
    h = np.sqrt(3) * res.system.geometry.radius
    assert 9 * h / (t10 - t1) == pytest.approx(speed, rel=1e-5)  # times rounded to 1 ns
    assert static(path, "/front/arrival/fit")["SeriesLines:names"] == [
        f"front speed {speed:.4g} m/s"
    ]
    assert f"**{speed:.4g} m/s**" in static(path, "/info/front")["TextDocument:text"][0]


def test_a_run_without_events_says_so(run):
    _, path = run
    events = temporal(path, "/events")
    np.testing.assert_array_equal(events["sim_time"], [0])
    assert events["TextLog:text"][0] == ["no events in this run"]


def test_the_scenario_panel_holds_the_resolved_scenario(run):
    import re
    import tomllib

    res, path = run
    text = static(path, "/info/scenario")["TextDocument:text"][0]
    assert "37 beads" in text and f"{res.system.n_wall_contacts} wall contacts" in text
    toml = re.search(r"```toml\n(.*)```", text, re.S).group(1)

    def without_none(x):
        if isinstance(x, dict):
            return {k: without_none(v) for k, v in x.items() if v is not None}
        if isinstance(x, list):
            return [without_none(v) for v in x]
        return x

    assert tomllib.loads(toml) == without_none(res.metrics["scenario"])


def test_a_basin_of_many_walls_shows_their_names_on_hover_only(tmp_path):
    """The circle's many short walls: labels kept (hover), not drawn over each other."""
    res = scenario_from_dict(
        {
            "basin": {"shape": "circle", "size": 7},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-6, "save_every": SAVE_EVERY},
            "observers": [{"kind": "rerun", "path": "run.rrd"}],
        }
    ).run(out=tmp_path, progress=False)
    walls = res.system.geometry.walls
    assert len(walls) > 8
    labels = static(tmp_path / "run.rrd", "/crystal/labels")
    assert labels["Points2D:labels"] == [w.name for w in walls]
    assert labels["Points2D:show_labels"] == [False]


def test_a_callback_that_raises_leaves_a_recording_that_says_it_failed(tmp_path):
    """A Python callback of the user's raising mid-run: the recording is still finished (its
    status "failed", every sample before the break in it) and the exception carries them."""
    from granplug.app.recording import IncompleteRecordingWarning, load_recording

    sc = scenario(t_end=1e-4)
    system = sc.build_system()
    problem = sc.problem(system)
    (observer,) = sc.observers(tmp_path)

    def broken(integrator):
        raise KeyError("the user's callback broke")

    with pytest.raises(KeyError, match="the user's callback broke") as err:
        solve(
            problem,
            saveat=SAVE_EVERY,
            callback=PresetTimeCallback((3.05e-5,), broken, name="broken"),
            observers=observe(system, [observer]),
            progress=False,
        )
    sol = err.value.solution
    assert sol.retcode == "Failure" and sol.message.startswith("KeyError")
    assert len(sol.t) == 31 and sol.t[-1] == pytest.approx(3e-5, rel=1e-12)  # 0 ... 30 µs
    with pytest.warns(IncompleteRecordingWarning, match="its run failed at t = 3.05e-05 s"):
        rec = load_recording(tmp_path / "run.rrd")
    assert str(rec["status"]) == "failed"
    np.testing.assert_allclose(rec["t"], sol.t, rtol=0, atol=0.51e-9)
