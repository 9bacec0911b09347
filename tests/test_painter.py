"""The painter process (granplug.app.painter): the pictures it draws are whole files of the
size asked for, a picture that fails is its observer's error, and whatever cannot reach the
painter (or a painter that dies or is signalled) still ends in a picture, drawn in the run's
own process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

from granplug.app.painter import Painter
from granplug.app.scenario import scenario_from_dict
from granplug.errors import ObserverError

ENERGY = "granplug.app.pictures:energy_plot"


def _energy_args(path):
    t = np.linspace(0.0, 1e-3, 50)
    series = {"kinetic": np.sin(t * 1e3) ** 2, "total": np.ones_like(t)}
    return (t, series, path), {"width": 4.0, "dpi": 50}


def _px(path) -> tuple[int, int]:
    with Image.open(path) as im:
        return im.size


@pytest.fixture
def painter():
    """A painter of the test's own (one that is killed or signalled)."""
    p = Painter.start()
    assert p is not None
    yield p
    p.close()


@pytest.fixture(scope="module")
def shared():
    """One painter for the tests that leave it working: each waits for its own pictures."""
    p = Painter.start()
    assert p is not None
    yield p
    p.close()


def test_a_picture_drawn_by_the_painter_is_written_whole_at_its_size(tmp_path, shared):
    path = tmp_path / "e.png"
    args, kwargs = _energy_args(path)
    shared.submit("energy", ENERGY, args, kwargs)
    shared.wait()
    assert _px(path)[0] == 4 * 50  # width 4 in at 50 dpi
    assert [p.name for p in tmp_path.iterdir()] == ["e.png"]  # no temporary file left


def test_a_failing_picture_is_its_observers_error_with_the_painters_traceback(tmp_path, shared):
    painter = shared
    good = tmp_path / "e.png"
    args, kwargs = _energy_args(good)
    painter.submit(
        "snapshots",
        "granplug.app.pictures:snapshot_panels",
        (np.zeros((3, 2)), 1e-3, [], np.zeros((0, 3)), tmp_path / "s.png"),
    )
    painter.submit("energy", ENERGY, args, kwargs)
    with pytest.raises(
        ObserverError, match="'snapshots' failed: ValueError: .*at least one time"
    ) as err:
        painter.wait()
    assert err.value.observer == "snapshots"
    assert any("in the painter process" in note for note in err.value.__cause__.__notes__)
    assert good.exists()  # the next picture was still drawn
    assert not (tmp_path / "s.png").exists()


def test_what_cannot_reach_the_painter_is_drawn_here(tmp_path, shared):
    painter = shared
    drawn = []

    def local_picture(x, path):  # not importable by name: the painter cannot resolve it
        drawn.append((x, os.getpid()))
        path.write_text("drawn")

    painter.submit("mine", local_picture, (1, tmp_path / "a.txt"))
    painter.submit("mine", ENERGY, (lambda: None,))  # arguments that do not pickle
    with pytest.raises(ObserverError, match="'mine' failed"):  # energy_plot(lambda) fails here
        painter.wait()
    assert drawn == [(1, os.getpid())]
    assert (tmp_path / "a.txt").read_text() == "drawn"


def test_the_pictures_of_a_painter_that_died_are_drawn_here(tmp_path, painter):
    painter.proc.kill()
    painter.proc.wait()
    path = tmp_path / "e.png"
    args, kwargs = _energy_args(path)
    painter.submit("energy", ENERGY, args, kwargs)
    painter.wait()
    assert _px(path)[0] == 200


def test_the_painter_ignores_ctrl_c_and_sigterm_and_draws_on(tmp_path, painter):
    painter._ready.wait(60)
    os.kill(painter.proc.pid, signal.SIGINT)
    os.kill(painter.proc.pid, signal.SIGTERM)
    time.sleep(0.2)
    assert painter.proc.poll() is None
    path = tmp_path / "e.png"
    args, kwargs = _energy_args(path)
    painter.submit("energy", ENERGY, args, kwargs)
    painter.wait()
    assert _px(path)[0] == 200
    painter.close()
    assert painter.proc.returncode == 0  # it ends when its pipe closes


SCENARIO = {
    "title": "The paper's hexagon, to the front's tenth row",
    "basin": {"shape": "hexagon", "size": 11},
    "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
    "run": {"t_end": 6e-4, "save_every": 5e-6},
    "observers": [
        {"kind": "snapshots", "times": [2e-4, 6e-4], "width": 5.0, "dpi": 40},
        {"kind": "energy", "width": 3.0, "dpi": 40},
        {"kind": "front", "width": 3.0, "dpi": 40},
    ],
}


