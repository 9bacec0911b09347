"""An output folder holds one run, and every output has a path of its own, checked before
anything is computed: a folder with an earlier run is refused unless --overwrite (which
removes that run's outputs first), two outputs on one path are refused naming both, and a
folder that cannot be written is refused up front."""

from __future__ import annotations

import json
import re
import subprocess
import textwrap
from pathlib import Path

import pytest

from granplug.app.cli import main
from granplug.app.recording import load_recording
from granplug.app.scenario import scenario_from_dict
from granplug.errors import ScenarioError

SCENARIO = textwrap.dedent(
    """
    [basin]
    shape = "hexagon"
    size = 4
    [[strikers]]
    kind = "single"
    edge = "top"
    v0 = 0.4
    [run]
    t_end = 2e-5
    save_every = 1e-6
    """
)


def write(tmp_path: Path, observers: str = "") -> Path:
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO + textwrap.dedent(observers))
    return path


def granplug(*args: str) -> int:
    return main(["run", *args, "--no-progress"])


def test_a_folder_with_an_earlier_run_is_refused(tmp_path, capsys):
    s = write(tmp_path, '[[observers]]\nkind = "energy"\n')
    out = tmp_path / "out"
    assert granplug(str(s), "--out", str(out)) == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    capsys.readouterr()
    assert granplug(str(s), "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert err == (
        f"granplug: error: the output folder {out} holds an earlier run's outputs "
        "(energy.csv, energy.png, metrics.json, solution.npz): choose another folder, "
        "or overwrite them (--overwrite)\n"
    )
    # nothing was touched
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_overwrite_removes_the_earlier_runs_outputs_first(tmp_path):
    out = tmp_path / "out"
    first = write(tmp_path, '[[observers]]\nkind = "energy"\n[[observers]]\nkind = "front"\n')
    assert granplug(str(first), "--out", str(out)) == 0
    (out / "notes.txt").write_text("mine")  # not an output: stays
    second = write(tmp_path, '[[observers]]\nkind = "front"\npath = "fr.json"\n')
    assert granplug(str(second), "--out", str(out), "--overwrite") == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "fr.json",
        "front.png",  # the front observer's picture, written by the second run too
        "metrics.json",
        "notes.txt",
        "solution.npz",
    ]
    assert json.loads((out / "metrics.json").read_text())["outputs"] == [
        "solution.npz",
        "metrics.json",
        "fr.json",
        "front.png",
    ]


@pytest.mark.parametrize(
    ("observers", "message"),
    [
        (
            '[[observers]]\nkind = "rerun"\npath = "a.rrd"\n'
            '[[observers]]\nkind = "rerun"\npath = "a.rrd"\n',
            "[observers.1.path] {out}/a.rrd would be written by both observers.0.path (rerun) "
            "and observers.1.path (rerun): give one of them another file name",
        ),
        (
            '[[observers]]\nkind = "energy"\npath = "metrics.json"\n',
            "[observers.0.path] {out}/metrics.json would be written by both the run itself "
            "(metrics.json) and observers.0.path (energy): give one of them another file name",
        ),
        (
            '[[observers]]\nkind = "energy"\npath = "solution.npz"\n',
            "[observers.0.path] {out}/solution.npz would be written by both the run itself "
            "(solution.npz) and observers.0.path (energy): give one of them another file name",
        ),
        (
            '[[observers]]\nkind = "energy"\npath = "x.csv"\n'
            '[[observers]]\nkind = "probes"\nbeads = [0]\npath = "x.csv"\n',
            "[observers.1.path] {out}/x.csv would be written by both observers.0.path (energy) "
            "and observers.1.path (probes): give one of them another file name",
        ),
    ],
    ids=["two recordings", "metrics.json", "solution.npz", "energy and probes"],
)
def test_two_outputs_on_one_path_are_refused(tmp_path, capsys, observers, message):
    s = write(tmp_path, observers)
    out = tmp_path / "out"
    assert granplug(str(s), "--out", str(out)) == 2
    assert capsys.readouterr().err == f"granplug: error: {s}: {message.format(out=out)}\n"
    assert not out.exists()


