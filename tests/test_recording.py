"""``granplug.app.recording.load_recording``: a run's .rrd file read back with Rerun's own reader.

Every recording here goes to a file (mode "save"): nothing opens a network connection, and
rerun's analytics stay off through ``CI`` (see tests/test_rerun_observer.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import rrd_verify
from granplug_plugins.observers.rerun import wave_speed_scale

from granplug.app.recording import IncompleteRecordingWarning, RecordingError, load_recording
from granplug.app.scenario import scenario_from_dict

SAVE_EVERY = 1e-6
T_END = 6e-5
TINY = 1e-35  # m/s: float32 subnormals (the wave's exponentially small tail ahead of it)


def scenario(t_end: float = T_END, **rerun_opts):
    """The size-5 hexagon struck on its top edge at 0.4 m/s, recorded to run.rrd."""
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 5},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            # solution.npz as the exact reference the recording is compared with
            "run": {"t_end": t_end, "save_every": SAVE_EVERY, "sample_dtype": "float64"},
            "observers": [{"kind": "rerun", "path": "run.rrd", **rerun_opts}],
        }
    )


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One short run in batches of 16 samples (61 samples: several batches, a partial last),
    recorded with every sample's centres and the arrows as float32 holds them."""
    out = tmp_path_factory.mktemp("recording")
    res = scenario(batch=16, displacement=True, precision=0.0).run(out=out, progress=False)
    return res, out


def test_round_trip_equals_the_samples(run):
    res, out = run
    sol, system = res.solution, res.system
    rec = load_recording(out / "run.rrd")
    npz = np.load(out / "solution.npz")
    assert set(npz.files) - {"material", "row"} <= set(rec)
    n, nt = system.n_beads, len(sol.t)
    assert nt == round(T_END / SAVE_EVERY) + 1
    assert rec["t"].shape == (nt,) and rec["position"].shape == (n, 2)
    assert rec["displacement"].shape == rec["velocity"].shape == (nt, n, 2)
    # times: whole nanoseconds on the sim_time timeline
    np.testing.assert_allclose(rec["t"], sol.t, rtol=0, atol=0.51e-9)
    # the sites at t = 0 are exact (stored as float64 statics)
    np.testing.assert_array_equal(rec["position"], npz["position"])
    assert float(rec["t_position"]) == 0.0
    # current centres to float32 precision
    centres = npz["position"] + npz["displacement"]
    np.testing.assert_array_equal(
        (rec["position"] + rec["displacement"]).astype(np.float32), centres.astype(np.float32)
    )
    eps = np.finfo(np.float32).eps
    size = np.abs(npz["position"]).max()
    np.testing.assert_allclose(rec["displacement"], npz["displacement"], rtol=0, atol=eps * size)
    assert np.abs(npz["displacement"]).max() > 1e3 * eps * size  # the strike moved beads
    # velocities to float32 precision (the arrows are float32 vectors v × scale; below
    # float32's smallest normal number, ~1e-38 × scale, only absolutely)
    np.testing.assert_allclose(rec["velocity"], npz["velocity"], rtol=4 * eps, atol=TINY)
    np.testing.assert_array_equal(rec["velocity"][npz["velocity"] == 0], 0.0)
    assert np.abs(npz["velocity"]).max() > 0.1
    # energies are float64 scalars: as exact as the one-sample sums are to the stacked ones
    np.testing.assert_allclose(rec["kinetic_energy"], npz["kinetic_energy"], rtol=1e-14)
    np.testing.assert_allclose(rec["total_energy"], npz["total_energy"], rtol=1e-14)


def test_rerun_verifies_the_file(run):
    _, out = run
    rrd_verify(out / "run.rrd")


