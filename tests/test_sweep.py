"""Sweeps (granplug.app.sweep, ``granplug sweep``): ranges, checks, the results table written run by
run, failures recorded, resuming after a killed worker and client, and the paper's laws.

The Dask test starts a 2-worker LocalCluster on 127.0.0.1 and closes it however it ends.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import tmpfs

from granplug.app.cli import main
from granplug.app.pictures import power_law_fit
from granplug.app.scenario import scenario_from_dict
from granplug.app.scenario_problem import ScenarioProblem
from granplug.app.sweep import expand, load_sweep, read_table, run_sweep, sweep_from_dict
from granplug.errors import ScenarioError
from granplug.ode.ensemble import EnsembleDask, EnsembleSerial

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "examples" / "paper" / "sweeps"

SMALL = """
title = "small sweep"
[basin]
shape = "hexagon"
size = 5
[[strikers]]
kind = "single"
edge = "top"
v0 = 0.4
[run]
t_end = {t_end}
save_every = {save_every}
"""


def write(
    tmp_path: Path, sweep: str, *, size: int = 5, t_end: float = 2e-4, save_every: float = 1e-6
) -> Path:
    path = tmp_path / "sweep.toml"
    base = SMALL.format(t_end=t_end, save_every=save_every).replace("size = 5", f"size = {size}")
    path.write_text(base + "[sweep]\n" + sweep)
    return path


def rows_of(out: Path) -> list[dict]:
    with (out / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_ranges_and_products():
    assert expand({"start": 0, "stop": 60, "num": 13}, key="k")[:3] == [0.0, 5.0, 10.0]
    assert expand({"start": 0.1, "stop": 1.6, "num": 5, "log": True}, key="k") == [
        0.1,
        0.2,
        0.4,
        0.8,
        1.6,
    ]
    assert expand({"start": 0, "stop": 1, "step": 0.25}, key="k") == [0, 0.25, 0.5, 0.75, 1]
    for bad in (
        {"start": 0, "stop": 1},
        {"start": 0, "stop": 1, "num": 0},
        3,
        [],
        {"start": 0, "stop": 1, "num": 2, "nmu": 1},
    ):
        with pytest.raises(ScenarioError, match=r"\[sweep\.k\]"):
            expand(bad, key="k")
    raw = {
        "basin": {"shape": "hexagon", "size": 5},
        "strikers": [{"v0": 0.4}],
        # the unquoted TOML key strikers.0.v0 arrives as nested tables
        "sweep": {"strikers": {"0": {"v0": [0.1, 0.2]}}, "run.t_end": [1e-4, 2e-4, 3e-4]},
    }
    sweep = sweep_from_dict(raw)
    assert "sweep" not in sweep.base and sweep.keys == ["strikers.0.v0", "run.t_end"]
    runs = sweep.runs()
    assert len(runs) == len(sweep) == 6
    assert runs[1].values == {"strikers.0.v0": 0.1, "run.t_end": 2e-4}
    assert len({r.id for r in runs}) == 6
    assert sweep_from_dict(raw).runs()[4].id == runs[4].id  # ids are stable


def test_bad_key_fails_before_anything_runs(tmp_path):
    path = write(tmp_path, '"strikers.0.vv0" = [0.1, 0.2]\n')
    with pytest.raises(ScenarioError, match=r"\[sweep\.strikers\.0\.vv0\].*unknown key 'vv0'"):
        run_sweep(load_sweep(path), tmp_path / "out", progress=False)
    path = write(tmp_path, '"strikers.3.v0" = [0.1, 0.2]\n')
    with pytest.raises(ScenarioError, match=r"\[sweep\.strikers\.3\.v0\]"):
        run_sweep(load_sweep(path), tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2


def test_impossible_values_are_recorded_and_the_others_finish(tmp_path, capsys):
    path = write(
        tmp_path, '"strikers.0.v0" = [0.2, -1.0, 0.4]\n"strikers.0.edge" = ["top", "nowhere"]\n'
    )
    out = tmp_path / "out"
    code = main(["sweep", str(path), "--out", str(out), "--workers", "0", "--no-progress"])
    assert code == 1  # some runs failed
    rows = rows_of(out)
    assert len(rows) == 6
    by = {(r["strikers.0.v0"], r["strikers.0.edge"]): r for r in rows}
    assert {k for k, r in by.items() if r["status"] == "ok"} == {("0.2", "top"), ("0.4", "top")}
    assert "[strikers.0.v0] -1.0 is not allowed" in by[("-1.0", "top")]["error"]
    assert "no edge 'nowhere'" in by[("0.4", "nowhere")]["error"]
    ok = by[("0.4", "top")]
    # the row holds what the same scenario run directly gives (the table's repr of floats
    # round-trips, so bit for bit)
    base = load_sweep(path).base
    direct = scenario_from_dict(base).run(progress=False).metrics
    assert float(ok["max_kinetic_energy"]) == direct["max_kinetic_energy"]
    assert int(ok["nfev"]) == direct["solver"]["nfev"]
    assert float(ok["energy_drift"]) == direct["energy_drift"]
    assert float(ok["wall_time"]) > 0 and ok["error"] == ""
    assert "2 ok, 4 failed" in capsys.readouterr().out
    # the table is never overwritten; --resume reruns the failed runs only, one row each
    with pytest.raises(ScenarioError, match="--resume"):
        run_sweep(load_sweep(path), out, progress=False)
    res = run_sweep(load_sweep(path), out, resume=True, progress=False, pictures=False)
    assert res.ran == 4 and res.skipped == 2
    assert sorted(r["run_id"] for r in rows_of(out)) == sorted(r["run_id"] for r in rows)


def test_torn_last_line_is_dropped_on_resume(tmp_path):
    path = write(tmp_path, '"strikers.0.v0" = [0.2, 0.4, 0.8]\n')
    out = tmp_path / "out"
    run_sweep(load_sweep(path), out, progress=False, pictures=False)
    text = (out / "results.csv").read_text().splitlines(keepends=True)
    # the writer killed in the middle of the last row
    (out / "results.csv").write_text("".join(text[:-1]) + text[-1][:20])
    assert len(read_table(out / "results.csv")) == 2
    res = run_sweep(load_sweep(path), out, resume=True, progress=False, pictures=False)
    assert res.ran == 1 and [r["status"] for r in res.rows] == ["ok"] * 3
    assert len(rows_of(out)) == 3


def test_v0_sweep_reproduces_the_papers_laws(tmp_path):
    """The paper's hexagon, v0 = 0.1..1.6 m/s, 1 ms: front speed ∝ v0^(1/5), E_max ∝ v0²."""
    text = (SWEEPS / "wavespeed.toml").read_text()
    text = text.replace(
        '"strikers.0.v0" = [0.1, 0.15, 0.2, 0.3, 0.4, 0.6, 0.8, 1.2, 1.6]',
        '"strikers.0.v0" = {start = 0.1, stop = 1.6, num = 5, log = true}',
    )
    path = tmp_path / "wavespeed.toml"
    path.write_text(text)
    sweep = load_sweep(path)
    assert sweep.base["run"] == {"t_end": 1e-3, "save_every": 2.5e-7}
    res = run_sweep(sweep, tmp_path / "out", progress=False)
    v0 = [r["strikers.0.v0"] for r in res.rows]
    assert v0 == [0.1, 0.2, 0.4, 0.8, 1.6]
    _, p_speed = power_law_fit(v0, [r["front_speed"] for r in res.rows])
    _, p_energy = power_law_fit(v0, [r["max_kinetic_energy"] for r in res.rows])
    assert p_speed == pytest.approx(0.20, abs=1e-3)  # measured 0.2 − 4.8e-5
    assert p_energy == pytest.approx(2.00, abs=1e-3)  # measured 2 + 6.2e-5
    names = sorted(p.name for p in res.pictures)
    assert names == ["front_speed_vs_strikers_0_v0.png", "max_kinetic_energy_vs_v0.png"]
    assert all(p.stat().st_size > 1000 for p in res.pictures)


