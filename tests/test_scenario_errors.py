"""Bad input: each a clear error naming the key, raised before anything is written."""

from __future__ import annotations

import json
import os
import re

import numpy as np
import pytest

from granplug.app.cli import main
from granplug.app.plugins import get_plugins
from granplug.app.scenario import scenario_from_dict
from granplug.errors import ScenarioError

GOOD = """
[basin]
shape = "hexagon"
size = 4
[[strikers]]
kind = "single"
edge = "top"
v0 = 0.4
[run]
t_end = 1e-5
save_every = 1e-6
"""


def _run(tmp_path, text, *extra):
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "out"
    rc = main(["run", str(f), "--out", str(out), "--no-progress", *extra])
    return rc, out


def known(kind: str) -> str:
    """The registered names of ``kind``, as an unknown-name error lists them (the installed
    plugins decide which there are)."""
    return ", ".join(get_plugins().registries[kind].names())


HEXAGON_EDGES = "top, bottom, upper-left, upper-right, lower-left, lower-right"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[basin\nshape = 'hexagon'",
            "not valid TOML: Expected ']' at the end of a table declaration (at line 1, column 7)",
        ),
        (
            GOOD.replace("size = 4", "size = 4\ncolour = 'red'"),
            "[basin.colour] unknown key 'colour'; known keys here: radius, radius_spread, seed, "
            "shape, size",
        ),
        (
            GOOD.replace("size = 4", "size = 'big'"),
            "[basin.size] expected an integer, got str 'big'",
        ),
        (
            GOOD.replace('"hexagon"', '"octagon"'),
            "[basin.shape] unknown basin 'octagon'; known basins: {basin}",
        ),
        (
            GOOD + "[materials]\nbeads = 'gold'\n",
            "[materials.beads] unknown material 'gold'; known materials: {material}",
        ),
        (
            GOOD.replace('kind = "single"', 'kind = "hammer"'),
            "[strikers.0.kind] unknown striker 'hammer'; known strikers: {striker}",
        ),
        (
            GOOD.replace("size = 4", "size = 1"),
            "[basin.size] 1 is not allowed: expected an integer ≥ 2",
        ),
        (
            GOOD.replace("size = 4", "size = 4\nradius = 0.0"),
            "[basin.radius] 0.0 is not allowed: expected a radius > 0 (m)",
        ),
        (
            GOOD.replace("v0 = 0.4", "v0 = -0.4"),
            "[strikers.0.v0] -0.4 is not allowed: expected a speed > 0 (m/s)",
        ),
        (
            GOOD.replace("t_end = 1e-5", "t_end = 0.0"),
            "[run.t_end] 0.0 is not allowed: expected a time > 0 (s)",
        ),
        (
            GOOD.replace('edge = "top"', 'edge = "left"'),
            "[strikers.0.edge] the hexagon basin has no edge 'left'; its edges are: "
            + HEXAGON_EDGES,
        ),
        (
            GOOD.replace("v0 = 0.4", "v0 = true"),
            "[strikers.0.v0] expected a number, got bool True",
        ),
        (
            GOOD + "[contact]\nlaw = 'wall-hertz'\n",
            "[contact.law] 'wall-hertz' is not a bead-bead law",
        ),
        (
            GOOD.replace("save_every = 1e-6", "solver = 'rk4'"),
            "[run.solver] unknown solver 'rk4'; known solvers: {solver}",
        ),
    ],
)
def test_bad_input_names_the_key_and_writes_nothing(tmp_path, capsys, text, message):
    rc, out = _run(tmp_path, text)
    err = capsys.readouterr().err
    assert rc == 2
    assert not out.exists()
    kinds = ("basin", "material", "striker", "solver")
    expected = message.format(**{k: known(k) for k in kinds})
    assert err == f"granplug: error: {tmp_path / 's.toml'}: {expected}\n"


def test_override_with_bad_value_is_named(tmp_path, capsys):
    rc, out = _run(tmp_path, GOOD, "--set", "basin.size=0")
    assert rc == 2 and not out.exists()
    assert capsys.readouterr().err == (
        f"granplug: error: {tmp_path / 's.toml'}: [basin.size] 0 is not allowed: expected an "
        "integer ≥ 2\n"
    )


def test_missing_file(tmp_path, capsys):
    rc = main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert capsys.readouterr().err == (
        f"granplug: error: {tmp_path / 'nope.toml'}: cannot read the scenario: No such file or "
        "directory\n"
    )


