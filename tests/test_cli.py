"""The ``granplug`` command line: every override flag of ``run`` checked on what the run then
did, ``--set`` (a new table, a missing item, values that are not TOML), ``--progress``,
``show --set/--title``, ``plugins --json`` and ``sweep --workers N``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from independent import STEEL, R, sphere_mass

from granplug.app import pictures
from granplug.app.cli import main
from granplug.app.plugins import get_plugins

GOOD = """
title = "cli"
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
M = sphere_mass(STEEL)


def _run(tmp_path, *flags, text=GOOD):
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "out"
    rc = main(["run", str(f), "--out", str(out), "--no-progress", *flags])
    return rc, out


def _metrics(out) -> dict:
    return json.loads((out / "metrics.json").read_text())


def test_t_end_save_every_and_rtol_reach_the_run(tmp_path):
    rc, out = _run(tmp_path, "--t-end", "2e-5", "--save-every", "4e-6", "--rtol", "1e-7")
    assert rc == 0
    m = _metrics(out)
    assert m["t_reached"] == 2e-5
    assert m["scenario"]["run"]["rtol"] == 1e-7
    np.testing.assert_allclose(np.load(out / "solution.npz")["t"], 4e-6 * np.arange(6), rtol=1e-12)


def test_saveat_gives_exactly_those_samples(tmp_path):
    rc, out = _run(tmp_path, "--saveat", "0,3e-6, 7e-6,1e-5")
    assert rc == 0
    np.testing.assert_array_equal(np.load(out / "solution.npz")["t"], [0.0, 3e-6, 7e-6, 1e-5])


def test_saveat_that_is_not_numbers_is_named(tmp_path, capsys):
    rc, out = _run(tmp_path, "--saveat", "0,soon")
    assert rc == 2 and not out.exists()
    assert capsys.readouterr().err == (
        "granplug: error: [run.saveat] --saveat wants numbers separated by commas, got '0,soon'\n"
    )


TWO = GOOD + '[[strikers]]\nkind = "single"\nedge = "bottom"\nv0 = 0.1\n'


def test_v0_sets_every_striker_and_wins_over_set(tmp_path):
    rc, out = _run(tmp_path, "--set", "strikers.0.v0=0.2", "--v0", "0.3", text=TWO)
    assert rc == 0
    m = _metrics(out)
    assert [s["v0"] for s in m["scenario"]["strikers"]] == [0.3, 0.3]
    e0 = np.load(out / "solution.npz")["total_energy"][0]
    assert e0 == pytest.approx(2 * 0.5 * M * 0.3**2, rel=1e-14)


def test_v0_without_strikers_is_refused(tmp_path, capsys):
    text = GOOD.split("[[strikers]]")[0] + "[run]\nt_end = 1e-5\n"
    rc, out = _run(tmp_path, "--v0", "0.3", text=text)
    assert rc == 2 and not out.exists()
    f = tmp_path / "s.toml"
    assert capsys.readouterr().err == (
        f"granplug: error: {f}: [strikers] --v0 given but the scenario has no [[strikers]]\n"
    )


def test_set_creates_a_missing_table(tmp_path):
    rc, out = _run(tmp_path, "--set", "contact.precompression=1e-4")
    assert rc == 0
    m = _metrics(out)
    assert m["scenario"]["contact"]["precompression"] == 1e-4
    # the crystal is precompressed: energy at rest before the striker's, stored in the contacts
    e0 = np.load(out / "solution.npz")["total_energy"][0]
    assert e0 > 0.5 * M * 0.4**2 * (1 + 1e-6)


def test_set_of_a_missing_list_item_is_named(tmp_path, capsys):
    rc, out = _run(tmp_path, "--set", "strikers.1.v0=0.2")
    assert rc == 2 and not out.exists()
    f = tmp_path / "s.toml"
    assert capsys.readouterr().err == (
        f"granplug: error: {f}: [strikers.1.v0] no item '1' to override\n"
    )


def test_set_value_that_is_not_toml_is_a_string(tmp_path):
    # bottom is no TOML value: it arrives as the string "bottom" and the bottom edge is struck
    rc, out = _run(tmp_path, "--set", "strikers.0.edge=bottom")
    assert rc == 0
    m = _metrics(out)
    assert m["scenario"]["strikers"][0]["edge"] == "bottom"
    data = np.load(out / "solution.npz")
    struck = data["position"][data["row"] == 1]
    assert np.allclose(struck[:, 1], -3 * math.sqrt(3) * R)  # the bottom row


