"""An output folder holds one run, and every output has a path of its own inside it, checked
before anything is computed: a folder with an earlier run is refused unless --overwrite (which
removes exactly that run's files, as granplug's record of them says), a file that is not
granplug's is never replaced or removed, observer paths that would leave the folder are
refused when the scenario is read, two outputs on one path are refused naming both, a folder
that cannot be written is refused up front, and a second run into a folder in use is refused
naming the first. Real files of the user's beside the outputs, real concurrent processes."""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import hexagon_toml, tmpfs

from granplug.app.cli import main
from granplug.app.output_folder import LOCK, RECORD, FolderLock
from granplug.app.recording import load_recording
from granplug.app.scenario import scenario_from_dict
from granplug.errors import Interrupted, ObserverError, ScenarioError, SolverError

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
        RECORD,
        "fr.json",
        "front.png",  # the front observer's picture, written by the second run too
        "metrics.json",
        "notes.txt",
        "solution.npz",
    ]
    assert (out / "notes.txt").read_text() == "mine"
    # the record lists each file the second run wrote, with its size and hash
    record = json.loads((out / RECORD).read_text())
    assert record["complete"] is True
    assert record["files"] == {
        name: {
            "size": (out / name).stat().st_size,
            "sha256": hashlib.sha256((out / name).read_bytes()).hexdigest(),
        }
        for name in ("solution.npz", "metrics.json", "fr.json", "front.png")
    }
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


@pytest.fixture
def read_only_inside(tmp_path):
    """A read-only file system mounted at out/ro, inside an output folder."""
    (tmp_path / "out").mkdir()
    yield from tmpfs(tmp_path / "out" / "ro", "size=1m,ro")


def test_an_observer_path_in_a_read_only_folder_is_refused_up_front(read_only_inside):
    out = read_only_inside.parent
    sc = scenario_from_dict(
        {
            "basin": {"shape": "hexagon", "size": 4},
            "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
            "run": {"t_end": 2e-5, "save_every": 1e-6},
            "observers": [{"kind": "energy", "path": "ro/e.csv"}],
        }
    )
    with pytest.raises(ScenarioError) as err:
        sc.run(out, progress=False)
    assert str(err.value) == f"[observers.0.path] 'ro/e.csv': the folder {out}/ro cannot be written"
    assert [p.name for p in out.iterdir()] == ["ro"]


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
        r"[0-9.]+ MB and its end keeps 0\.26 MB",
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


# --- a run owns only its own files ---------------------------------------------------------
def user_files(folder: Path) -> dict[str, bytes]:
    """Files of the user's, beside where the outputs go: a note and a folder of data."""
    folder.mkdir(exist_ok=True)
    (folder / "notes.txt").write_text("my notes")
    (folder / "mydata").mkdir()
    (folder / "mydata" / "table.csv").write_text("1,2,3\n")
    return snapshot(folder, ["notes.txt", "mydata/table.csv"])


def snapshot(folder: Path, names: list[str]) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in names}


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        (".", "that is the output folder itself, not a file in it"),
        ("./", "that is the output folder itself, not a file in it"),
        ("", "an empty name is not a file in the output folder"),
        ("..", "'..' would lead outside the output folder: give a name inside it"),
        ("../e.csv", "'..' would lead outside the output folder: give a name inside it"),
        ("sub/../../e.csv", "'..' would lead outside the output folder: give a name inside it"),
        (
            "{tmp}/beside/e.csv",
            "an absolute path would write outside the output folder: give a name inside it",
        ),
        (".granplug.lock", ".granplug.lock is granplug's own file in the output folder"),
    ],
)
def test_an_observer_path_leaving_the_folder_is_refused_when_the_scenario_is_read(
    tmp_path, capsys, value, problem
):
    s = write(tmp_path, '[[observers]]\nkind = "store"\n')
    out = tmp_path / "sub"
    mine = user_files(out)
    outside = user_files(tmp_path / "beside")
    value = value.format(tmp=tmp_path)
    arg = f"observers.0.path={json.dumps(value)}"
    assert granplug(str(s), "--out", str(out), "--overwrite", "--set", arg) == 2
    assert capsys.readouterr().err == (
        f"granplug: error: {s}: [observers.0.path] {value!r}: {problem}\n"
    )
    # nothing written, nothing removed, in the folder or beside it
    assert sorted(p.name for p in out.iterdir()) == ["mydata", "notes.txt"]
    assert snapshot(out, list(mine)) == mine
    assert sorted(p.name for p in (tmp_path / "beside").iterdir()) == ["mydata", "notes.txt"]
    assert snapshot(tmp_path / "beside", list(outside)) == outside