def test_solver_failure_reports_time_and_keeps_samples(tmp_path, capsys):
    # a step cap of 10 ns and 500 steps per interval: the first two 1 µs intervals pass, the
    # third (to 100 µs) cannot
    text = GOOD.replace("save_every = 1e-6", "saveat = [0.0, 1e-6, 2e-6, 1e-5]").replace(
        "t_end = 1e-5", "t_end = 1e-5\nsolver_options = {max_step = 1e-8, max_num_steps = 500}"
    )
    rc, out = _run(tmp_path, text)
    err = capsys.readouterr().err
    assert rc == 1
    assert "integration reached t = " in err
    data = np.load(out / "solution.npz")
    assert list(data["t"][:3]) == [0.0, 1e-6, 2e-6]
    assert data["velocity"].shape[1:] == (37, 2)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["retcode"] == "MaxIters"  # the step cap
    assert 2e-6 <= metrics["t_reached"] < 1e-5


def test_good_run_writes_the_contracted_outputs(tmp_path):
    rc, out = _run(tmp_path, GOOD)
    assert rc == 0
    data = np.load(out / "solution.npz")
    assert data["t"].shape == (11,)
    for name, shape in [
        ("position", (37, 2)),
        ("displacement", (11, 37, 2)),
        ("velocity", (11, 37, 2)),
        ("kinetic_energy", (11,)),
        ("total_energy", (11,)),
        ("material", (37,)),
        ("row", (37,)),
    ]:
        assert data[name].shape == shape, name
    assert set(data["material"]) == {"steel"}
    assert data["row"].min() == 1  # the struck row
    m = json.loads((out / "metrics.json").read_text())
    for key in ("front_speed", "max_kinetic_energy", "energy_drift", "solver", "scenario"):
        assert key in m
    assert m["solver"]["nfev"] > 0 and m["solver"]["wall_time"] > 0
    assert m["scenario"]["basin"]["size"] == 4


@pytest.mark.parametrize(
    ("observer", "message"),
    [
        (
            "kind = 'energy'\npath = 'no/such/folder/e.csv'",
            "[observers.0.path] 'no/such/folder/e.csv': the folder {out}/no/such/folder does not "
            "exist",
        ),
        (
            "kind = 'microscope'",
            "[observers.0.kind] unknown observer 'microscope'; known observers: {observers}",
        ),
        (
            "kind = 'probes'\nbeads = [0, 5000]",
            "[observers.0.beads] probes: no bead 5000 in this basin: its 37 beads are numbered 0 "
            "to 36",
        ),
        (
            "kind = 'rerun'\nprobe_beads = [99]",
            "[observers.0.probe_beads] rerun: no bead 99 in this basin: its 37 beads are "
            "numbered 0 to 36",
        ),
    ],
)
def test_bad_observers_fail_before_the_run(tmp_path, capsys, observer, message):
    rc, out = _run(tmp_path, GOOD + "[[observers]]\n" + observer + "\n")
    err = capsys.readouterr().err
    assert rc == 2, err
    assert not out.exists()
    expected = message.format(out=out, observers=known("observer"))
    assert err == f"granplug: error: {tmp_path / 's.toml'}: {expected}\n"


def test_summary_copes_with_unmeasured_metrics(tmp_path, capsys):
    rc, out = _run(
        tmp_path, GOOD.replace("save_every = 1e-6", "save_every = 1e-6\nkeep_samples = false")
    )
    assert rc == 0
    assert "not measured" in capsys.readouterr().out


# --- files that are not scenarios, and outputs that cannot be: one line each, exit 2 ----------
NOT_SCENARIOS = {
    "Latin-1": (
        b'title = "caf\xe9"\n' + GOOD.encode(),
        "not valid TOML: the file is not UTF-8 text (byte 12 is 0xe9); TOML files are UTF-8",
    ),
    "binary": (
        b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
        "not valid TOML: the file is not UTF-8 text (byte 0 is 0x89); TOML files are UTF-8",
    ),
    "2000-deep arrays": (
        b"x = " + b"[" * 2000 + b"]" * 2000 + b"\n",
        "not valid TOML here: arrays or tables nested too deeply to read (a scenario nests at "
        "most 16 deep)",
    ),
    "500 nested tables": (
        ("[" + ".".join(["a"] * 500) + "]\nx = 1\n").encode(),
        "tables or arrays nest deeper than 16 levels: no scenario key takes such a value",
    ),
}


@pytest.mark.parametrize("kind", list(NOT_SCENARIOS))
@pytest.mark.parametrize("command", ["run", "run --v0 0.3", "show", "sweep"])
def test_a_file_that_is_not_a_scenario_is_one_line(tmp_path, capsys, kind, command):
    content, message = NOT_SCENARIOS[kind]
    f = tmp_path / "s.toml"
    f.write_bytes(content)
    out = tmp_path / "out"
    name, *flags = command.split()
    outputs = ["-o", str(tmp_path / "x.png")] if name == "show" else ["--out", str(out)]
    assert main([name, str(f), *outputs, *flags]) == 2
    assert capsys.readouterr().err == f"granplug: error: {f}: {message}\n"
    assert list(tmp_path.iterdir()) == [f]