def test_set_without_equals_is_refused(tmp_path, capsys):
    rc, _ = _run(tmp_path, "--set", "strikers.0.v0")
    assert rc == 2
    assert capsys.readouterr().err == (
        "granplug: error: --set wants key.path=value, got 'strikers.0.v0'\n"
    )


def test_progress_shows_the_bar_at_once(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(GOOD)
    # --no-progress shows nothing; --progress shows the bar from the start (the default,
    # "auto", waits 2 s: not tested here, a loaded machine may take that long)
    assert main(["run", str(f), "--out", str(tmp_path / "a"), "--no-progress"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["run", str(f), "--out", str(tmp_path / "b"), "--progress"]) == 0
    # stderr is not a terminal here: progress lines, no carriage returns (docs/getting-started.md)
    err = capsys.readouterr().err
    assert err.startswith("simulated: 100% (0.010/0.010 ms)") and "\r" not in err


def _hexagon_contacts(n: int) -> int:
    """Bead-bead contacts of the n-per-edge hexagon: in-row pairs plus two per bead of the
    shorter of two neighbouring rows."""
    counts = [2 * n - 1 - abs(k) for k in range(-(n - 1), n)]
    return sum(c - 1 for c in counts) + sum(
        2 * min(a, b) for a, b in zip(counts, counts[1:], strict=False)
    )


def test_show_takes_set_and_title(tmp_path, capsys, monkeypatch):
    seen = []
    real = pictures.draw_setup

    def draw(system, path, *, title=None):
        seen.append((system.n_beads, title))
        return real(system, path, title=title)

    monkeypatch.setattr(pictures, "draw_setup", draw)
    f = tmp_path / "s.toml"
    f.write_text(GOOD)
    png = tmp_path / "setup.png"
    rc = main(["show", str(f), "-o", str(png), "--set", "basin.size=5", "--title", "Five"])
    assert rc == 0
    # the scenario's title says what --set changed (granplug.app.scenario._retitled)
    assert capsys.readouterr().out == (
        f"cli (with basin.size = 5): 61 beads, {_hexagon_contacts(5) + 1} contacts, "
        f"30 wall contacts, 1 striker -> {png}\n"
    )
    assert seen == [(61, "Five")] and png.is_file()
    # without --title, the scenario's own title
    assert main(["show", str(f), "-o", str(png)]) == 0
    assert seen[-1] == (37, "cli")


def test_plugins_json_lists_every_registered_thing(capsys):
    assert main(["plugins", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows == get_plugins().describe()
    names = {(r["kind"], r["name"]) for r in rows}
    assert {("solver", "cvode-adams"), ("basin", "hexagon"), ("observer", "front")} <= names


SWEEP = GOOD + '[sweep]\n"strikers.0.v0" = [0.2, 0.4]\n'


def test_sweep_workers_starts_that_many_and_matches_the_serial_sweep(tmp_path, monkeypatch):
    import csv

    import granplug.app.cli as cli

    seen = []

    class Spy(cli.EnsembleDask):
        def __exit__(self, *exc):
            seen.append(len(self.client.scheduler_info()["workers"]))
            return super().__exit__(*exc)

    monkeypatch.setattr(cli, "EnsembleDask", Spy)
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP)
    tables = {}
    for n in ("1", "0"):
        out = tmp_path / f"w{n}"
        assert main(["sweep", str(f), "--out", str(out), "--workers", n, "--no-progress"]) == 0
        with (out / "results.csv").open(newline="") as fh:
            tables[n] = {r["run_id"]: r for r in csv.DictReader(fh)}
    assert seen == [1]  # one LocalCluster of one worker; --workers 0 started none
    assert tables["1"].keys() == tables["0"].keys() and len(tables["0"]) == 2
    for run_id, row in tables["0"].items():
        assert row["status"] == tables["1"][run_id]["status"] == "ok"
        assert row["max_kinetic_energy"] == tables["1"][run_id]["max_kinetic_energy"]