def test_an_observer_picture_may_be_empty_for_none_but_a_file_may_not(tmp_path, capsys):
    s = write(tmp_path, '[[observers]]\nkind = "energy"\nplot = ""\n')
    out = tmp_path / "out"
    assert granplug(str(s), "--out", str(out)) == 0
    assert not (out / "energy.png").exists() and (out / "energy.csv").is_file()
    capsys.readouterr()
    assert granplug(str(s), "--out", str(tmp_path / "o2"), "--set", 'observers.0.path=""') == 2
    assert "[observers.0.path] '': an empty name is not a file" in capsys.readouterr().err


def test_a_path_through_a_symbolic_link_out_of_the_folder_is_refused(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "link").symlink_to(elsewhere)
    s = write(tmp_path, '[[observers]]\nkind = "energy"\npath = "link/e.csv"\nplot = ""\n')
    assert granplug(str(s), "--out", str(out)) == 2
    assert capsys.readouterr().err == (
        f"granplug: error: {s}: [observers.0.path] {out}/link/e.csv leads outside the output "
        f"folder {out} (to {elsewhere}/e.csv, through a symbolic link): give a name inside it\n"
    )
    assert list(elsewhere.iterdir()) == []
    assert sorted(p.name for p in out.iterdir()) == ["link"]


def test_out_dot_with_overwrite_keeps_the_users_files_and_the_folder(tmp_path, monkeypatch):
    """The issue's worst case: a store observer writing into "." and --out ., twice."""
    monkeypatch.chdir(tmp_path)
    write(tmp_path, '[[observers]]\nkind = "store"\n')
    (tmp_path / "thesis.tex").write_text("\\documentclass{article}")
    mine = user_files(tmp_path) | snapshot(tmp_path, ["thesis.tex", "s.toml"])
    assert granplug("s.toml", "--out", ".", "--set", 'observers.0.path="."') == 2
    assert granplug("s.toml", "--out", ".") == 0
    assert granplug("s.toml", "--out", ".", "--overwrite") == 0
    assert tmp_path.is_dir()
    assert snapshot(tmp_path, list(mine)) == mine
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.startswith(".")) == [
        "metrics.json",
        "mydata",
        "notes.txt",
        "s.toml",
        "samples",
        "solution.npz",
        "thesis.tex",
    ]


def test_a_foreign_metrics_json_listing_the_users_files_removes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    mine = user_files(out)
    (tmp_path / "outside.txt").write_text("not in the folder")
    # the hand-written list: the folder itself, an empty name, the user's files, and
    # a path outside
    listed = [".", "", "notes.txt", "mydata", "mydata/table.csv", "../outside.txt"]
    (out / "metrics.json").write_text(json.dumps({"outputs": listed}))
    mine |= snapshot(out, ["metrics.json"])
    s = write(tmp_path)
    assert granplug(str(s), "--out", str(out), "--overwrite") == 2
    assert capsys.readouterr().err == (
        f"granplug: error: the output folder {out} holds metrics.json, not written there by "
        f"granplug or changed since it was (its record is {RECORD}): a run never replaces or "
        "removes such files, --overwrite included; move them away, or choose another folder\n"
    )
    assert snapshot(out, list(mine)) == mine
    assert (tmp_path / "outside.txt").read_text() == "not in the folder"


def test_a_hand_edited_record_or_metrics_json_removes_nothing_of_the_users(tmp_path, capsys):
    out = tmp_path / "out"
    s = write(tmp_path, '[[observers]]\nkind = "energy"\n')
    assert granplug(str(s), "--out", str(out)) == 0
    mine = user_files(out)
    (tmp_path / "outside.txt").write_text("not in the folder")
    record = json.loads((out / RECORD).read_text())
    # names a record of granplug's never holds, and the user's files under false hashes
    record["files"].update(
        {
            ".": {"folder": True},
            "": {"writing": True},
            "../outside.txt": {"writing": True},
            "notes.txt": {"size": 8, "sha256": "0" * 64},
            "mydata": {"folder": True},
        }
    )
    (out / RECORD).write_text(json.dumps(record))
    capsys.readouterr()
    assert granplug(str(s), "--out", str(out), "--overwrite") == 2
    err = capsys.readouterr().err
    assert err.startswith(f"granplug: error: the output folder {out} holds mydata/table.csv, ")
    assert snapshot(out, list(mine)) == mine
    # an edited metrics.json (one more name in its list) is no longer granplug's file
    del record["files"]["mydata"]
    record["files"]["notes.txt"] = {"writing": False}
    (out / RECORD).write_text(json.dumps(record))
    metrics = json.loads((out / "metrics.json").read_text())
    metrics["outputs"].append("notes.txt")
    (out / "metrics.json").write_text(json.dumps(metrics))
    assert granplug(str(s), "--out", str(out), "--overwrite") == 2
    assert "holds metrics.json, notes.txt, not written there by granplug" in (
        capsys.readouterr().err
    )
    assert snapshot(out, list(mine)) == mine
    assert (tmp_path / "outside.txt").read_text() == "not in the folder"
    assert out.is_dir()