def test_a_nested_dict_from_python_is_refused_before_it_is_copied():
    deep: dict = {}
    node = deep
    for _ in range(2000):
        node["a"] = {}
        node = node["a"]
    with pytest.raises(ScenarioError, match="nest deeper than 16 levels"):
        scenario_from_dict({"basin": {"shape": "hexagon", "size": 3}, "deep": deep})


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            ["--saveat", ","],
            "{f}: [run.saveat] [] is not allowed: expected a list of at least one time ≥ 0 (s)",
        ),
        (
            ["--out", "/dev/full/x"],
            "the output folder /dev/full/x cannot be made: /dev/full is a file, not a folder",
        ),
    ],
    ids=["empty saveat", "out under a file"],
)
def test_run_flags_that_cannot_work_are_one_line(tmp_path, capsys, flags, message):
    rc, out = _run(tmp_path, GOOD, *flags)
    assert rc == 2
    f = tmp_path / "s.toml"
    assert capsys.readouterr().err == f"granplug: error: {message.format(f=f)}\n"
    assert not out.exists()


def test_a_sample_count_too_large_for_the_memory_is_refused_keep_samples_or_not(tmp_path, capsys):
    # 2e9 samples: their times and the observers' series alone would take 640 GB
    flags = ["--t-end", "2e-3", "--save-every", "1e-12", "--set", "run.keep_samples=false"]
    rc, out = _run(tmp_path, GOOD, *flags)
    assert rc == 2
    err = capsys.readouterr().err
    samples = round(2e-3 / 1e-12) + 1
    assert err.startswith(
        f"granplug: error: {tmp_path}/s.toml: [run.save_every] a run of 37 beads and "
        f"{samples:,} samples needs about "
    )
    fewer = r"more than the [0-9.]+ GB available: save fewer samples \(run\.save_every\)\n$"
    assert re.search(fewer, err)
    assert not out.exists()


def test_explicit_sample_times_too_many_for_the_memory_are_named_as_such(monkeypatch):
    import granplug.app.scenario as scenario

    monkeypatch.setattr(scenario, "_available_memory", lambda: 10**9)  # 1 GB free
    run = {"t_end": 1.0, "saveat": [0.0] * 10_000_000, "keep_samples": True}
    with pytest.raises(ScenarioError) as err:
        scenario.check_memory(37, run)
    # 37 beads: 1500 B each, 320 B a sample, and 2 × 32 B a bead and sample kept
    need = 37 * 1500 + 320 * 10**7 + 64 * 37 * 10**7
    assert str(err.value) == (
        f"[run.saveat] a run of 37 beads and 10,000,000 samples needs about {need / 1e9:.3g} GB "
        f"of memory ({(need - 37 * 1500) / 1e9:.3g} GB of it for the samples), more than the "
        "1 GB available: save fewer samples (run.saveat) or set run.keep_samples = false"
    )


@pytest.mark.parametrize(
    ("output", "message"),
    [
        (
            "x.jpg",
            "-o {dir}/x.jpg: '{dir}/x.jpg' has suffix '.jpg': a picture is written as "
            ".png, .pdf or .svg, chosen by its file name",
        ),
        ("", "-o {dir}: that is a folder; give a picture file (e.g. setup.png)"),
        (
            "missing/dir/x.png",
            "-o {dir}/missing/dir/x.png: the folder {dir}/missing/dir does not exist",
        ),
    ],
    ids=["jpg", "folder", "missing folder"],
)
def test_show_output_that_cannot_be_written_is_one_line(tmp_path, capsys, output, message):
    f = tmp_path / "s.toml"
    f.write_text(GOOD)
    target = str(tmp_path / output) if output else str(tmp_path)
    assert main(["show", str(f), "-o", target]) == 2
    assert capsys.readouterr().err == f"granplug: error: {message.format(dir=tmp_path)}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]  # no folder made either


def test_numba_disable_jit_says_granplug_needs_the_compiler():
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", "import granplug"],
        capture_output=True,
        text=True,
        env={**os.environ, "NUMBA_DISABLE_JIT": "1"},
    )
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == (
        "ImportError: granplug cannot run with NUMBA_DISABLE_JIT set: CVODE's callbacks, the "
        "force kernels and the contact laws are numba-compiled code, none of which runs "
        "uncompiled; unset NUMBA_DISABLE_JIT"
    )
    assert "decorate" not in done.stderr
