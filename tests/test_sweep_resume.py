"""``--resume`` keeps only rows computed from the scenario as it is now: each row carries a
digest of the base scenario with its values set (and granplug's model version); a row whose
digest differs is re-run and counted. Failed rows say how far their run got."""

from __future__ import annotations

import csv
from pathlib import Path

from granplug.app.cli import main
from granplug.app.sweep import load_sweep, run_sweep

BASE = """
title = "small sweep"
[basin]
shape = "hexagon"
size = {size}
[[strikers]]
kind = "single"
edge = "top"
v0 = 0.4
[run]
t_end = {t_end}
save_every = 1e-6
{extra}
[sweep]
"strikers.0.v0" = [0.2, 0.4, 0.8]
"""


def write(tmp_path: Path, *, size: int = 5, t_end: float = 2e-5, extra: str = "") -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(BASE.format(size=size, t_end=t_end, extra=extra))
    return path


def rows_of(out: Path) -> list[dict]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_resume_reruns_every_row_of_an_edited_scenario_and_none_of_an_unchanged_one(
    tmp_path, capsys
):
    out = tmp_path / "out"
    path = write(tmp_path)
    first = run_sweep(load_sweep(path), out, progress=False, pictures=False)
    assert first.ran == 3 and first.stale == 0
    digests = {r["run_id"]: r["digest"] for r in rows_of(out)}
    assert len(set(digests.values())) == 3 and all(len(d) == 16 for d in digests.values())

    same = run_sweep(load_sweep(path), out, resume=True, progress=False, pictures=False)
    assert (same.ran, same.skipped, same.stale) == (0, 3, 0)
    assert {r["run_id"]: r["digest"] for r in rows_of(out)} == digests

    # the base file edited: a longer run on a larger crystal; every row is another run now
    write(tmp_path, size=6, t_end=3e-5)
    code = main(["sweep", str(path), "--out", str(out), "--workers", "0", "--resume"])
    assert code == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "small sweep: 3 runs, 3 ok, 0 failed (3 run now, 0 already done)"
    assert printed[1] == (
        "  re-ran 3 runs whose rows were computed from an earlier version of the scenario "
        "(the base file or granplug's model changed)"
    )
    rows = rows_of(out)
    assert len(rows) == 3
    assert not {r["digest"] for r in rows} & set(digests.values())
    assert {float(r["t_reached"]) for r in rows} == {3e-5}


def test_a_failed_row_says_how_far_its_run_got(tmp_path):
    # CVODE allowed 5 steps between samples gives up early, at a time it reports
    path = write(tmp_path, extra="solver_options = {max_num_steps = 5}")
    res = run_sweep(load_sweep(path), tmp_path / "out", progress=False, pictures=False)
    rows = rows_of(tmp_path / "out")
    assert [r["status"] for r in rows] == ["failed"] * 3 and len(res.failed) == 3
    for row in rows:
        assert row["retcode"] == "MaxIters"  # the step cap
        assert 0 < float(row["t_reached"]) < 2e-5
        assert row["error"].startswith("SolverError: ")
        assert row["error"].endswith(f"(integration reached t = {float(row['t_reached']):.6g} s)")
