"""Titles that follow the overrides (a scenario's, a sweep's pictures') and a sweep's table in
the sweep's order, whatever order the runs finished in."""

from __future__ import annotations

import csv
from pathlib import Path

from conftest import hexagon_dict

from granplug.app import pictures
from granplug.app.scenario import scenario_from_dict
from granplug.app.sweep import load_sweep, run_sweep

SWEEP = """
title = "small sweep"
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
[sweep]
"strikers.0.v0" = [0.2, 0.4, 0.8]
"""


def _titled(**over):
    d = hexagon_dict(4)
    d["title"] = "one perpendicular strike on the top edge"
    return scenario_from_dict(d, overrides=over).title


def test_a_title_says_what_an_override_changed():
    assert _titled() == "one perpendicular strike on the top edge"
    assert _titled(**{"strikers.0.edge": "bottom"}) == (
        'one perpendicular strike on the top edge (with strikers.0.edge = "bottom")'
    )
    assert _titled(**{"strikers.0.v0": 0.8, "basin.size": 5}) == (
        "one perpendicular strike on the top edge (with strikers.0.v0 = 0.8, basin.size = 5)"
    )
    # how a run is made or recorded is not what the title describes
    assert _titled(**{"run.t_end": 1e-4, "observers": []}) == (
        "one perpendicular strike on the top edge"
    )
    assert _titled(**{"title": "mine", "strikers.0.edge": "bottom"}) == "mine"


def _rows(out: Path) -> list[dict]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_the_final_table_is_in_the_sweeps_order(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    run_sweep(load_sweep(path), out, progress=False, pictures=False)
    ids = [r["run_id"] for r in _rows(out)]
    # keep only the last run's row: a resumed sweep appends the first two after it, so the
    # rows are written in the order [2, 0, 1]; the finished table is in the sweep's order
    with (out / "results.csv").open() as f:
        header, *lines = f.read().splitlines()
    (out / "results.csv").write_text("\n".join([header, lines[2]]) + "\n")
    res = run_sweep(load_sweep(path), out, resume=True, progress=False, pictures=False)
    assert res.ran == 2
    assert [r["run_id"] for r in _rows(out)] == ids
    assert [r["strikers.0.v0"] for r in _rows(out)] == ["0.2", "0.4", "0.8"]


def test_each_sweep_picture_names_what_it_shows(tmp_path, monkeypatch):
    titles = {}
    for name in ("front_speed_vs", "max_energy_vs_v0"):
        real = getattr(pictures, name)

        def spy(*args, _real=real, _name=name, **kwargs):
            titles[_name] = kwargs.get("title")
            return _real(*args, **kwargs)

        monkeypatch.setattr(pictures, name, spy)
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP.replace("t_end = 2e-5", "t_end = 1e-4"))
    run_sweep(load_sweep(path), tmp_path / "out", progress=False)
    assert titles["max_energy_vs_v0"] == "largest kinetic energy against v0\nsmall sweep"
    if "front_speed_vs" in titles:  # only when a front speed was measured
        assert titles["front_speed_vs"] == "front speed against v0\nsmall sweep"