def test_every_nth_sample(tmp_path):
    res = scenario(t_end=2e-5, every=3, batch=4).run(out=tmp_path, progress=False)
    sol, system = res.solution, res.system
    rec = load_recording(tmp_path / "run.rrd")
    np.testing.assert_allclose(rec["t"], sol.t[::3], atol=0.51e-9, rtol=0)
    bound = float(rec["velocity_precision"]) * (1 + 1e-12)
    np.testing.assert_allclose(rec["velocity"], system.velocity(sol.u[::3]), rtol=0, atol=bound)
    np.testing.assert_allclose(rec["kinetic_energy"], system.kinetic_energy(sol.u[::3]), rtol=1e-14)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """The run of ``run``, recorded with the observer's defaults."""
    out = tmp_path_factory.mktemp("default-recording")
    return scenario(batch=16).run(out=out, progress=False), out


def test_by_default_velocities_are_within_the_stated_precision(default_run):
    """Arrows are rounded to within option precision (1e-3) of the colour scale's top, and the
    recording says how far that is in m/s; a bead at rest stays exactly at rest."""
    res, out = default_run
    rec = load_recording(out / "run.rrd")
    npz = np.load(out / "solution.npz")
    v_max = wave_speed_scale(res.system)[0]
    bound = float(rec["velocity_precision"])
    assert 0.25e-3 * v_max < bound <= 1e-3 * v_max  # a power of two of the arrows' units
    err = np.abs(rec["velocity"] - npz["velocity"])
    assert err.max() <= bound * (1 + 1e-12)
    assert err.max() > 0.25 * bound  # rounded, not float32's own 6e-8
    np.testing.assert_array_equal(rec["velocity"][npz["velocity"] == 0], 0.0)
    np.testing.assert_allclose(rec["kinetic_energy"], npz["kinetic_energy"], rtol=1e-14)


def test_by_default_no_centres_and_a_key_error_that_says_why(default_run):
    _, out = default_run
    rec = load_recording(out / "run.rrd")
    assert "displacement" not in rec
    with pytest.raises(KeyError, match="displacement = true.*solution.npz"):
        rec["displacement"]
    np.testing.assert_array_equal(rec["position"], np.load(out / "solution.npz")["position"])


def test_the_default_recording_is_smaller(tmp_path):
    """Without per-sample centres and with rounded arrows, the samples of a run (0.5 ms, the
    wave reflected all over the crystal) take well under two thirds of the room they take at
    full precision with centres: the centres alone are a third of them."""

    def size(name: str, t_end: float, **opts) -> int:
        scenario(t_end=t_end, **opts).run(out=tmp_path / name, progress=False)
        return (tmp_path / name / "run.rrd").stat().st_size

    # the samples' part of a file: less what a run of two samples writes (layout, texts)
    full = size("full", 5e-4, displacement=True, precision=0.0) - size(
        "full0", SAVE_EVERY, displacement=True, precision=0.0
    )
    small = size("small", 5e-4) - size("small0", SAVE_EVERY)
    assert 0 < small < 0.6 * full


def test_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no recording at"):
        load_recording(tmp_path / "nothing.rrd")


@pytest.mark.parametrize("content", [b"", b"not a recording at all\n", b"RRF2" + bytes(200)])
def test_a_file_that_is_not_an_rrd(tmp_path, content):
    path = tmp_path / "bad.rrd"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match="not a readable Rerun recording"):
        load_recording(path)


def test_a_folder(tmp_path):
    with pytest.raises(RecordingError, match="not a file"):
        load_recording(tmp_path)


def test_a_rerun_recording_of_something_else(tmp_path):
    import rerun as rr

    rec = rr.RecordingStream(application_id="not-granplug")
    rec.save(tmp_path / "other.rrd")
    rec.log("points", rr.Points2D([[0.0, 0.0]]))
    rec.disconnect()
    with pytest.raises(RecordingError, match="not a granplug recording.*'not-granplug'"):
        load_recording(tmp_path / "other.rrd")