def test_a_users_file_in_the_way_of_an_output_is_never_replaced(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "energy.csv").write_text("my own energies\n")
    s = write(tmp_path, '[[observers]]\nkind = "energy"\n')
    for extra in ((), ("--overwrite",)):
        assert granplug(str(s), "--out", str(out), *extra) == 2
        assert "holds energy.csv, not written there by granplug" in capsys.readouterr().err
    assert (out / "energy.csv").read_text() == "my own energies\n"
    assert sorted(p.name for p in out.iterdir()) == ["energy.csv"]


def test_a_users_file_in_a_store_folder_of_granplugs_stays(tmp_path, capsys):
    out = tmp_path / "out"
    s = write(tmp_path, '[[observers]]\nkind = "store"\n')
    assert granplug(str(s), "--out", str(out)) == 0
    (out / "samples" / "mine.txt").write_text("kept")
    capsys.readouterr()
    assert granplug(str(s), "--out", str(out), "--overwrite") == 2
    assert "holds samples/mine.txt, not written there by granplug" in capsys.readouterr().err
    assert (out / "samples" / "mine.txt").read_text() == "kept"
    assert (out / "samples" / "meta.json").is_file()  # nothing of the run removed either
    # moved away, the folder is granplug's again: --overwrite replaces it whole
    (out / "samples" / "mine.txt").rename(tmp_path / "mine.txt")
    assert granplug(str(s), "--out", str(out), "--overwrite") == 0
    assert sorted(p.name for p in (out / "samples").iterdir()) == [
        "material.npy",
        "meta.json",
        "position.npy",
        "t.f64",
        "u.f64",
    ]


# --- one run per folder at a time -----------------------------------------------------------
LONG = hexagon_toml(
    5,
    v0="V0",
    t_end=0.02,
    save_every=1e-5,
    observers=({"kind": "energy", "plot": ""}, {"kind": "rerun", "path": "run.rrd", "batch": 64}),
)


def start(tmp_path: Path, out: Path, v0: float, *extra: str) -> subprocess.Popen:
    s = tmp_path / f"s{v0}.toml"
    s.write_text(LONG.replace("V0", str(v0)))
    return subprocess.Popen(
        [sys.executable, "-m", "granplug.app.cli", "run", str(s), "--out", str(out)]
        + ["--no-progress", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore", "RUST_LOG": "off"},
    )


def wait_for(path: Path, proc: subprocess.Popen, size: int = 1) -> None:
    deadline = time.monotonic() + 120
    while not (path.exists() and path.stat().st_size >= size):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.02)


def test_a_second_run_into_a_folder_in_use_is_refused_naming_the_first(tmp_path, capsys):
    out = tmp_path / "same"
    first = start(tmp_path, out, 0.4, "--overwrite")
    wait_for(out / "run.rrd", first)  # integrating: it holds the folder
    first.send_signal(signal.SIGSTOP)  # and goes on holding it, however slow the second is
    second = tmp_path / "s0.3.toml"
    second.write_text(LONG.replace("V0", "0.3"))
    try:  # the second run, here in the test's own process
        code = granplug(str(second), "--out", str(out), "--overwrite")
    finally:
        first.send_signal(signal.SIGCONT)
    _, err1 = first.communicate(timeout=120)
    assert first.returncode == 0, err1
    assert code == 2
    err2 = capsys.readouterr().err
    assert re.fullmatch(
        rf"granplug: error: the output folder {re.escape(str(out))} is in use by another "
        rf"granplug run \(process {first.pid}, '.*cli\.py run {re.escape(str(tmp_path))}/s0\.4"
        r"\.toml .*', started [0-9-]+ [0-9:]+\): wait for it to end, or choose another folder",
        err2.strip(),
    ), err2
    # every output is the first run's: nothing mixed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"]["strikers"][0]["v0"] == 0.4
    assert_one_run(out, 0.4)
    assert not (out / LOCK).exists()


