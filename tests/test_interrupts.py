"""SIGINT (Ctrl-C) and SIGTERM end a run cleanly: it stops at the next sample, writes every
output for the samples so far with retcode "Interrupted", says so in one line and exits with
128 + the signal; a second signal aborts at once. Real signals to a real `granplug run`."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest
from conftest import hexagon_toml
from granplug_plugins.observers.energy import COLUMNS
from test_atomic_outputs import check_whole

from granplug.app.output_folder import FolderLock
from granplug.app.recording import IncompleteRecordingWarning, load_recording
from granplug.errors import ScenarioError

SAVE_EVERY = 1e-5
T_END = 0.05  # long enough (several seconds of integration) to be interrupted in the middle
SCENARIO = textwrap.dedent(
    f"""
    title = "hexagon 5, to be interrupted"
    [basin]
    shape = "hexagon"
    size = 5
    [[strikers]]
    kind = "single"
    edge = "top"
    v0 = 0.4
    [run]
    t_end = {T_END}
    save_every = {SAVE_EVERY}
    [[observers]]
    kind = "energy"
    [[observers]]
    kind = "rerun"
    path = "run.rrd"
    batch = 64
    """
)


def launch(tmp_path, text: str = SCENARIO, *flags: str):
    """``granplug run`` of the scenario ``text`` into tmp_path/out, in a process of its own."""
    scenario = tmp_path / "s.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "granplug.app.cli", "run", str(scenario), "--out", str(out)]
        + list(flags),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore", "RUST_LOG": "off"},
    )
    return proc, out


def wait_until(proc, ready, what: str) -> None:
    deadline = time.monotonic() + 120
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, what
        time.sleep(0.01)


def start_run(tmp_path):
    proc, out = launch(tmp_path)
    # integrating: the recording grows by a batch of samples at a time
    rrd = out / "run.rrd"
    wait_until(proc, lambda: rrd.exists() and rrd.stat().st_size > 300_000, "no recording")
    return proc, out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_run_keeps_every_sample(tmp_path, sig):
    proc, out = start_run(tmp_path)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig
    assert "Traceback" not in err
    name = signal.Signals(sig).name
    line = err.strip().splitlines()[-1]
    match = re.fullmatch(
        rf"granplug: interrupted by {name} at ([0-9.]+) ms of 50 ms; "
        rf"outputs for ([0-9,]+) samples in {re.escape(str(out))}/",
        line,
    )
    assert match, line
    metrics = json.loads((out / "metrics.json").read_text())
    npz = np.load(out / "solution.npz")
    nt = len(npz["t"])
    assert metrics["retcode"] == "Interrupted"
    assert metrics["message"] == f"interrupted by {name}"
    assert 0 < nt < round(T_END / SAVE_EVERY) + 1  # stopped in the middle
    assert int(match.group(2).replace(",", "")) == nt
    # it stopped at a sample: t_reached is the last saved time (printed to 4 digits)
    assert metrics["t_reached"] == pytest.approx(npz["t"][-1], abs=0.5 * SAVE_EVERY)
    assert float(match.group(1)) == pytest.approx(metrics["t_reached"] * 1e3, rel=1e-3)
    np.testing.assert_allclose(npz["t"], SAVE_EVERY * np.arange(nt), rtol=1e-9, atol=1e-15)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = load_recording(out / "run.rrd")
    assert str(rec["status"]) == "interrupted"
    assert float(rec["t_reached"]) == metrics["t_reached"]
    np.testing.assert_allclose(rec["t"], npz["t"], rtol=0, atol=0.51e-9)
    assert [
        str(w.message).split(": ", 1)[1] for w in caught if w.category is IncompleteRecordingWarning
    ] == [
        f"its run was interrupted by {name} at t = {metrics['t_reached']:.6g} s; "
        f"recovered {nt} samples, t = 0 … {rec['t'][-1]:.6g} s"
    ]
    energy = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1)
    assert energy.shape == (nt, len(COLUMNS))


def test_a_second_signal_aborts_at_once(tmp_path):
    proc, out = start_run(tmp_path)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode in (-signal.SIGINT, 128 + signal.SIGINT)
    assert "Traceback" not in err
    # whatever it had written is whole (or it is absent)
    assert set(check_whole(out)) <= {"energy.csv", "energy.png", "metrics.json", "solution.npz"}


SWEEP = textwrap.dedent(
    """
    title = "a sweep to interrupt"
    [basin]
    shape = "hexagon"
    size = 5
    [[strikers]]
    kind = "single"
    edge = "top"
    v0 = 0.4
    [run]
    t_end = 0.1
    save_every = 1e-5
    [sweep]
    "strikers.0.v0" = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65]
    """
)


@pytest.mark.parametrize(
    "sig",
    [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)],  # it resumes: ~17 s
    ids=["SIGINT", "SIGTERM"],
)
def test_a_signal_ends_a_sweep_keeping_its_finished_rows(tmp_path, sig):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "granplug.app.cli", "sweep", str(path), "--out", str(out)]
    proc = subprocess.Popen(
        [*cmd, "--workers", "0", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    table = out / "results.csv"
    deadline = time.monotonic() + 120
    while not (table.exists() and len(table.read_text().splitlines()) >= 3):  # header + 2
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == (
        f"granplug: sweep interrupted by {signal.Signals(sig).name}; the finished runs are in "
        f"{out}/results.csv (run again with --resume for the others)"
    )
    done = len(table.read_text().splitlines()) - 1
    assert 2 <= done < 12
    if sig != signal.SIGTERM:
        return  # one resume is enough
    again = subprocess.run(
        [*cmd, "--workers", "0", "--no-progress", "--resume"], capture_output=True, text=True
    )
    assert again.returncode == 0, again.stderr
    assert f"({12 - done} run now, {done} already done)" in again.stdout


@pytest.mark.slow
def test_ctrl_c_to_a_dask_sweep_leaves_its_workers_quiet(tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, workers included: only the client
    answers (one line), the workers started with the signal ignored say nothing."""
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP.replace("t_end = 0.1", "t_end = 0.3"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "granplug.app.cli", "sweep", str(path), "--out", str(out)]
        + ["--workers", "2", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal gives it
    )
    table = out / "results.csv"
    deadline = time.monotonic() + 180
    while not (table.exists() and len(table.read_text().splitlines()) >= 2):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    rows = len(table.read_text().splitlines()) - 1
    assert proc.returncode == 130, f"exit {proc.returncode} with {rows} rows; stderr: {err}"
    assert err.splitlines() == [
        f"granplug: sweep interrupted by SIGINT; the finished runs are in {out}/results.csv "
        "(run again with --resume for the others)"
    ]


