"""Every output file is whole or absent: written under a temporary name and renamed into place
(granplug.atomic), so a run killed at any moment, the final writes included, never leaves a
truncated file under its final name."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from granplug_plugins.observers.energy import COLUMNS
from PIL import Image

from granplug.app.recording import IncompleteRecordingWarning, RecordingError, load_recording
from granplug.atomic import atomic_path, write_text

SCENARIO = textwrap.dedent(
    """
    title = "hexagon 7, killed at random"
    [basin]
    shape = "hexagon"
    size = 7
    [[strikers]]
    kind = "single"
    edge = "top"
    v0 = 0.4
    [run]
    t_end = 3e-4
    save_every = 1e-6
    [[observers]]
    kind = "energy"
    [[observers]]
    kind = "front"
    [[observers]]
    kind = "snapshots"
    times = [1e-4, 2e-4, 3e-4]
    [[observers]]
    kind = "rerun"
    path = "run.rrd"
    batch = 32
    """
)


def test_a_completed_write_replaces_the_file(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    write_text(path, '{"new": 1}')
    assert json.loads(path.read_text()) == {"new": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "solution.npz"
    np.savez(path, x=np.arange(3))
    with pytest.raises(OSError, match="disk full"), atomic_path(path) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".npz" and tmp.name.startswith(".")
        tmp.write_bytes(b"PK\x03\x04 half a zip")
        raise OSError("disk full")
    np.testing.assert_array_equal(np.load(path)["x"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["solution.npz"]


def check_whole(folder: Path) -> list[str]:
    """Load every file under a final name in ``folder``; return the names that loaded."""
    loaded = []
    for path in sorted(folder.iterdir()):
        if path.name.startswith("."):  # a temporary of a write that was cut short
            continue
        if path.suffix == ".npz":
            with np.load(path) as npz:
                for name in npz.files:
                    npz[name]
        elif path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".csv":
            assert np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2).shape[1] == len(COLUMNS)
        elif path.suffix == ".png":
            with Image.open(path) as im:
                im.load()
        elif path.suffix == ".rrd":
            # streamed by Rerun as the run goes: it says itself how far it got
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", IncompleteRecordingWarning)
                    load_recording(path)
            except RecordingError as err:
                assert "ends before its first whole sample" in str(err)
            continue
        else:
            raise AssertionError(f"unexpected output {path.name}")
        loaded.append(path.name)
    return loaded


def granplug_run(scenario: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "granplug.app.cli", "run", str(scenario), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )


@pytest.mark.slow  # five real runs, four killed (~20 s): make test-slow, and CI
def test_sigkill_at_random_moments_leaves_no_truncated_file(tmp_path):
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO)
    start = time.perf_counter()
    whole = granplug_run(scenario, tmp_path / "whole")
    assert whole.wait(timeout=300) == 0
    duration = time.perf_counter() - start
    every = check_whole(tmp_path / "whole")
    assert every == [
        "energy.csv",
        "energy.png",
        "front.json",
        "front.png",
        "metrics.json",
        "snapshots.png",
        "solution.npz",
    ]
    rng = random.Random(20261216)
    # the last kills fall in the final writes: the outputs take the last part of the run
    delays = sorted(rng.uniform(0.3, 1.0) * duration for _ in range(4))
    for n, delay in enumerate(delays):
        out = tmp_path / f"killed{n}"
        proc = granplug_run(scenario, out)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        if out.exists():
            assert set(check_whole(out)) <= set(every)


def test_a_write_refused_by_a_read_only_disk_raises_that_error_alone(read_only):
    """On a read-only file system removing the temporary that was never made fails too: that
    must not hide (or chain onto) the error that stopped the write."""
    import errno

    with pytest.raises(OSError) as err, atomic_path(read_only / "results.csv") as tmp:
        tmp.write_text("run_id\n")
    assert err.value.errno == errno.EROFS
    assert err.value.__context__ is None and err.value.__cause__ is None
    assert list(read_only.iterdir()) == []


def test_solution_npz_failing_on_its_own_thread_is_an_output_error_after_the_others(tmp_path):
    """solution.npz is written on a thread of its own while the observers write theirs: when
    it cannot be written (here its temporary's name is taken by a folder), the run raises the
    OutputError naming it, every observer's file is whole, no temporary is left behind and the
    folder is free for the next run."""
    from granplug.app.scenario import load_scenario
    from granplug.errors import OutputError

    path = tmp_path / "strike.toml"
    short = SCENARIO.replace("t_end = 3e-4", "t_end = 1e-4")
    path.write_text(short.replace("times = [1e-4, 2e-4, 3e-4]", "times = [5e-5, 1e-4]"))
    out = tmp_path / "out"
    out.mkdir()
    blocker = out / f".solution.{os.getpid()}.tmp.npz"
    blocker.mkdir()
    with pytest.raises(OutputError) as err:
        load_scenario(path).run(out, progress=False)
    assert Path(err.value.path).name == "solution.npz"
    blocker.rmdir()
    names = {p.name for p in out.iterdir()}
    assert "solution.npz" not in names and not any(".tmp" in n for n in names)
    assert {"energy.csv", "energy.png", "snapshots.png", "run.rrd"} <= names
    check_whole(out)
    # the lock was released: the same folder takes the next run
    result = load_scenario(path).run(out, progress=False, overwrite=True)
    assert (out / "solution.npz").exists() and result.metrics["retcode"] == "Success"