def test_out_naming_a_file_or_nothing(tmp_path, capsys):
    s = write(tmp_path)
    (tmp_path / "f").write_text("")
    assert granplug(str(s), "--out", str(tmp_path / "f")) == 2
    assert capsys.readouterr().err == (
        f"granplug: error: the output folder {tmp_path / 'f'} is a file, not a folder\n"
    )
    assert granplug(str(s), "--out", "") == 2
    assert capsys.readouterr().err == (
        "granplug: error: the output folder is an empty name: give a folder (--out DIR)\n"
    )


def tmpfs(folder: Path, options: str):
    """Mount a tmpfs at ``folder`` for a test (root can mount one here; else skip, saying why),
    and unmount it afterwards."""
    folder.mkdir()
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    yield folder
    subprocess.run(["umount", str(folder)], check=True)


@pytest.fixture
def read_only(tmp_path):
    """A read-only file system (a tmpfs mounted ro): denied even to root."""
    yield from tmpfs(tmp_path / "ro", "size=1m,ro")


def test_a_read_only_output_folder_is_refused_up_front(read_only):
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "run": {"t_end": 2e-5, "save_every": 1e-6},
        }
    )
    with pytest.raises(ScenarioError) as err:
        sc.run(read_only / "out", progress=False)
    assert str(err.value) == (
        f"the output folder {read_only / 'out'} cannot be written ({read_only} is read-only)"
    )


def test_an_observer_path_in_a_read_only_folder_is_refused_up_front(tmp_path, read_only):
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-5, "save_every": 1e-6},
            "observers": [{"kind": "energy", "path": str(read_only / "e.csv")}],
        }
    )
    with pytest.raises(ScenarioError) as err:
        sc.run(tmp_path / "out", progress=False)
    assert str(err.value) == (
        f"[observers.0.path] {str(read_only / 'e.csv')!r}: the folder {read_only} cannot be written"
    )
    assert not (tmp_path / "out").exists()


@pytest.fixture
def tiny_disk(tmp_path):
    """An 8 MB file system (tmpfs): the demo's outputs need ~180 MB, and its recording fills it
    after a few batches (so the free space must be checked at every batch, not only at the
    first)."""
    yield from tmpfs(tmp_path / "tiny", "size=8m")


@pytest.mark.filterwarnings("ignore::granplug.app.recording.IncompleteRecordingWarning")
def test_a_full_disk_stops_the_run_at_its_first_failed_write(tiny_disk, capsys):
    from test_atomic_outputs import check_whole

    out = tiny_disk / "out"
    demo = Path(__file__).resolve().parents[1] / "examples" / "hexagon_edge_strike.toml"
    assert granplug(str(demo), "--out", str(out)) == 1
    # granplug's own lines (a library may add its deprecation warnings)
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("granplug:")]
    assert re.fullmatch(
        rf"granplug: run stopped: cannot write {re.escape(str(out))}/hexagon_edge_strike\.rrd: "
        r"No space left on device: [0-9.]+ MB free, the recording's next batch needs about "
        r"[0-9.]+ MB",
        err[0],
    ), err
    # stopped at once, at the recording's first batches; the small outputs of the samples so
    # far may still fit, the solution does not; what is there is whole
    kept = check_whole(out)
    small = {"energy.csv", "energy.png", "front.json", "front.png", "metrics.json", "snapshots.png"}
    assert set(kept) <= small
    assert "solution.npz" not in kept
    assert err[1:] == [
        f"granplug: kept in {out}/: {', '.join(sorted([*kept, 'hexagon_edge_strike.rrd']))}"
    ]
    rec = load_recording(out / "hexagon_edge_strike.rrd")
    assert str(rec["status"]) == "failed" and 0 < len(rec["t"]) < 10001