# --- a signal while the outputs are written -------------------------------------------------
WRITING = SCENARIO.replace(f"t_end = {T_END}", "t_end = 0.01")
PHASES = {
    # the phase line, and the samples it needs to last a while (the observers' files take a
    # second whatever their size; solution.npz, that many samples)
    "observers": ("writing the observers' outputs", 1_001),
    "solution": ("writing solution.npz and metrics.json", 10_001),
}
OUTPUTS = ["energy.csv", "energy.png", "metrics.json", "run.rrd", "solution.npz"]


def run_until(tmp_path, phase: str, signals: list[int]):
    """Run WRITING with its phase lines shown; send ``signals`` (50 ms apart) once stderr shows
    the line of ``phase``. Returns the process, its stderr and the output folder."""
    line_part, samples = PHASES[phase]
    every = f"save_every = {0.01 / (samples - 1):g}"
    proc, out = launch(tmp_path, WRITING.replace(f"save_every = {SAVE_EVERY}", every), "--progress")
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if line.startswith(f"granplug: {line_part} ...") or line.endswith(f"{line_part} ...\n"):
            for n, sig in enumerate(signals):
                if n:
                    time.sleep(0.05)
                proc.send_signal(sig)
            break
    else:
        raise AssertionError(f"no phase line {line_part!r} in {''.join(seen)}")
    _, rest = proc.communicate(timeout=120)
    return proc, "".join(seen) + rest, out