def test_a_run_with_a_painter_never_imports_matplotlib_itself(tmp_path):
    """In a fresh process, run_scenario(painter="auto") hands every picture to the painter:
    the run's own process has not loaded matplotlib's figures when the pictures exist."""
    spec = tmp_path / "scenario.json"
    spec.write_text(json.dumps(SCENARIO))
    code = (
        "import json, sys\n"
        "from granplug.app.scenario import scenario_from_dict\n"
        f"data = json.loads(open({str(spec)!r}).read())\n"
        f"r = scenario_from_dict(data).run({str(tmp_path / 'out')!r}, progress=False,"
        " painter='auto')\n"
        "print(json.dumps(['matplotlib.figure' in sys.modules, r.metrics['front_speed']]))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    loaded, speed = json.loads(done.stdout.splitlines()[-1])
    assert loaded is False
    assert speed == pytest.approx(425, rel=0.05)  # the demo's front speed, 425.6 m/s
    out = tmp_path / "out"
    assert _px(out / "snapshots.png")[0] == 5 * 40
    assert _px(out / "energy.png")[0] == 3 * 40
    assert _px(out / "front.png")[0] == 3 * 40
    listed = json.loads((out / "metrics.json").read_text())["outputs"]
    assert {"snapshots.png", "energy.png", "front.png"} <= set(listed)


def test_a_picture_failing_in_the_painter_fails_the_run_after_the_other_outputs(tmp_path):
    data = json.loads(json.dumps(SCENARIO))
    # a panel time the run reaches, with a colour scale the picture function refuses
    data["observers"][0]["style"] = {"no.such.rcparam": 1}
    scenario = scenario_from_dict(data)
    with pytest.raises(ObserverError, match="'snapshots' failed") as err:
        scenario.run(tmp_path / "out", progress=False, painter=True)
    assert err.value.solution is not None and err.value.solution.success is False
    out = tmp_path / "out"
    assert _px(out / "energy.png")[0] == 3 * 40  # the other pictures and files are there
    assert (out / "solution.npz").exists() and (out / "metrics.json").exists()


def test_a_painter_never_given_a_picture_is_ended_without_waiting_for_it():
    """A run that fails before its first picture closes a painter still warming up: it is
    ended at once (killed), not waited for."""
    painter = Painter.start()
    painter.close()
    assert painter.proc.returncode == -signal.SIGKILL


class _OnlyHere:
    """A class the painter cannot import (this test module is not on its path as a module):
    an argument of this kind does not unpickle there."""

    def __init__(self, path):
        self.path = path


def _write_marker(marker):
    marker.path.write_text(f"drawn in {os.getpid()}")


def test_a_job_that_does_not_unpickle_in_the_painter_is_drawn_here(tmp_path, shared):
    marker = _OnlyHere(tmp_path / "m.txt")
    shared.submit("mine", _write_marker, (marker,))
    shared.wait()
    assert (tmp_path / "m.txt").read_text() == f"drawn in {os.getpid()}"


def test_auto_starts_a_painter_only_where_it_pays_and_granplug_painter_0_turns_it_off(
    monkeypatch,
):
    """``painter="auto"``: a painter for a process that has not loaded matplotlib's figures,
    none for one that has, none with GRANPLUG_PAINTER=0; ``painter=True`` always."""
    from granplug.app.runner import wants_painter

    assert wants_painter(True) and not wants_painter(False)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", sys.modules.get("matplotlib.figure"))
    assert not wants_painter("auto")
    monkeypatch.delitem(sys.modules, "matplotlib.figure")
    assert wants_painter("auto")
    monkeypatch.setenv("GRANPLUG_PAINTER", "0")
    assert not wants_painter("auto") and wants_painter(True)


def test_a_painter_that_cannot_start_leaves_the_pictures_to_the_run(tmp_path, monkeypatch):
    import granplug.app.painter as painter_module

    def no_process(*args, **kwargs):
        raise OSError("no processes left")

    monkeypatch.setattr(painter_module.subprocess, "Popen", no_process)
    assert Painter.start() is None
    data = {**SCENARIO, "run": {"t_end": 2e-5, "save_every": 1e-5}}
    data["observers"] = [{"kind": "energy", "width": 3.0, "dpi": 40}]
    scenario_from_dict(data).run(tmp_path / "out", progress=False, painter=True)
    assert _px(tmp_path / "out" / "energy.png")[0] == 3 * 40