def test_a_granplug_recording_without_samples(tmp_path):
    import rerun as rr

    rec = rr.RecordingStream(application_id="granplug")
    rec.save(tmp_path / "empty.rrd")
    rec.log("info", rr.TextDocument("nothing here"), static=True)
    rec.disconnect()
    with pytest.raises(RecordingError, match="no samples of /crystal/beads"):
        load_recording(tmp_path / "empty.rrd")


@pytest.fixture(scope="module")
def long_run(tmp_path_factory):
    """A recording (every sample's centres, arrows as float32 holds them) long enough (1001
    samples in batches of 16, ~2.1 MB) that a tenth of it
    lies well past its statics and blueprint (~70 kB) and before what the run's end adds
    (~90 kB: the front's arrival times and the layout again)."""
    out = tmp_path_factory.mktemp("long")
    res = scenario(t_end=1e-3, batch=16, displacement=True, precision=0.0).run(
        out=out, progress=False
    )
    return res, out, (out / "run.rrd").read_bytes()


def cut_at(tmp_path, data: bytes, n: int):
    cut = tmp_path / f"cut{n}.rrd"
    cut.write_bytes(data[:n])
    return cut


def test_a_whole_recording_says_it_is_complete(long_run, recwarn):
    res, out, _ = long_run
    rec = load_recording(out / "run.rrd")
    assert str(rec["status"]) == "complete" and not bool(rec["truncated"])
    assert float(rec["t_reached"]) == res.solution.t_reached == 1e-3
    assert not [w for w in recwarn if w.category is IncompleteRecordingWarning]


@pytest.mark.parametrize("fraction", [0.1, 0.4, 0.7])
def test_a_recording_cut_short_loads_its_whole_batches(long_run, tmp_path, fraction):
    """A file cut at any byte past its first batch (a copy stopped early, a run killed while
    writing) gives every sample of its whole batches, exactly, and says it is incomplete."""
    res, out, data = long_run
    npz = np.load(out / "solution.npz")
    with pytest.warns(IncompleteRecordingWarning) as caught:
        rec = load_recording(cut_at(tmp_path, data, int(fraction * len(data))))
    k = len(rec["t"])
    nt = len(res.solution.t)
    # whole batches of 16 only; about that fraction of them (samples are most of the bytes;
    # the end of the run adds the front, scenario and layout, over 10% of this short file)
    assert k % 16 == 0 and 0 < k < nt
    assert abs(k / nt - fraction) < 0.1
    assert str(rec["status"]) == "running" and bool(rec["truncated"])
    assert np.isnan(rec["t_reached"])
    message = str(caught[0].message)
    assert message.endswith(
        "the file ends before its run did (cut short, or the run was killed); "
        f"recovered {k} samples, t = 0 … {rec['t'][-1]:.6g} s"
    )
    np.testing.assert_allclose(rec["t"], npz["t"][:k], rtol=0, atol=0.51e-9)
    np.testing.assert_allclose(
        rec["velocity"], npz["velocity"][:k], rtol=4 * np.finfo(np.float32).eps, atol=TINY
    )
    np.testing.assert_allclose(rec["total_energy"], npz["total_energy"][:k], rtol=1e-14)


def test_a_recording_cut_in_its_footer_keeps_every_sample(long_run, tmp_path):
    res, _, data = long_run
    with pytest.warns(IncompleteRecordingWarning, match=r"footer is missing\); recovered 1001 "):
        rec = load_recording(cut_at(tmp_path, data, len(data) - 20))
    assert len(rec["t"]) == len(res.solution.t) == 1001
    assert str(rec["status"]) == "complete" and bool(rec["truncated"])


@pytest.mark.parametrize("n", [2_000, 8_000, 20_000])
def test_a_recording_cut_inside_its_statics(long_run, tmp_path, n):
    """Cut before the first batch of samples: nothing to recover, and the message says why."""
    _, _, data = long_run
    with pytest.raises(
        RecordingError,
        match=r"ends before its first whole sample: the file "
        r"was cut short, or its run was stopped before the first batch of "
        r"samples was written$",
    ):
        load_recording(cut_at(tmp_path, data, n))
