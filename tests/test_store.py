"""The on-disk sample store: read back equal to the in-memory samples, lazily, and complete up
to the point where an interrupted run stopped."""

from __future__ import annotations

import numpy as np
import pytest

from granplug import Observer, ObserverError, hookimpl
from granplug.app.plugins import Plugins
from granplug.app.scenario import scenario_from_dict
from granplug.app.store import SampleWriter, load_samples


def _scenario(**observer):
    return scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 1e-4, "save_every": 2e-6},
            "observers": [{"kind": "store", **observer}],
        }
    )


def test_store_reads_back_the_samples(tmp_path):
    res = _scenario().run(tmp_path, progress=False)
    s = load_samples(tmp_path / "samples")
    assert isinstance(s.u, np.memmap) and len(s) == len(res.solution.t) == 51
    np.testing.assert_array_equal(s.t, res.solution.t)
    np.testing.assert_array_equal(s.u, res.solution.u)
    np.testing.assert_array_equal(s.velocity, res.system.velocity(res.solution.u))
    np.testing.assert_array_equal(s.arrays["position"], res.system.geometry.sites)
    assert list(s.arrays["material"]) == ["steel"] * 37


def test_every_nth_sample(tmp_path):
    res = _scenario(every=5).run(tmp_path, progress=False)
    s = load_samples(tmp_path / "samples")
    np.testing.assert_array_equal(s.t, res.solution.t[::5])


class Crash(Observer):
    """Stands for a run that dies part way (the process killed, a disk full elsewhere)."""

    name = "crash-for-tests"

    def on_sample(self, t, state):
        if t > 5e-5:
            raise RuntimeError("power cut")


class CrashPlugin:
    @hookimpl
    def register_observers(self, register):
        register(Crash)


def test_an_interrupted_run_keeps_what_was_written(tmp_path):
    pl = Plugins(entry_points=False)
    pl.add(CrashPlugin(), name="crash", distribution="tests")
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 1e-4, "save_every": 2e-6},
            "observers": [{"kind": "store"}, {"kind": "crash-for-tests"}],
        },
        plugins=pl,
    )
    with pytest.raises(ObserverError, match="power cut"):
        sc.run(tmp_path, progress=False)
    s = load_samples(tmp_path / "samples")
    assert len(s) == 27  # 0, 2, ..., 52 µs: the store ran before the crash at 52 µs
    np.testing.assert_allclose(s.t, np.arange(27) * 2e-6, rtol=1e-12, atol=1e-18)


def test_a_half_written_row_is_ignored(tmp_path):
    w = SampleWriter(tmp_path / "s", 3, {"nq": 1, "n_beads": 0})
    w.append(0.0, np.array([1.0, 2.0, 3.0]))
    w.append(1.0, np.array([4.0, 5.0, 6.0]))
    w.close()
    with open(tmp_path / "s" / "u.f64", "ab") as fh:  # a crash mid-row
        fh.write(np.float64(7.0).tobytes())
    s = load_samples(tmp_path / "s")
    assert len(s) == 2 and s.u[1, 2] == 6.0
    with pytest.raises(FileNotFoundError, match="not a granplug sample store"):
        load_samples(tmp_path)