@pytest.mark.parametrize(
    ("phase", "sig"),
    [("observers", signal.SIGINT), ("solution", signal.SIGTERM)],
    ids=["observers-SIGINT", "solution-SIGTERM"],
)
def test_a_signal_while_the_outputs_are_written_finishes_them(tmp_path, phase, sig):
    proc, err, out = run_until(tmp_path, phase, [sig])
    n = PHASES[phase][1]
    name = signal.Signals(sig).name
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == (
        f"granplug: interrupted by {name} while the outputs were written, after the "
        f"integration had reached 10 ms of 10 ms: each output was finished; outputs for "
        f"{n:,} samples in {out}/"
    )
    # the finished run is all there, whole
    assert sorted(check_whole(out)) == [n for n in OUTPUTS if n != "run.rrd"]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["retcode"] == "Interrupted"
    assert metrics["message"].startswith(f"interrupted by {name} after the integration ended")
    assert metrics["t_reached"] == 0.01
    npz = np.load(out / "solution.npz")
    assert len(npz["t"]) == n and npz["t"][-1] == pytest.approx(0.01, rel=1e-12)
    energy = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1)
    assert energy.shape == (n, len(COLUMNS))
    rec = load_recording(out / "run.rrd")
    assert str(rec["status"]) == "complete" and len(rec["t"]) == n
    assert not (out / ".granplug.lock").exists()


def test_a_second_signal_while_the_outputs_are_written_says_what_is_missing(tmp_path):
    proc, err, out = run_until(tmp_path, "observers", [signal.SIGINT, signal.SIGINT])
    assert proc.returncode == -signal.SIGINT
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    match = re.fullmatch(
        r"granplug: aborted by SIGINT \(a second signal\); not written: (.*); the files in "
        rf"{re.escape(str(out))}/ are whole \(a recording ends where it was cut\)",
        line,
    )
    assert match, line
    missing = match.group(1).split(", ")
    present = [n for n in OUTPUTS if (out / n).exists()]
    assert sorted(missing + present) == OUTPUTS
    # metrics.json comes after every picture; solution.npz, written on a thread of its own
    # from the integration's end, may be whole by then
    assert "metrics.json" in missing
    assert set(check_whole(out)) == set(present) - {"run.rrd"}
    assert not (out / ".granplug.lock").exists()
    # the painter drawing energy.png was ended with the run: nothing appears afterwards
    time.sleep(1.0)
    assert [n for n in OUTPUTS if (out / n).exists()] == present


def test_a_signal_during_the_last_batch_is_honoured(tmp_path):
    """A run of one compiled batch (fewer than 256 samples): the signal arrives while it is
    computed, and once it ends the run says it was interrupted, instead of dropping it."""
    # 100 ms in 200 samples: a few seconds of integration in one batch
    one_batch = SCENARIO.replace(f"t_end = {T_END}", "t_end = 0.1").replace(
        f"save_every = {SAVE_EVERY}", "save_every = 5e-4"
    )
    proc, out = launch(tmp_path, one_batch.replace("batch = 64", "batch = 256"))
    wait_until(proc, (out / "run.rrd").exists, "the recording never started")
    time.sleep(0.5)  # well into the batch (which takes a few seconds)
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == (
        f"granplug: interrupted by SIGINT at 100 ms of 100 ms; outputs for 201 samples in {out}/"
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["retcode"], metrics["message"]) == ("Interrupted", "interrupted by SIGINT")
    assert metrics["t_reached"] == 0.1
    assert len(np.load(out / "solution.npz")["t"]) == 201


TINY_SWEEP = hexagon_toml(
    3, more='[sweep]\n"strikers.0.v0" = {start = 0.1, stop = 0.5, num = 400}\n'
)


def test_ctrl_c_to_a_serial_sweep_of_short_runs_is_never_lost(tmp_path):
    """Most of a short run is its set-up, outside the integration: a signal there, between
    two runs or in a run's last (and only) batch ends the sweep at once."""
    path = tmp_path / "sweep.toml"
    path.write_text(TINY_SWEEP)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "granplug.app.cli", "sweep", str(path), "--out", str(out)]
        + ["--workers", "0", "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    table = out / "results.csv"

    def rows() -> int:
        return len(table.read_text().splitlines()) - 1 if table.exists() else 0

    wait_until(proc, lambda: rows() >= 3, "no rows")
    # the sweep's folder is its own while it runs: another run or sweep cannot take it
    held = rf"in use by another granplug run \(process {proc.pid}, "
    with pytest.raises(ScenarioError, match=held):
        FolderLock(out).acquire()
    at_signal = rows()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1].startswith("granplug: sweep interrupted by SIGINT")
    assert rows() - at_signal <= 2  # the row in progress, and one written as it was sent
    assert not (out / ".granplug.lock").exists()
