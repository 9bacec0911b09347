"""Bad input: each a clear error naming the key, raised before anything is written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from granplug.app.cli import main
from granplug.app.plugins import get_plugins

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
    assert metrics["retcode"] == "Failure"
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
