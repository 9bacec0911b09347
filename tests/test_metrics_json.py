"""metrics.json is strict JSON: a number that is not finite (NaN, inf) is written as null with
the reason beside it, and a figure that means nothing for a run (the drift of a crystal with no
energy, the front speed of a run without a front, anything measured on one sample) is null
with the reason why. Its retcode and message tell how the run ended, as the exit status does."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest
from conftest import hexagon_toml

from granplug import Observer, hookimpl
from granplug.app.cli import main
from granplug.app.plugins import Plugins
from granplug.app.recording import IncompleteRecordingWarning, RecordingError, load_recording
from granplug.app.scenario import scenario_from_dict
from granplug.physics import measures


def strict(text: str) -> dict:
    """Parse as JSON readers other than Python's do: NaN and Infinity are not JSON."""

    def refuse(token):
        raise AssertionError(f"{token} in metrics.json")

    return json.loads(text, parse_constant=refuse)


class NotANumber(Observer):
    name = "not-a-number"

    def result(self):
        return {"odd_ratio": float("nan"), "too_far": float("inf"), "fine": 2.5}


class Plugin:
    @hookimpl
    def register_observers(self, register):
        register(NotANumber)


def run(tmp_path, data: dict, plugins=None) -> dict:
    base = {"basin": {"shape": "hexagon", "size": 11}, "run": {"t_end": 2e-5, "save_every": 1e-6}}
    scenario_from_dict({**base, **data}, plugins=plugins).run(tmp_path, progress=False)
    return strict((tmp_path / "metrics.json").read_text())


def test_an_observers_nan_and_inf_become_null_with_the_reason(tmp_path):
    pl = Plugins(entry_points=False)
    pl.add(Plugin(), name="nan", distribution="tests")
    m = run(
        tmp_path,
        {
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "observers": [{"kind": "not-a-number"}],
        },
        plugins=pl,
    )
    assert m["odd_ratio"] is None and m["too_far"] is None and m["fine"] == 2.5
    assert m["odd_ratio_reason"] == "not a finite number from observer 'not-a-number'"
    assert m["too_far_reason"] == "not a finite number from observer 'not-a-number'"


def test_a_crystal_at_rest_has_no_energy_drift_and_no_front(tmp_path):
    m = run(tmp_path, {})
    assert m["energy_drift"] is None and m["front_speed"] is None
    assert m["energy_drift_reason"] == (
        "no energy to speak of: the total energy never exceeds 1e-20 J"
    )
    assert m["front_speed_reason"] == "no striker"
    # rounding in the wall positions (overlaps of ~1e-19 m) leaves ~1e-38 J: noise, no energy
    assert m["max_kinetic_energy"] < 1e-30


def test_a_front_that_has_not_reached_row_ten(tmp_path):
    # 20 µs: the front (~430 m/s) has crossed about 0.5 of the 9h = 0.14 m to row 10
    m = run(tmp_path, {"strikers": [{"kind": "single", "edge": "top", "v0": 0.4}]})
    assert m["front_speed"] is None
    assert m["front_speed_reason"] == (
        "the front's first peak did not reach row 10 before the run ended"
    )
    # a strike carries energy: ½ M v0² with M the steel bead's mass
    mass = 8000 * 4 / 3 * np.pi * 9.025e-3**3
    assert m["energy_drift"] is not None and m["energy_drift"] < 1e-3
    assert "energy_drift_reason" not in m
    assert m["max_kinetic_energy"] <= 0.5 * mass * 0.4**2


def test_a_crystal_with_fewer_than_ten_rows(tmp_path):
    data = {
        "basin": {"shape": "hexagon", "size": 4},  # 7 rows
        "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
    }
    m = run(tmp_path, data)
    assert m["front_speed"] is None
    assert m["front_speed_reason"] == "the crystal has 7 rows along the strike, fewer than 10"