def assert_one_run(out: Path, v0: float) -> None:
    """Every file in ``out`` comes from one run with striker speed ``v0``: the energy at t = 0
    is the striker's ½ m v0² (m = ρ 4/3 π R³) in both the CSV and the solution, their times
    are the same, and the recording is complete with as many samples."""
    from granplug.app.plugins import get_plugins

    metrics = json.loads((out / "metrics.json").read_text())
    radius = metrics["scenario"]["basin"]["radius"]
    density = get_plugins().get("material", "steel").density
    start = 0.5 * density * 4 / 3 * np.pi * radius**3 * v0**2
    npz = np.load(out / "solution.npz")
    energy = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(energy[:, 0], npz["t"])
    assert energy[0, 2] == pytest.approx(start, rel=1e-12)
    assert npz["total_energy"][0] == pytest.approx(start, rel=1e-12)
    np.testing.assert_allclose(energy[:, 1], npz["kinetic_energy"], rtol=1e-12)
    rec = load_recording(out / "run.rrd")
    assert str(rec["status"]) == "complete"
    assert float(rec["t_reached"]) == metrics["t_reached"] and len(rec["t"]) == len(npz["t"])


def test_a_lock_left_by_a_dead_process_is_taken_over(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / LOCK).write_text(json.dumps({"pid": dead.pid, "command": "granplug run old.toml"}))
    s = write(tmp_path)
    assert granplug(str(s), "--out", str(out)) == 0
    assert not (out / LOCK).exists()


def test_a_run_killed_with_sigkill_leaves_a_folder_the_next_run_can_take(tmp_path, capsys):
    out = tmp_path / "out"
    killed = start(tmp_path, out, 0.4)
    wait_for(out / "run.rrd", killed, 100_000)
    killed.send_signal(signal.SIGKILL)
    killed.wait(timeout=60)
    assert (out / LOCK).exists()  # left behind, its process gone
    s = tmp_path / "s0.4.toml"
    assert granplug(str(s), "--out", str(out)) == 2
    assert f"the output folder {out} holds an earlier run's outputs (run.rrd)" in (
        capsys.readouterr().err
    )
    # what the killed run was writing is its own: --overwrite replaces it
    assert granplug(str(s), "--out", str(out), "--overwrite") == 0
    rec = load_recording(out / "run.rrd")
    assert str(rec["status"]) == "complete"
    assert not (out / LOCK).exists()


@pytest.mark.parametrize(
    "how",
    ["success", "refused", "solver failure", "observer failure", "signal", "signal at the end"],
)
def test_the_lock_is_released_on_every_way_out(tmp_path, faulty, how):
    out = tmp_path / "out"
    data = {
        "basin": {"shape": "hexagon", "size": 3},
        "strikers": [{"kind": "single", "edge": "top", "v0": 0.4}],
        "run": {"t_end": 2e-5, "save_every": 1e-6},
        "observers": [{"kind": "energy", "plot": ""}],
    }
    expected = {
        "success": None,
        "refused": ScenarioError,
        "solver failure": SolverError,
        "observer failure": ObserverError,
        "signal": Interrupted,
        "signal at the end": Interrupted,
    }[how]
    if how == "refused":
        out.mkdir()
        (out / "energy.csv").write_text("mine")
    if how == "solver failure":
        data["run"]["solver_options"] = {"max_num_steps": 2}
    if how == "observer failure":
        data["observers"].append({"kind": "faulty"})
    if how.startswith("signal"):
        at = "on_finish" if how.endswith("end") else "on_sample"
        data["observers"].append({"kind": "faulty", "at": at, "signal": True})
    sc = scenario_from_dict(data, plugins=faulty)
    if expected is None:
        sc.run(out, progress=False)
    else:
        with pytest.raises(expected):
            sc.run(out, progress=False)
    assert not (out / LOCK).exists()
    with FolderLock(out):  # free for the next run
        pass
    if how != "refused":  # and the outputs say how the run ended
        metrics = json.loads((out / "metrics.json").read_text())
        # the solver's failure here is its step cap (max_num_steps = 2)
        retcode = {ObserverError: "Failure", SolverError: "MaxIters", Interrupted: "Interrupted"}
        assert metrics["retcode"] == retcode.get(expected, "Success")


def test_without_flock_the_lock_files_process_id_decides(tmp_path, monkeypatch):
    """On a file system (or system) without flock, a lock file naming a live process holds
    the folder, one naming a dead process does not."""
    import granplug.app.output_folder as output_folder

    monkeypatch.setattr(output_folder, "fcntl", None)
    first = FolderLock(tmp_path).acquire()  # names this process, which is alive
    with pytest.raises(
        ScenarioError, match=rf"in use by another granplug run \(process {os.getpid()}"
    ):
        FolderLock(tmp_path).acquire()
    first.release()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / LOCK).write_text(json.dumps({"pid": dead.pid, "host": os.uname().nodename}))
    with FolderLock(tmp_path):
        assert json.loads((tmp_path / LOCK).read_text())["pid"] == os.getpid()
    assert not (tmp_path / LOCK).exists()