@pytest.mark.parametrize("name", ["wavespeed", "energy", "VaryingAngle"])
def test_paper_sweep_files_are_valid(name):
    from granplug.app.sweep import validate_sweep

    sweep = load_sweep(SWEEPS / f"{name}.toml")
    assert len(sweep) >= 9 and validate_sweep(sweep) == {}


N_KILLED = 8
"""Runs of the killed-worker sweep: enough that the client is still running after two rows."""


def test_killed_worker_then_killed_client_then_resume(tmp_path):
    """A sweep on a 2-worker LocalCluster: one worker process is killed while it runs, then
    the client (a ``granplug sweep`` process) is killed part way; ``--resume`` then runs only
    the missing runs and the table ends with every run exactly once."""
    path = write(
        tmp_path,
        f'"strikers.0.v0" = {{start = 0.1, stop = 1.6, num = {N_KILLED}}}\n',
        size=11,
        t_end=1e-3,
        save_every=2.5e-7,
    )
    out = tmp_path / "out"
    sweep = load_sweep(path)
    alg = EnsembleDask(n_workers=2)
    proc = None
    try:
        with alg:
            client = alg.client
            alg.warm_up(ScenarioProblem(sweep.base))
            pids = client.run(os.getpid)
            proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "granplug.app.cli",
                    "sweep",
                    str(path),
                    "--out",
                    str(out),
                    "--scheduler",
                    client.scheduler.address,
                    "--no-progress",
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                cwd=tmp_path,
            )
            # kill a worker in the middle of a run
            deadline = time.monotonic() + 120
            busy = {}
            while not busy and time.monotonic() < deadline and proc.poll() is None:
                busy = {w: k for w, k in client.processing().items() if k}
                time.sleep(0.02)
            assert busy, "the sweep never reached the workers"
            os.kill(pids[next(iter(busy))], signal.SIGKILL)
            # then the client, once some rows are in
            while time.monotonic() < deadline and proc.poll() is None:
                if (out / "results.csv").exists() and len(read_table(out / "results.csv")) >= 2:
                    break
                time.sleep(0.02)
            assert proc.poll() is None, "the sweep finished before its client could be killed"
            proc.kill()
            proc.wait(timeout=30)
            partial = read_table(out / "results.csv")
            assert 2 <= len(partial) < N_KILLED
            res = run_sweep(
                load_sweep(path), out, ensemble_alg=alg, resume=True, progress=False, pictures=False
            )
            client.wait_for_workers(2, timeout=60)  # the nanny restarted the killed worker
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        alg.close()
    rows = rows_of(out)
    assert sorted(r["run_id"] for r in rows) == sorted(r.id for r in sweep.runs())
    assert all(r["status"] == "ok" for r in rows)
    assert res.skipped == len(partial) and res.ran == N_KILLED - len(partial)
    # the rows from before the kill are kept as they were
    before = {r["run_id"]: r for r in partial}
    assert all(before[r["run_id"]] == r for r in rows if r["run_id"] in before)
    serial = run_sweep(
        load_sweep(path),
        tmp_path / "serial",
        ensemble_alg=EnsembleSerial(),
        progress=False,
        pictures=False,
    )
    same = {r["run_id"]: r["max_kinetic_energy"] for r in serial.rows}
    assert {r["run_id"]: float(r["max_kinetic_energy"]) for r in rows} == same