def test_strikers_in_two_directions_have_no_front_speed(tmp_path):
    strikers = [
        {"kind": "single", "edge": "top", "v0": 0.4},
        {"kind": "single", "edge": "bottom", "v0": 0.4},
    ]
    m = run(tmp_path, {"strikers": strikers})
    assert m["front_speed"] is None
    assert m["front_speed_reason"] == "the strikers do not share one direction"


def test_energy_drift_below_the_floor_is_nan():
    t = np.linspace(0.0, 1.0, 5)
    assert np.isnan(measures.energy_drift(np.array([1e-38, 3e-38, 2e-38, 0, 1e-38]), t))
    # just above the floor it is measured: max |E − E(0)| / max |E|
    e = 2e-20 * np.array([1.0, 1.5, 1.0, 1.0, 1.0])
    assert measures.energy_drift(e, t) == 0.5 / 1.5


def test_a_run_that_kept_one_sample_says_why_its_figures_are_null(tmp_path):
    m = run(
        tmp_path,
        {
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-5, "save_every": 1e-6, "keep_samples": False},
        },
    )
    why = (
        "the run kept only its last sample (run.keep_samples = false): the energy and front "
        "observers measure it as the run goes"
    )
    for key in ("max_kinetic_energy", "energy_drift", "front_speed"):
        assert m[key] is None and m[f"{key}_reason"] == why


def test_one_sample_gives_no_drift_and_no_front_whoever_measures_them(tmp_path):
    # saveat = [t_end]: the run's only sample is its last
    m = run(
        tmp_path,
        {
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-5, "saveat": [2e-5]},
            "observers": [{"kind": "energy", "plot": ""}, {"kind": "front", "plot": ""}],
        },
    )
    assert m["solver"]["samples"] == 1
    for key in ("energy_drift", "front_speed"):
        assert m[key] is None and m[f"{key}_reason"] == "fewer than two samples"


ENDINGS = {
    # how the run ends: (its extra observers, what the exit status is, metrics.json's
    # retcode, the start of its message)
    "complete": ([], 0, "Success", ""),
    "an observer failing in on_start": (
        [{"kind": "faulty", "at": "on_start"}],
        1,
        "Failure",
        "observer 'faulty' failed: RuntimeError: broken in on_start",
    ),
    "an observer failing in on_finish": (
        [{"kind": "faulty", "at": "on_finish"}],
        1,
        "Failure",
        "observer 'faulty' failed: RuntimeError: broken in on_finish",
    ),
    "SIGINT mid-run": (
        [{"kind": "faulty", "at": "on_sample", "signal": True}],
        130,
        "Interrupted",
        "interrupted by SIGINT",
    ),
    "SIGINT while the files are written": (
        [{"kind": "faulty", "at": "on_finish", "signal": True}],
        130,
        "Interrupted",
        "interrupted by SIGINT after the integration ended",
    ),
}


@pytest.mark.parametrize("ending", list(ENDINGS))
def test_metrics_json_and_the_exit_status_tell_the_same_story(tmp_path, faulty, ending):
    extra, status, retcode, message = ENDINGS[ending]
    scenario = tmp_path / "s.toml"
    observers = ({"kind": "rerun", "path": "run.rrd"}, *extra)
    scenario.write_text(hexagon_toml(3, observers=observers))
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--no-progress"]) == status
    m = strict((out / "metrics.json").read_text())
    assert m["retcode"] == retcode and m["message"].startswith(message)
    assert bool(message) == bool(m["message"])
    # the recording, finished whatever happened, says the same
    if ending == "an observer failing in on_start":  # before the first sample
        before = f"its run failed before its first sample: {re.escape(message)}"
        with pytest.raises(RecordingError, match=before):
            load_recording(out / "run.rrd")
        return
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = load_recording(out / "run.rrd")
    recorded = {0: "complete", 1: "failed", 130: "interrupted"}[status]
    if ending in ("an observer failing in on_finish", "SIGINT while the files are written"):
        recorded = "complete"  # the recording had finished when the other observer stopped
    assert str(rec["status"]) == recorded
    incomplete = [w for w in caught if w.category is IncompleteRecordingWarning]
    assert len(incomplete) == (recorded != "complete")