def test_resume_reruns_a_row_whose_swept_value_was_edited(tmp_path, capsys):
    path = write(tmp_path, '"strikers.0.v0" = [0.2, 0.4]\n', size=3)
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--workers", "0", "--no-progress"]
    assert main(args) == 0
    table = (out / "results.csv").read_text()
    assert table.count(",0.4,") == 1
    (out / "results.csv").write_text(table.replace(",0.4,", ",9.9,"))  # by hand
    capsys.readouterr()
    assert main([*args, "--resume"]) == 0
    printed = capsys.readouterr().out
    assert "(1 run now, 1 already done)" in printed
    assert "re-ran 1 runs whose rows' swept values were not those of their run id" in printed
    assert sorted(float(r["strikers.0.v0"]) for r in rows_of(out)) == [0.2, 0.4]
    # the row kept is the run at v0 = 0.4: a Hertzian crystal's largest kinetic energy
    # grows as v0² (its motion at λ v0 is the one at v0, λ times faster in velocity)
    energies = {float(r["strikers.0.v0"]): float(r["max_kinetic_energy"]) for r in rows_of(out)}
    assert energies[0.4] / energies[0.2] == pytest.approx(4.0, rel=0.05)


def test_sweep_out_must_be_a_folder_that_can_be_written(tmp_path, capsys):
    path = write(tmp_path, '"strikers.0.v0" = [0.2]\n', size=3, t_end=2e-5)
    (tmp_path / "f").write_text("a file")
    assert main(["sweep", str(path), "--out", str(tmp_path / "f"), "--workers", "0"]) == 2
    assert capsys.readouterr().err == (
        f"granplug: error: the output folder {tmp_path / 'f'} is a file, not a folder\n"
    )


def test_resume_into_a_read_only_folder_is_one_line(tmp_path, capsys):
    disk = tmpfs(tmp_path / "disk", "size=4m")
    folder = next(disk)
    try:
        path = write(tmp_path, '"strikers.0.v0" = [0.2, 0.4]\n', size=3, t_end=2e-5)
        out = folder / "out"
        args = ["sweep", str(path), "--out", str(out), "--workers", "0", "--no-progress"]
        assert main(args) == 0
        table = (out / "results.csv").read_text()
        subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
        capsys.readouterr()
        assert main([*args, "--resume"]) == 2
        assert capsys.readouterr().err == (
            f"granplug: error: the output folder {out} cannot be written ({out} is read-only)\n"
        )
        assert (out / "results.csv").read_text() == table
    finally:
        next(disk, None)
